//! The analyst's pictures as `sensor_msgs/Image` (rgb8) for live viewers (RViz's and
//! Foxglove's image panels): the action maps and the effective-entropy curve of a report,
//! or the action maps alone of an analysis whose threshold is not yet determined.
//!
//! They are the very pictures an analysis writes to disk (`action_map_NNu.png`,
//! `effective_entropy.png`): drawn by the same functions into a scratch folder and read
//! back, so the live images and the files cannot differ. A report comes every few hundred
//! episodes, so the round trip through PNG (milliseconds) costs nothing that matters.

use std::path::Path;

use boxpush_msgs::{Header, Image, Time};

use crate::action_map::MagnitudeCounts;
use crate::analysis::{
    action_map_file_name, write_maps_and_counts, ThresholdDecision, UndeterminedAnalysis,
    EFFECTIVE_ENTROPY_PNG,
};
use crate::plot::{plot_effective_entropy, FieldDrawing};
use crate::report::OutputError;
use crate::{ActionMaps, AnalysisReport};

/// The frame id of the analyst's images: they are charts, not camera views.
pub const IMAGE_FRAME: &str = "analyst";

/// An analysis' images.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportImages {
    /// Every rotation magnitude's action map, 1 unit at the left, side by side, each as
    /// its `action_map_NNu.png`.
    pub action_maps: Image,
    /// The effective-entropy curve, as `effective_entropy.png`; none before the threshold
    /// is determined.
    pub effective_entropy: Option<Image>,
}

struct Rgb {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

fn invalid(path: &Path, reason: impl Into<String>) -> OutputError {
    OutputError::InvalidDrawing {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn read_rgb(path: &Path) -> Result<Rgb, OutputError> {
    let file = std::fs::File::open(path).map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .map_err(|e| invalid(path, format!("not a PNG: {e}")))?;
    let mut buffer = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buffer)
        .map_err(|e| invalid(path, format!("unreadable PNG: {e}")))?;
    buffer.truncate(info.buffer_size());
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => return Err(invalid(path, format!("a {other:?} PNG, not RGB"))),
    };
    let data = if channels == 3 {
        buffer
    } else {
        buffer
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    };
    Ok(Rgb {
        width: info.width,
        height: info.height,
        data,
    })
}

fn image(rgb: Rgb, stamp: Time) -> Image {
    Image {
        header: Header {
            stamp,
            frame_id: IMAGE_FRAME.to_owned(),
        },
        height: rgb.height,
        width: rgb.width,
        encoding: Image::RGB8.to_owned(),
        is_bigendian: 0,
        step: rgb.width * 3,
        data: rgb.data,
    }
}

/// Panels side by side, top-aligned on white.
fn side_by_side(panels: &[Rgb]) -> Rgb {
    let width: u32 = panels.iter().map(|p| p.width).sum();
    let height = panels.iter().map(|p| p.height).max().unwrap_or(0);
    let row = width as usize * 3;
    let mut data = vec![255u8; row * height as usize];
    let mut left = 0usize;
    for panel in panels {
        let panel_row = panel.width as usize * 3;
        for (y, line) in panel.data.chunks_exact(panel_row).enumerate() {
            let at = y * row + left * 3;
            data[at..at + panel_row].copy_from_slice(line);
        }
        left += panel.width as usize;
    }
    Rgb {
        width,
        height,
        data,
    }
}

fn scratch_dir() -> Result<tempfile::TempDir, OutputError> {
    tempfile::tempdir().map_err(|source| OutputError::Io {
        path: std::env::temp_dir(),
        source,
    })
}

/// The action maps drawn into `dir` and read back side by side.
fn action_maps_image(
    dir: &Path,
    counts: &MagnitudeCounts,
    threshold: &ThresholdDecision,
    unit_rotation_deg: f64,
    maps: &ActionMaps,
    field: &FieldDrawing,
    stamp: Time,
) -> Result<Image, OutputError> {
    write_maps_and_counts(dir, counts, threshold, unit_rotation_deg, maps, field)?;
    let panels = (1..=counts.largest_applied_units)
        .map(|units| read_rgb(&dir.join(action_map_file_name(units))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(image(side_by_side(&panels), stamp))
}

/// The images of `report` (the analysis of `maps`) on the field `field`, stamped `stamp`.
pub fn report_images(
    report: &AnalysisReport,
    maps: &ActionMaps,
    field: &FieldDrawing,
    stamp: Time,
) -> Result<ReportImages, OutputError> {
    let scratch = scratch_dir()?;
    let dir = scratch.path();
    let action_maps = action_maps_image(
        dir,
        &report.counts,
        &report.threshold,
        report.unit_rotation_deg,
        maps,
        field,
        stamp,
    )?;
    let entropy_png = dir.join(EFFECTIVE_ENTROPY_PNG);
    plot_effective_entropy(&report.table, &entropy_png)?;
    Ok(ReportImages {
        action_maps,
        effective_entropy: Some(image(read_rgb(&entropy_png)?, stamp)),
    })
}

/// The action maps of an analysis whose threshold is not determined yet (too few runs):
/// what `write_undetermined_analysis` draws.
pub fn undetermined_images(
    analysis: &UndeterminedAnalysis,
    maps: &ActionMaps,
    field: &FieldDrawing,
    stamp: Time,
) -> Result<ReportImages, OutputError> {
    let scratch = scratch_dir()?;
    Ok(ReportImages {
        action_maps: action_maps_image(
            scratch.path(),
            &analysis.counts,
            &analysis.threshold,
            analysis.unit_rotation_deg,
            maps,
            field,
            stamp,
        )?,
        effective_entropy: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_sit_side_by_side_top_aligned_on_white() {
        let a = Rgb {
            width: 2,
            height: 2,
            data: vec![1; 12],
        };
        let b = Rgb {
            width: 1,
            height: 1,
            data: vec![2; 3],
        };
        let out = side_by_side(&[a, b]);
        assert_eq!((out.width, out.height), (3, 2));
        assert_eq!(&out.data[..9], &[1, 1, 1, 1, 1, 1, 2, 2, 2]);
        assert_eq!(&out.data[9..], &[1, 1, 1, 1, 1, 1, 255, 255, 255]);
        let msg = image(out, Time::default());
        assert_eq!((msg.step, msg.encoding.as_str()), (9, "rgb8"));
        assert_eq!(msg.data.len() as u32, msg.step * msg.height);
    }
}
