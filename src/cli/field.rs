//! `boxpush field`: a picture of a task's field, obstacle, gaps, box at its
//! start pose with its sensing cells, finish line and goal.

use std::path::PathBuf;

use anyhow::Context;
use boxpush_analyst::{plot_field, LabelledPolygon};
use boxpush_box_world::{sensing_cells_world, WorldModel};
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
    let mut drawing = super::scene::field_drawing(&config);
    drawing.title = Some(format!(
        "{} task field",
        config_path
            .file_name()
            .unwrap_or(config_path.as_os_str())
            .to_string_lossy()
    ));
    if args.sensing {
        if world.model != WorldModel::Reconstruction {
            return Err(Failure::bad_input(anyhow::anyhow!(
                "{}: --sensing draws the reconstruction's 8 sensing cells; this config's \
                 box_world.model is authors, whose state is 8 sectors around the box centre",
                config_path.display()
            )));
        }
        let body = &world.box_;
        let (x, y, heading) = (body.start_x_m, body.start_y_m, body.start_heading_deg);
        drawing.extra_polygons.extend(
            sensing_cells_world(body, world.sensing.range_m, x, y, heading)
                .iter()
                .enumerate()
                .map(|(index, cell)| LabelledPolygon {
                    label: format!("s{}", index + 1),
                    corners_m: cell.iter().map(|p| (p.x, p.y)).collect(),
                }),
        );
    }
    if let Some(dir) = args.out.parent().filter(|dir| !dir.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    plot_field(&args.out, &drawing).context("drawing the field")?;
    match world.model {
        WorldModel::Reconstruction => {
            let (lower, upper) = drawing.gap_widths_m();
            println!(
                "wrote {} (gaps {lower} m and {upper} m, box long side {} m)",
                args.out.display(),
                world.box_.length_m
            );
        }
        WorldModel::Authors => println!(
            "wrote {} (the authors' world at {} m per px: box {} x {} px, obstacle radius {} px)",
            args.out.display(),
            world.authors.metres_per_px,
            world.authors.box_.depth_px,
            world.authors.box_.width_px,
            world.authors.obstacle.radius_px
        ),
    }
    Ok(())
}
