//! The state s1..s9 the agents share (paper, Table 1).
//!
//! s1..s8: the box's vicinity is cut into the 8 outer cells of a 3 x 3 grid
//! laid over the box in the box frame. Columns span x in
//! `[-w/2 - r, -w/2]`, `[-w/2, w/2]`, `[w/2, w/2 + r]`; rows span y in
//! `[-l/2 - r, -l/2]`, `[-l/2, l/2]`, `[l/2, l/2 + r]`, with w, l the box's
//! width and length and r = `sensing.range_m`. The centre cell is the box
//! itself. Cells are numbered counter-clockwise from box +x:
//!
//! ```text
//!   s4 | s3 | s2        box +y up, box +x right
//!   ---+----+---
//!   s5 |box | s1
//!   ---+----+---
//!   s6 | s7 | s8
//! ```
//!
//! s_i is 1.0 when the disc obstacle touches or overlaps that cell, or the
//! cell touches or crosses a wall (the same exact tests as collisions, see
//! [`crate::geometry`]), else 0.0. The paper's grid geometry is not given;
//! this one is a reconstruction.
//!
//! s9 is the heading scaled to [-1, 1): `heading_deg / 180 - 1` for a
//! heading in [0, 360).

use nalgebra::{Isometry2, Point2, Vector2};

use crate::geometry::{aabb_hits_disc, clamp, extents_hit_walls, world_half_extents, OrientedRect};
use crate::params::{BoxParams, FieldParams};

/// Number of values in an observation: s1..s8 and s9.
pub const OBSERVATION_LEN: usize = 9;

/// The shared state `[s1, ..., s9]` (index 0 holds s1).
pub type Observation = [f64; OBSERVATION_LEN];

/// Number of obstacle-sensing segments (s1..s8).
pub const SENSING_SEGMENTS: usize = 8;

/// Grid cell of each segment s1..s8 as `(column, row)` signs in the box
/// frame: `(1, 0)` is the cell beyond the +x face, `(1, 1)` the +x+y corner
/// cell, and so on counter-clockwise.
pub const SEGMENT_CELLS: [(i8, i8); SENSING_SEGMENTS] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// s9 for a heading in degrees: maps [0, 360) onto [-1, 1).
pub fn heading_feature(heading_deg: f64) -> f64 {
    heading_deg.rem_euclid(360.0) / 180.0 - 1.0
}

/// The 8 cells in the box frame, precomputed once per world.
///
/// The grid is separable: a cell's x interval depends only on its column
/// and its y interval only on its row. `sense` exploits that, computing per
/// column and per row once and combining, instead of testing 8 rectangles
/// from scratch; the arithmetic per cell is the same as
/// [`OrientedRect::hits_disc`] / [`OrientedRect::hits_walls`] would do.
#[derive(Debug, Clone)]
pub(crate) struct SensingCells {
    /// Per column (box x sign -1, 0, 1 at index 0, 1, 2): interval, centre, half width.
    col_lo: [f64; 3],
    col_hi: [f64; 3],
    col_mid: [f64; 3],
    col_half: [f64; 3],
    /// Per row (box y sign -1, 0, 1), likewise.
    row_lo: [f64; 3],
    row_hi: [f64; 3],
    row_mid: [f64; 3],
    row_half: [f64; 3],
    /// Half extents of the whole 3 x 3 grid, for the early-outs.
    outer_half: Vector2<f64>,
}

/// Interval of grid column/row `sign` (-1, 0, 1) along one box axis with
/// box half extent `h` and sensing range `r`.
fn span(sign: i8, h: f64, r: f64) -> (f64, f64) {
    match sign {
        -1 => (-h - r, -h),
        0 => (-h, h),
        _ => (h, h + r),
    }
}

/// Column or row slot (0, 1, 2) of a sign (-1, 0, 1).
const fn slot(sign: i8) -> usize {
    (sign + 1) as usize
}

impl SensingCells {
    /// Cells around a box of half extents `(hx, hy)` reaching `range` beyond its faces.
    pub(crate) fn new(hx: f64, hy: f64, range: f64) -> SensingCells {
        let cols = [-1, 0, 1].map(|s| span(s, hx, range));
        let rows = [-1, 0, 1].map(|s| span(s, hy, range));
        SensingCells {
            col_lo: cols.map(|(a, _)| a),
            col_hi: cols.map(|(_, b)| b),
            col_mid: cols.map(|(a, b)| (a + b) / 2.0),
            col_half: cols.map(|(a, b)| (b - a) / 2.0),
            row_lo: rows.map(|(a, _)| a),
            row_hi: rows.map(|(_, b)| b),
            row_mid: rows.map(|(a, b)| (a + b) / 2.0),
            row_half: rows.map(|(a, b)| (b - a) / 2.0),
            outer_half: Vector2::new(hx + range, hy + range),
        }
    }

    /// Fill `out` with s1..s8 for the box at `world_from_box`.
    ///
    /// `disc_in_box` is the disc centre already expressed in the box frame,
    /// `r2` its squared radius.
    #[inline]
    pub(crate) fn sense(
        &self,
        world_from_box: &Isometry2<f64>,
        disc_in_box: Vector2<f64>,
        r2: f64,
        field: &FieldParams,
        out: &mut [f64],
    ) {
        let mut hit = [false; SENSING_SEGMENTS];
        // Most poses are far from everything: one test on the whole grid
        // settles all 8 cells.
        if aabb_hits_disc(-self.outer_half, self.outer_half, disc_in_box, r2) {
            let p = disc_in_box;
            let dx2: [f64; 3] = std::array::from_fn(|k| {
                let d = p.x - clamp(p.x, self.col_lo[k], self.col_hi[k]);
                d * d
            });
            let dy2: [f64; 3] = std::array::from_fn(|k| {
                let d = p.y - clamp(p.y, self.row_lo[k], self.row_hi[k]);
                d * d
            });
            for (h, &(col, row)) in hit.iter_mut().zip(&SEGMENT_CELLS) {
                *h = dx2[slot(col)] + dy2[slot(row)] <= r2;
            }
        }
        let rot = &world_from_box.rotation;
        let t = world_from_box.translation.vector;
        let (ex, ey) = world_half_extents(rot, self.outer_half.x, self.outer_half.y);
        if extents_hit_walls(t.x, t.y, ex, ey, field) {
            // Box x maps to world (c, s), box y to world (-s, c).
            let (c, s) = (rot.re, rot.im);
            let (ac, as_) = (c.abs(), s.abs());
            for (h, &(col, row)) in hit.iter_mut().zip(&SEGMENT_CELLS) {
                let (u, v) = (self.col_mid[slot(col)], self.row_mid[slot(row)]);
                let (hu, hv) = (self.col_half[slot(col)], self.row_half[slot(row)]);
                let cx = t.x + (c * u - s * v);
                let cy = t.y + (s * u + c * v);
                let ex = hu * ac + hv * as_;
                let ey = hu * as_ + hv * ac;
                *h |= extents_hit_walls(cx, cy, ex, ey, field);
            }
        }
        for (o, h) in out.iter_mut().zip(hit) {
            *o = if h { 1.0 } else { 0.0 };
        }
    }

    /// Segment `i`'s rectangle placed in the world.
    pub(crate) fn cell_rect(&self, world_from_box: &Isometry2<f64>, i: usize) -> OrientedRect {
        let (col, row) = SEGMENT_CELLS[i];
        let centre = Vector2::new(self.col_mid[slot(col)], self.row_mid[slot(row)]);
        let mut world_from_cell = *world_from_box;
        world_from_cell.translation.vector += world_from_box.rotation * centre;
        OrientedRect {
            world_from_rect: world_from_cell,
            half_x: self.col_half[slot(col)],
            half_y: self.row_half[slot(row)],
        }
    }
}

/// Corners, in world coordinates, of the sensing cells s1..s8 of a box at a
/// pose (index 0 is s1). Each cell's corners run counter-clockwise from its
/// own (+x, +y) corner in the box frame. For drawing.
pub fn sensing_cells_world(
    box_: &BoxParams,
    range_m: f64,
    x_m: f64,
    y_m: f64,
    heading_deg: f64,
) -> [[Point2<f64>; 4]; SENSING_SEGMENTS] {
    let cells = SensingCells::new(box_.width_m / 2.0, box_.length_m / 2.0, range_m);
    let world_from_box = crate::geometry::box_rect(box_, x_m, y_m, heading_deg).world_from_rect;
    std::array::from_fn(|i| cells.cell_rect(&world_from_box, i).corners_world())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation_deg;
    use nalgebra::Translation2;

    fn field() -> FieldParams {
        FieldParams {
            width_m: 24.0,
            height_m: 10.0,
        }
    }

    /// s1..s8 for the default 1 x 4 box, range 1, disc r = 2 at (12, 5).
    fn sense_at(x: f64, y: f64, deg: f64) -> [f64; 8] {
        let cells = SensingCells::new(0.5, 2.0, 1.0);
        let world_from_box = Isometry2::from_parts(Translation2::new(x, y), rotation_deg(deg));
        let disc = world_from_box
            .inverse_transform_point(&Point2::new(12.0, 5.0))
            .coords;
        let mut out = [9.0; 8];
        cells.sense(&world_from_box, disc, 4.0, &field(), &mut out);
        out
    }

    /// Reference: the same thing through the public OrientedRect tests.
    fn sense_slow(x: f64, y: f64, deg: f64) -> [f64; 8] {
        let cells = SensingCells::new(0.5, 2.0, 1.0);
        let world_from_box = Isometry2::from_parts(Translation2::new(x, y), rotation_deg(deg));
        std::array::from_fn(|i| {
            let r = cells.cell_rect(&world_from_box, i);
            let hit = r.hits_disc(&Point2::new(12.0, 5.0), 2.0) || r.hits_walls(&field());
            if hit {
                1.0
            } else {
                0.0
            }
        })
    }

    #[test]
    fn start_pose_senses_nothing() {
        assert_eq!(sense_at(4.0, 5.0, 0.0), [0.0; 8]);
    }

    #[test]
    fn disc_ahead_of_the_plus_x_face() {
        // s1 spans x in [9.5, 10.5], y in [3, 7]; the disc reaches x = 10.
        // s2 spans y in [7, 8]: nearest point (10.5, 7) is 2.5 from the centre.
        assert_eq!(
            sense_at(9.0, 5.0, 0.0),
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        // Touching: s1's far edge at x = 10 exactly.
        assert_eq!(sense_at(8.5, 5.0, 0.0)[0], 1.0);
        assert_eq!(sense_at(8.5 - 1e-9, 5.0, 0.0)[0], 0.0);
    }

    #[test]
    fn disc_in_a_corner_cell_only() {
        // Box at (16.2, 2.3) heading 90: the disc centre (12, 5) lies at
        // box-frame (2.7, 4.2), beyond the (+x, +y) corner. Corner cell s2
        // spans box x in [0.5, 1.5], y in [2, 3]; its corner (1.5, 3) is
        // sqrt(1.2^2 + 1.2^2) = 1.70 < 2 from the disc. s1's nearest point
        // (1.5, 2) is sqrt(1.44 + 4.84) = 2.51 away, s3's (0.5, 3) likewise.
        // The box spans world y in [1.8, 2.8], its -x cells y in [0.8, 1.8]:
        // no wall in reach.
        assert_eq!(
            sense_at(16.2, 2.3, 90.0),
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn wall_seen_through_one_side_only() {
        // Box at (9, 4.5), heading 0, spans y in [2.5, 6.5]; -y cells span
        // y in [1.5, 2.5]: clear of the wall. Disc: s1 spans x in [9.5, 10.5],
        // y in [2.5, 6.5] and reaches x = 10 -> 1; s8 (y in [1.5, 2.5]):
        // nearest (10.5, 2.5) is sqrt(2.25 + 6.25) > 2 -> 0.
        assert_eq!(
            sense_at(9.0, 4.5, 0.0),
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        // Box at (4, 7.5): +y cells span y in [9.5, 10.5], crossing the top wall.
        assert_eq!(
            sense_at(4.0, 7.5, 0.0),
            [0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn walls_below_the_box() {
        // Bottom face at y = 0.5: the -y cells span y in [-0.5, 0.5].
        assert_eq!(
            sense_at(4.0, 2.5, 0.0),
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
        );
        // Touching: -y cells span y in [0, 1] exactly.
        assert_eq!(
            sense_at(4.0, 3.0, 0.0),
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
        );
        assert_eq!(sense_at(4.0, 3.0 + 1e-9, 0.0), [0.0; 8]);
    }

    #[test]
    fn cells_rotate_with_the_box() {
        // At 90 deg box +x points to world +y, so s1, s2, s8 face the top wall:
        // they span world y in [y + 0.5, y + 1.5] = [9, 10] for y = 8.5.
        assert_eq!(
            sense_at(4.0, 8.5, 90.0),
            [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        );
        assert_eq!(sense_at(4.0, 8.5 - 1e-9, 90.0), [0.0; 8]);
        // At 180 deg box +y points to world -y, so s2, s3, s4 face the bottom wall.
        assert_eq!(
            sense_at(4.0, 3.0, 180.0),
            [0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn fast_path_matches_rect_tests_on_a_sweep() {
        for deg in (0..72).map(|k| f64::from(k) * 5.0) {
            for i in 0..40 {
                for j in 0..20 {
                    // Offsets keep the sweep off exact-touching poses, where the
                    // two paths may round differently at non-quarter headings.
                    let (x, y) = (f64::from(i) * 0.6 + 0.0123, f64::from(j) * 0.5 + 0.0071);
                    assert_eq!(sense_at(x, y, deg), sense_slow(x, y, deg), "{x} {y} {deg}");
                }
            }
        }
    }

    #[test]
    fn heading_feature_scales_to_minus_one_one() {
        assert_eq!(heading_feature(0.0), -1.0);
        assert_eq!(heading_feature(180.0), 0.0);
        assert_eq!(heading_feature(90.0), -0.5);
        assert_eq!(heading_feature(355.0), 355.0 / 180.0 - 1.0);
        assert_eq!(heading_feature(360.0), -1.0);
    }

    #[test]
    fn world_corners_of_the_cells() {
        let b = BoxParams {
            width_m: 1.0,
            length_m: 4.0,
            start_x_m: 0.0,
            start_y_m: 0.0,
            start_heading_deg: 0.0,
        };
        let c = sensing_cells_world(&b, 1.0, 4.0, 5.0, 0.0);
        // s1: x in [4.5, 5.5], y in [3, 7].
        assert_eq!(c[0][0], Point2::new(5.5, 7.0));
        assert_eq!(c[0][2], Point2::new(4.5, 3.0));
        // s6: x in [2.5, 3.5], y in [2, 3].
        assert_eq!(c[5][0], Point2::new(3.5, 3.0));
        assert_eq!(c[5][2], Point2::new(2.5, 2.0));
    }
}
