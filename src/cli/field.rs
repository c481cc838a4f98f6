//! `boxpush field`: a picture of a task's field, obstacle, gaps, box at its
//! start pose with its sensing cells, finish line and goal.

use std::path::PathBuf;

use anyhow::Context;
use boxpush_analyst::{plot_field, FieldDrawing, LabelledPolygon};
use boxpush_box_world::{box_corners_world, sensing_cells_world};
use clap::Args;

use super::{load_config, resolve_config, Failure};

/// Draws the task field of a config as a PNG.
#[derive(Debug, Args)]
pub struct FieldArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// The PNG to write.
    #[arg(long, default_value = "runs/field.png")]
    out: PathBuf,
    /// Also draw the box's 8 sensing cells (s1..s8) at its start pose.
    #[arg(long)]
    sensing: bool,
}

pub fn run(args: FieldArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let world = config.world();
    let body = &world.box_;
    let (x, y, heading) = (body.start_x_m, body.start_y_m, body.start_heading_deg);
    let extra_polygons = if args.sensing {
        sensing_cells_world(body, world.sensing.range_m, x, y, heading)
            .iter()
            .enumerate()
            .map(|(index, cell)| LabelledPolygon {
                label: format!("s{}", index + 1),
                corners_m: cell.iter().map(|p| (p.x, p.y)).collect(),
            })
            .collect()
    } else {
        Vec::new()
    };
    let drawing = FieldDrawing {
        title: Some(format!(
            "{} task field",
            config_path
                .file_name()
                .unwrap_or(config_path.as_os_str())
                .to_string_lossy()
        )),
        width_m: world.field.width_m,
        height_m: world.field.height_m,
        disc_centre_m: (world.obstacle.centre_x_m, world.obstacle.centre_y_m),
        disc_radius_m: world.obstacle.radius_m,
        finish_x_m: world.goal.finish_x_m,
        goal_m: (world.goal.x_m, world.goal.y_m),
        box_corners_m: box_corners_world(body, x, y, heading).map(|p| (p.x, p.y)),
        extra_polygons,
    };
    if let Some(dir) = args.out.parent().filter(|dir| !dir.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    plot_field(&args.out, &drawing).context("drawing the field")?;
    let (lower, upper) = drawing.gap_widths_m();
    println!(
        "wrote {} (gaps {lower} m and {upper} m, box long side {} m)",
        args.out.display(),
        body.length_m
    );
    Ok(())
}
