//! The world's parameters, as they appear under `box_world: ros__parameters:` in a task
//! config, live in the serde-only `boxpush_params` (re-exported here); this module adds
//! what a picture of the field shows ([`Scenery`], [`scenery`]), which needs the world's
//! geometry.

pub use boxpush_params::world::*;

/// The field as a picture draws it, metres (the authors' pixels scaled by
/// their `metres_per_px`).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenery {
    /// Field extent along x.
    pub width_m: f64,
    /// Field extent along y.
    pub height_m: f64,
    /// The disc obstacle's centre.
    pub disc_centre_m: (f64, f64),
    /// The disc obstacle's radius.
    pub disc_radius_m: f64,
    /// Success line: the box (centre, or in the authors' world any
    /// checkpoint) beyond this x.
    pub finish_x_m: f64,
    /// The point the distance reward pulls towards.
    pub goal_m: (f64, f64),
    /// Inner walls as segments `[x0, y0, x1, y1]` (the reconstruction's
    /// walls are the field's edges, so none).
    pub walls_m: Vec<[f64; 4]>,
    /// The box's corners at its start pose, in order around it.
    pub start_box_m: [(f64, f64); 4],
}

/// What a picture of the field of `params` shows, metres.
pub fn scenery(params: &WorldParams) -> Scenery {
    match params.model {
        WorldModel::Reconstruction => Scenery {
            width_m: params.field.width_m,
            height_m: params.field.height_m,
            disc_centre_m: (params.obstacle.centre_x_m, params.obstacle.centre_y_m),
            disc_radius_m: params.obstacle.radius_m,
            finish_x_m: params.goal.finish_x_m,
            goal_m: (params.goal.x_m, params.goal.y_m),
            walls_m: Vec::new(),
            start_box_m: crate::geometry::box_corners_world(
                &params.box_,
                params.box_.start_x_m,
                params.box_.start_y_m,
                params.box_.start_heading_deg,
            )
            .map(|p| (p.x, p.y)),
        },
        WorldModel::Authors => {
            let a = &params.authors;
            let m = a.metres_per_px;
            Scenery {
                width_m: a.field_px[0] * m,
                height_m: a.field_px[1] * m,
                disc_centre_m: (a.obstacle.centre_x_px * m, a.obstacle.centre_y_px * m),
                disc_radius_m: a.obstacle.radius_px * m,
                finish_x_m: (a.target.x_px + a.target.finish_margin_px) * m,
                goal_m: (a.target.x_px * m, a.target.y_px * m),
                walls_m: a.walls_px.values().map(|w| w.map(|v| v * m)).collect(),
                start_box_m: {
                    let b = &a.box_;
                    let (s, c) = b.start_heading_deg.to_radians().sin_cos();
                    let (hd, hw) = (b.depth_px / 2.0, b.width_px / 2.0);
                    [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].map(|(u, v)| {
                        let (dx, dy) = (u * hd, v * hw);
                        (
                            (b.start_x_px + dx * c - dy * s) * m,
                            (b.start_y_px + dx * s + dy * c) * m,
                        )
                    })
                },
            }
        }
    }
}
