//! The config's field as every drawing shows it (the action maps, `boxpush field`,
//! `boxpush render`, the analyst node's images and the benchmarks): one conversion of
//! the world's scenery into the analyst's [`FieldDrawing`].

use boxpush_analyst::{FieldDrawing, LabelledPolygon};
use boxpush_config::TaskConfig;

/// A wall segment drawn as a rectangle `thickness` wide (a polygon needs
/// three corners).
fn wall_outline([x0, y0, x1, y1]: [f64; 4], thickness: f64) -> Vec<(f64, f64)> {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let length = dx.hypot(dy).max(f64::MIN_POSITIVE);
    let (nx, ny) = (
        -dy / length * thickness / 2.0,
        dx / length * thickness / 2.0,
    );
    vec![
        (x0 + nx, y0 + ny),
        (x1 + nx, y1 + ny),
        (x1 - nx, y1 - ny),
        (x0 - nx, y0 - ny),
    ]
}

/// The config's field, as the action maps draw it: its walls (the authors'
/// world has inner ones), the obstacle, the finish line, the goal and the box
/// at its start pose.
pub fn field_drawing(config: &TaskConfig) -> FieldDrawing {
    let scenery = boxpush_box_world::scenery(config.world());
    FieldDrawing {
        title: None,
        width_m: scenery.width_m,
        height_m: scenery.height_m,
        disc_centre_m: scenery.disc_centre_m,
        disc_radius_m: scenery.disc_radius_m,
        finish_x_m: scenery.finish_x_m,
        goal_m: scenery.goal_m,
        box_corners_m: scenery.start_box_m,
        extra_polygons: scenery
            .walls_m
            .iter()
            .map(|w| LabelledPolygon {
                label: String::new(),
                corners_m: wall_outline(*w, scenery.width_m / 600.0),
            })
            .collect(),
    }
}
