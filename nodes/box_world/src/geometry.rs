//! Exact intersection tests between a rotated rectangle, the disc obstacle
//! and the field walls, plus the heading table that keeps headings exact.
//!
//! Conventions used by every test here:
//! - The field is x in [0, width], y in [0, height]; the walls are the four
//!   lines bounding it and everything beyond them.
//! - **Touching counts as a hit.** A rectangle whose edge or corner lies at
//!   exactly the disc's radius from its centre, or exactly on a wall line,
//!   intersects it. This errs on the safe side: a box that only grazes an
//!   obstacle is already in contact with it, and it makes the sensing cells
//!   report contact on a shared boundary.
//! - "Exact" means no approximation beyond f64 rounding: the disc test is
//!   the closest-point (clamp) test in the rectangle's frame, and the wall
//!   test uses the rectangle's exact world-axis half extents.

use nalgebra::{Isometry2, Point2, Translation2, UnitComplex, Vector2};

use crate::params::{BoxParams, FieldParams};

/// Cosine and sine of an angle in degrees, exact (0 or +/-1) at multiples
/// of 90 degrees so axis-aligned poses give axis-aligned rectangles.
pub(crate) fn cos_sin_deg(deg: f64) -> (f64, f64) {
    let d = deg.rem_euclid(360.0);
    // f64 cos(pi/2) is 6e-17, not 0; snapping keeps the hand-checkable
    // touching cases at quarter turns exact.
    if d == 0.0 {
        (1.0, 0.0)
    } else if d == 90.0 {
        (0.0, 1.0)
    } else if d == 180.0 {
        (-1.0, 0.0)
    } else if d == 270.0 {
        (0.0, -1.0)
    } else {
        let (s, c) = d.to_radians().sin_cos();
        (c, s)
    }
}

/// The rotation from a frame at `heading_deg` (counter-clockwise from world
/// x) into the world frame.
pub(crate) fn rotation_deg(heading_deg: f64) -> UnitComplex<f64> {
    let (c, s) = cos_sin_deg(heading_deg);
    UnitComplex::from_cos_sin_unchecked(c, s)
}

/// Precomputed rotations for every heading on a grid of `len` equal steps
/// per turn, so stepping never calls `sin`/`cos` and the same heading always
/// yields bit-identical numbers.
#[derive(Debug, Clone)]
pub(crate) struct HeadingTable {
    rotations: Vec<UnitComplex<f64>>,
}

impl HeadingTable {
    /// `len` steps per turn; entry `i` is the rotation by `i * 360 / len` degrees.
    pub(crate) fn new(len: u32) -> HeadingTable {
        let rotations = (0..len)
            .map(|i| {
                // Integer test for quarter turns: i*360/len may not be exact in f64.
                let quarter = (u64::from(i) * 4) % u64::from(len) == 0;
                let deg = if quarter {
                    (u64::from(i) * 4 / u64::from(len)) as f64 * 90.0
                } else {
                    f64::from(i) * 360.0 / f64::from(len)
                };
                rotation_deg(deg)
            })
            .collect();
        HeadingTable { rotations }
    }

    /// Rotation for grid index `i` (must be below `len`).
    #[inline]
    pub(crate) fn get(&self, i: u32) -> UnitComplex<f64> {
        self.rotations[i as usize]
    }
}

/// `v` clamped to `[lo, hi]` (`lo <= hi`). Unlike `f64::clamp` it carries no
/// panic branch for `lo > hi`, which matters in the per-step hot path.
#[inline]
pub(crate) fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

/// Is the disc (centre `p`, squared radius `r2`) touching or overlapping the
/// axis-aligned rectangle `[min, max]`? All in the same frame.
#[inline]
pub(crate) fn aabb_hits_disc(
    min: Vector2<f64>,
    max: Vector2<f64>,
    p: Vector2<f64>,
    r2: f64,
) -> bool {
    let dx = p.x - clamp(p.x, min.x, max.x);
    let dy = p.y - clamp(p.y, min.y, max.y);
    dx * dx + dy * dy <= r2
}

/// Whether the segment from `a` to `b` has a point inside or on the
/// rectangle `|x| <= half[0], |y| <= half[1]` (Liang-Barsky clipping).
pub fn segment_meets_rectangle(a: [f64; 2], b: [f64; 2], half: [f64; 2]) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        for (p, q) in [
            (-d[axis], a[axis] + half[axis]),
            (d[axis], half[axis] - a[axis]),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
                if t0 > t1 {
                    return false;
                }
            }
        }
    }
    true
}

/// Half extents along the world axes of a rectangle with half extents
/// `(hx, hy)` in its own frame, rotated by `rot`.
#[inline]
pub(crate) fn world_half_extents(rot: &UnitComplex<f64>, hx: f64, hy: f64) -> (f64, f64) {
    let (c, s) = (rot.re.abs(), rot.im.abs());
    (hx * c + hy * s, hx * s + hy * c)
}

/// Does an axis-aligned world box centred at `(cx, cy)` with half extents
/// `(ex, ey)` touch or cross a wall? The extreme corners of the rotated
/// rectangle lie exactly at `cx +/- ex`, `cy +/- ey`, so this is exact.
#[inline]
pub(crate) fn extents_hit_walls(cx: f64, cy: f64, ex: f64, ey: f64, field: &FieldParams) -> bool {
    cx - ex <= 0.0 || cx + ex >= field.width_m || cy - ey <= 0.0 || cy + ey >= field.height_m
}

/// A rectangle placed and rotated in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedRect {
    /// Maps points in the rectangle's own frame (origin at its centre, axes
    /// along its sides) to world points.
    pub world_from_rect: Isometry2<f64>,
    /// Half of the side along the rectangle's own x axis, metres.
    pub half_x: f64,
    /// Half of the side along the rectangle's own y axis, metres.
    pub half_y: f64,
}

impl OrientedRect {
    /// A rectangle centred at `(x_m, y_m)` whose own x axis points
    /// `heading_deg` counter-clockwise from world x.
    pub fn new(x_m: f64, y_m: f64, heading_deg: f64, half_x: f64, half_y: f64) -> OrientedRect {
        OrientedRect {
            world_from_rect: Isometry2::from_parts(
                Translation2::new(x_m, y_m),
                rotation_deg(heading_deg),
            ),
            half_x,
            half_y,
        }
    }

    /// The four corners in world coordinates, counter-clockwise starting at
    /// the rectangle's own (+x, +y) corner.
    pub fn corners_world(&self) -> [Point2<f64>; 4] {
        let (hx, hy) = (self.half_x, self.half_y);
        [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
            .map(|(x, y)| self.world_from_rect * Point2::new(x, y))
    }

    /// Does the rectangle touch or overlap the disc? Exact closest-point test
    /// in the rectangle's frame; distance equal to the radius is a hit.
    pub fn hits_disc(&self, centre: &Point2<f64>, radius: f64) -> bool {
        let p = self.world_from_rect.inverse_transform_point(centre).coords;
        let h = Vector2::new(self.half_x, self.half_y);
        aabb_hits_disc(-h, h, p, radius * radius)
    }

    /// Does the rectangle touch or cross any of the four walls of the field?
    /// A corner exactly on a wall line is a hit.
    pub fn hits_walls(&self, field: &FieldParams) -> bool {
        let (ex, ey) = world_half_extents(&self.world_from_rect.rotation, self.half_x, self.half_y);
        let t = self.world_from_rect.translation.vector;
        extents_hit_walls(t.x, t.y, ex, ey, field)
    }
}

/// The box's rectangle at a pose: centre `(x_m, y_m)`, heading `heading_deg`
/// (angle from world x to box x, counter-clockwise).
pub fn box_rect(box_: &BoxParams, x_m: f64, y_m: f64, heading_deg: f64) -> OrientedRect {
    OrientedRect::new(
        x_m,
        y_m,
        heading_deg,
        box_.width_m / 2.0,
        box_.length_m / 2.0,
    )
}

/// The box's corners in world coordinates at a pose, counter-clockwise
/// starting at the box's own (+x, +y) corner (the R1 end of the +x face).
/// For drawing; the world's own tests do not go through this.
pub fn box_corners_world(
    box_: &BoxParams,
    x_m: f64,
    y_m: f64,
    heading_deg: f64,
) -> [Point2<f64>; 4] {
    box_rect(box_, x_m, y_m, heading_deg).corners_world()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> FieldParams {
        FieldParams {
            width_m: 24.0,
            height_m: 10.0,
        }
    }

    /// The default 1 x 4 box (half extents 0.5, 2).
    fn rect(x: f64, y: f64, deg: f64) -> OrientedRect {
        OrientedRect::new(x, y, deg, 0.5, 2.0)
    }

    const DISC: Point2<f64> = Point2::new(12.0, 5.0);

    #[test]
    fn quarter_turns_are_exact() {
        assert_eq!(cos_sin_deg(0.0), (1.0, 0.0));
        assert_eq!(cos_sin_deg(90.0), (0.0, 1.0));
        assert_eq!(cos_sin_deg(180.0), (-1.0, 0.0));
        assert_eq!(cos_sin_deg(270.0), (0.0, -1.0));
        assert_eq!(cos_sin_deg(-90.0), (0.0, -1.0));
        let t = HeadingTable::new(72);
        assert_eq!((t.get(18).re, t.get(18).im), (0.0, 1.0));
        assert_eq!((t.get(36).re, t.get(36).im), (-1.0, 0.0));
        let (c, s) = cos_sin_deg(5.0);
        assert_eq!((t.get(1).re, t.get(1).im), (c, s));
    }

    #[test]
    fn corners_at_heading_zero_and_ninety() {
        let c = rect(4.0, 5.0, 0.0).corners_world();
        assert_eq!(c[0], Point2::new(4.5, 7.0));
        assert_eq!(c[1], Point2::new(3.5, 7.0));
        assert_eq!(c[2], Point2::new(3.5, 3.0));
        assert_eq!(c[3], Point2::new(4.5, 3.0));
        // At 90 deg box x points to world +y, box y to world -x.
        let c = rect(4.0, 5.0, 90.0).corners_world();
        assert_eq!(c[0], Point2::new(2.0, 5.5));
        assert_eq!(c[2], Point2::new(6.0, 4.5));
    }

    #[test]
    fn disc_edge_first_touching_is_a_hit() {
        // +x face at x = 10, disc reaches x = 10: distance exactly r.
        assert!(rect(9.5, 5.0, 0.0).hits_disc(&DISC, 2.0));
        // At heading 90 the long side runs along world x: the box at x = 8
        // spans x in [6, 10], so its short end face touches the disc at x = 10.
        assert!(rect(8.0, 5.0, 90.0).hits_disc(&DISC, 2.0));
    }

    #[test]
    fn disc_just_clear_is_not_a_hit() {
        assert!(!rect(9.5 - 1e-9, 5.0, 0.0).hits_disc(&DISC, 2.0));
        assert!(!rect(8.0 - 1e-9, 5.0, 90.0).hits_disc(&DISC, 2.0));
        // Edge-first above the disc: bottom face at y = 7 + 1e-9 (disc top is y = 7).
        assert!(!OrientedRect::new(12.0, 7.0 + 1e-9 + 0.5, 90.0, 0.5, 2.0).hits_disc(&DISC, 2.0));
        assert!(OrientedRect::new(12.0, 7.5, 90.0, 0.5, 2.0).hits_disc(&DISC, 2.0));
    }

    #[test]
    fn disc_inside_or_overlapping_is_a_hit() {
        assert!(rect(12.0, 5.0, 0.0).hits_disc(&DISC, 2.0));
        assert!(rect(10.0, 5.0, 33.0).hits_disc(&DISC, 2.0));
    }

    #[test]
    fn disc_corner_first_at_45_degrees() {
        // Box at heading 45 deg: its (+x, +y) corner sits at box-frame (0.5, 2).
        // Put the disc centre at box-frame (0.5 + 1.2, 2 + 1.6): nearest box
        // point is that corner, at distance sqrt(1.2^2 + 1.6^2) = 2 = r.
        let r = rect(5.0, 5.0, 45.0);
        let on = r.world_from_rect * Point2::new(1.7, 3.6);
        // Rounding in the 45 deg rotation is ~1e-15, so probe just inside/outside.
        assert!(r.hits_disc(&on, 2.0 + 1e-9));
        assert!(!r.hits_disc(&on, 2.0 - 1e-9));
        // Turned the other way (-45 deg) the same box is far from that disc.
        assert!(!rect(5.0, 5.0, -45.0).hits_disc(&on, 2.0 + 1e-9));
        // And the corner really is first: the disc is in the corner's Voronoi
        // region (outside both slabs of the rectangle).
        let p = r.world_from_rect.inverse_transform_point(&on);
        assert!(p.x > 0.5 && p.y > 2.0);
    }

    #[test]
    fn walls_edge_first_touching_and_clear() {
        // Heading 0: long side along y, bottom face at y - 2.
        assert!(rect(4.0, 2.0, 0.0).hits_walls(&field()));
        assert!(!rect(4.0, 2.0 + 1e-9, 0.0).hits_walls(&field()));
        assert!(rect(4.0, 8.0, 0.0).hits_walls(&field()));
        assert!(!rect(4.0, 8.0 - 1e-9, 0.0).hits_walls(&field()));
        // End walls.
        assert!(rect(0.5, 5.0, 0.0).hits_walls(&field()));
        assert!(!rect(0.5 + 1e-9, 5.0, 0.0).hits_walls(&field()));
        assert!(rect(23.5, 5.0, 0.0).hits_walls(&field()));
        assert!(!rect(23.5 - 1e-9, 5.0, 0.0).hits_walls(&field()));
        // Heading 90: short side along y.
        assert!(rect(6.0, 0.5, 90.0).hits_walls(&field()));
        assert!(!rect(6.0, 0.5 + 1e-9, 90.0).hits_walls(&field()));
        // Beyond a wall is a hit too.
        assert!(rect(4.0, -3.0, 0.0).hits_walls(&field()));
        assert!(!rect(4.0, 5.0, 0.0).hits_walls(&field()));
    }

    #[test]
    fn walls_corner_first_at_45_degrees() {
        // Lowest corner at 45 deg is (cx, cy) - (0.5 + 2) * sqrt(1/2) in y.
        let ey = 2.5 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(rect(6.0, ey - 1e-9, 45.0).hits_walls(&field()));
        assert!(!rect(6.0, ey + 1e-9, 45.0).hits_walls(&field()));
        // Axis-aligned at the same centre it would be well inside the wall,
        // and at heading 90 it would be clear: the corner decides.
        assert!(!rect(6.0, ey + 1e-9, 90.0).hits_walls(&field()));
        let lowest = rect(6.0, ey + 1e-9, 45.0)
            .corners_world()
            .iter()
            .map(|p| p.y)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest > 0.0 && lowest < 1e-8);
    }
}
