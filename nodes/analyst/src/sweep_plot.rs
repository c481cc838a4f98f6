//! The brute-force verification figure (`boxpush sweep`, the paper's Figs. 8
//! and 11 beside Fig. 7): the predicted effective-entropy curve above, the
//! measured performance score of every trained team size below, on the same
//! team-size axis, with the predicted optimum and the measured best marked in
//! both panels.
//!
//! Written atomically like every other figure (see `report`).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::report::{write_atomically, OutputError, WriteFailure};

const FONT: &str = "sans-serif";
const SIZE_PX: (u32, u32) = (1024, 900);
/// Top of the score axis: room above 100 % for the legend, clear of the points.
const SCORE_TOP: f64 = 135.0;

/// One team size's measured performance.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepScorePoint {
    /// Team size n.
    pub team_size: usize,
    /// Mean of the per-seed scores, 0..=1.
    pub mean: f64,
    /// Lower end of its 95 % interval, 0..=1.
    pub low: f64,
    /// Upper end of its 95 % interval, 0..=1.
    pub high: f64,
    /// Every seed's own score, 0..=1 (drawn as small dots).
    pub seed_scores: Vec<f64>,
}

/// The predicted curve: effective entropy per team size, and its argmax.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepEntropyCurve {
    /// Where the curve comes from, for the legend (e.g. "predict report,
    /// threshold 15 deg").
    pub label: String,
    /// (team size, effective entropy in bits), ascending team size.
    pub points: Vec<(usize, f64)>,
    /// The predicted optimal team size.
    pub optimum: usize,
}

/// Everything [`plot_sweep`] draws.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepFigure {
    /// Title above both panels.
    pub title: String,
    /// Measured scores, ascending team size; never empty.
    pub scores: Vec<SweepScorePoint>,
    /// What the 95 % intervals are, for the legend.
    pub interval_label: String,
    /// The predicted curve, if one is known.
    pub entropy: Option<SweepEntropyCurve>,
    /// The measured best team size.
    pub best: usize,
    /// Published scores to compare with (e.g. the authors' brute force),
    /// drawn over the measured ones.
    pub references: Vec<SweepReference>,
}

/// A published score curve: (team size, score in 0..=1).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepReference {
    /// For the legend.
    pub label: String,
    /// Ascending team size.
    pub points: Vec<(usize, f64)>,
}

fn plot_failure<E: std::fmt::Display>(e: E) -> WriteFailure {
    WriteFailure::Plot(e.to_string())
}

/// Draws `figure` to `path` (PNG).
pub fn plot_sweep(path: &Path, figure: &SweepFigure) -> Result<(), OutputError> {
    if let Some(reason) = figure_problem(figure) {
        return Err(OutputError::InvalidDrawing {
            path: path.to_path_buf(),
            reason: reason.to_owned(),
        });
    }
    let axis = TeamAxis::of(figure);
    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, SIZE_PX).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let root = root
            .titled(&figure.title, (FONT, 24))
            .map_err(plot_failure)?;
        let (upper, lower) = root.split_vertically(SIZE_PX.1 * 2 / 5);
        match &figure.entropy {
            Some(curve) => draw_prediction(&upper, &axis, curve)?,
            None => {
                upper
                    .draw_text(
                        "no prediction: no predict report and no entropy curve given",
                        &(FONT, 20).into_text_style(&upper),
                        (80, 120),
                    )
                    .map_err(plot_failure)?;
            }
        }
        draw_measurement(&lower, &axis, figure)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// Why `figure` cannot be drawn, if it cannot.
fn figure_problem(figure: &SweepFigure) -> Option<&'static str> {
    if figure.scores.is_empty() {
        return Some("needs at least one team size");
    }
    let finite = |x: f64| x.is_finite() && (0.0..=1.0).contains(&x);
    if figure.scores.iter().any(|p| {
        !finite(p.mean)
            || !finite(p.low)
            || !finite(p.high)
            || p.seed_scores.iter().any(|&s| !finite(s))
    }) {
        return Some("every score and interval end must be in 0..=1");
    }
    if let Some(curve) = &figure.entropy {
        if curve.points.is_empty() || curve.points.iter().any(|(_, b)| !b.is_finite()) {
            return Some("the entropy curve needs finite points");
        }
    }
    if figure
        .references
        .iter()
        .any(|r| r.points.iter().any(|&(_, s)| !finite(s)))
    {
        return Some("every reference score must be in 0..=1");
    }
    None
}

/// The team-size axis both panels share.
struct TeamAxis {
    range: std::ops::Range<f64>,
    labels: usize,
}

impl TeamAxis {
    fn of(figure: &SweepFigure) -> Self {
        let max_team = figure
            .scores
            .iter()
            .map(|p| p.team_size)
            .chain(
                figure
                    .entropy
                    .iter()
                    .flat_map(|c| c.points.iter().map(|p| p.0)),
            )
            .max()
            .unwrap_or(1) as f64;
        Self {
            range: 0.0..max_team + 1.0,
            labels: (max_team as usize).clamp(2, 20) + 2,
        }
    }
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type PanelChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn best_style() -> ShapeStyle {
    ShapeStyle::from(&GREEN.mix(0.9)).stroke_width(3)
}

fn predicted_style() -> ShapeStyle {
    ShapeStyle::from(&RED.mix(0.8)).stroke_width(2)
}

/// Upper panel: the prediction, the effective-entropy curve and its optimum.
fn draw_prediction(
    upper: &Panel<'_>,
    axis: &TeamAxis,
    curve: &SweepEntropyCurve,
) -> Result<(), WriteFailure> {
    let predicted_style = predicted_style();
    let lo = curve
        .points
        .iter()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min);
    let hi = curve
        .points
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let pad = if hi > lo { 0.1 * (hi - lo) } else { 0.5 };
    let y_range = (lo - pad)..(hi + pad);
    let mut chart = ChartBuilder::on(upper)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(65)
        .build_cartesian_2d(axis.range.clone(), y_range.clone())
        .map_err(plot_failure)?;
    chart
        .configure_mesh()
        .x_labels(axis.labels)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("effective entropy (bits)")
        .draw()
        .map_err(plot_failure)?;
    let line = ShapeStyle::from(&BLUE).stroke_width(2);
    let points: Vec<(f64, f64)> = curve.points.iter().map(|&(n, b)| (n as f64, b)).collect();
    chart
        .draw_series(LineSeries::new(points.iter().copied(), line))
        .map_err(plot_failure)?
        .label(curve.label.clone())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], line));
    chart
        .draw_series(points.iter().map(|&p| Circle::new(p, 3, line.filled())))
        .map_err(plot_failure)?;
    let x = curve.optimum as f64;
    chart
        .draw_series(DashedLineSeries::new(
            [(x, y_range.start), (x, y_range.end)],
            6,
            4,
            predicted_style,
        ))
        .map_err(plot_failure)?
        .label(format!("predicted optimum n = {}", curve.optimum))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], predicted_style));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()
        .map_err(plot_failure)
}

/// Lower panel: the measurement, every seed, the means with their intervals, the published
/// references, the measured best and the predicted optimum.
fn draw_measurement(
    lower: &Panel<'_>,
    axis: &TeamAxis,
    figure: &SweepFigure,
) -> Result<(), WriteFailure> {
    let mut chart = ChartBuilder::on(lower)
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(axis.range.clone(), -5.0..SCORE_TOP)
        .map_err(plot_failure)?;
    chart
        .configure_mesh()
        .x_labels(axis.labels)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("team size")
        .y_labels(8)
        .y_label_formatter(&|y| {
            if *y <= 100.0 {
                format!("{y:.0}")
            } else {
                String::new()
            }
        })
        .y_desc("performance score (%)")
        .draw()
        .map_err(plot_failure)?;
    draw_scores(&mut chart, figure)?;
    draw_references(&mut chart, &figure.references)?;
    draw_best_and_predicted(&mut chart, figure)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()
        .map_err(plot_failure)
}

/// Every seed's score as a dot, and each size's mean with its interval, joined by a line.
fn draw_scores(chart: &mut PanelChart<'_, '_>, figure: &SweepFigure) -> Result<(), WriteFailure> {
    let seed_style = ShapeStyle::from(&BLACK.mix(0.35)).filled();
    chart
        .draw_series(figure.scores.iter().flat_map(|p| {
            let n = p.team_size as f64;
            let k = p.seed_scores.len().max(1) as f64;
            p.seed_scores.iter().enumerate().map(move |(i, &s)| {
                // Spread a size's seeds a little along x so equal scores stay visible.
                let dx = 0.5 * ((i as f64 + 0.5) / k - 0.5);
                Circle::new((n + dx, 100.0 * s), 2, seed_style)
            })
        }))
        .map_err(plot_failure)?
        .label("one seed")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, seed_style));
    let bar_style = ShapeStyle::from(&BLUE).stroke_width(2);
    chart
        .draw_series(figure.scores.iter().map(|p| {
            ErrorBar::new_vertical(
                p.team_size as f64,
                100.0 * p.low,
                100.0 * p.mean,
                100.0 * p.high,
                bar_style.filled(),
                10,
            )
        }))
        .map_err(plot_failure)?
        .label(format!("mean over seeds, {}", figure.interval_label))
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, bar_style.filled()));
    chart
        .draw_series(LineSeries::new(
            figure
                .scores
                .iter()
                .map(|p| (p.team_size as f64, 100.0 * p.mean)),
            ShapeStyle::from(&BLUE.mix(0.5)).stroke_width(1),
        ))
        .map_err(plot_failure)?;
    Ok(())
}

/// Each published curve, dashed with triangles, in its own colour.
fn draw_references(
    chart: &mut PanelChart<'_, '_>,
    references: &[SweepReference],
) -> Result<(), WriteFailure> {
    let reference_colours = [MAGENTA, RGBColor(230, 120, 0), CYAN, BLACK];
    for (k, reference) in references.iter().enumerate() {
        let style =
            ShapeStyle::from(&reference_colours[k % reference_colours.len()]).stroke_width(2);
        let points: Vec<(f64, f64)> = reference
            .points
            .iter()
            .map(|&(n, s)| (n as f64, 100.0 * s))
            .collect();
        chart
            .draw_series(DashedLineSeries::new(points.iter().copied(), 8, 4, style))
            .map_err(plot_failure)?
            .label(reference.label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
        chart
            .draw_series(
                points
                    .iter()
                    .map(|&p| TriangleMarker::new(p, 5, style.filled())),
            )
            .map_err(plot_failure)?;
    }
    Ok(())
}

/// A ring round the measured best, and the predicted optimum as in the upper panel.
fn draw_best_and_predicted(
    chart: &mut PanelChart<'_, '_>,
    figure: &SweepFigure,
) -> Result<(), WriteFailure> {
    let best_style = best_style();
    let predicted_style = predicted_style();
    if let Some(best) = figure.scores.iter().find(|p| p.team_size == figure.best) {
        chart
            .draw_series([Circle::new(
                (best.team_size as f64, 100.0 * best.mean),
                10,
                best_style,
            )])
            .map_err(plot_failure)?
            .label(format!("measured best n = {}", figure.best))
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, best_style));
    }
    if let Some(curve) = &figure.entropy {
        let x = curve.optimum as f64;
        chart
            .draw_series(DashedLineSeries::new(
                [(x, -5.0), (x, 105.0)],
                6,
                4,
                predicted_style,
            ))
            .map_err(plot_failure)?
            .label(format!("predicted optimum n = {}", curve.optimum))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], predicted_style));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> SweepFigure {
        SweepFigure {
            title: "test".into(),
            scores: (1..=4)
                .map(|n| SweepScorePoint {
                    team_size: n,
                    mean: 0.5,
                    low: 0.2,
                    high: 0.8,
                    seed_scores: vec![0.0, 1.0],
                })
                .collect(),
            interval_label: "Wilson 95 % over seeds".into(),
            entropy: Some(SweepEntropyCurve {
                label: "exact".into(),
                points: vec![(1, 1.0), (2, 1.5), (3, 1.4), (4, 1.2)],
                optimum: 2,
            }),
            best: 3,
            references: vec![SweepReference {
                label: "published".into(),
                points: vec![(1, 0.2), (2, 0.6), (3, 0.9)],
            }],
        }
    }

    #[test]
    fn draws_a_png_and_refuses_bad_scores() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sweep.png");
        plot_sweep(&path, &figure()).expect("plot");
        let bytes = std::fs::read(&path).expect("png");
        assert_eq!(&bytes[1..4], b"PNG");
        let mut bad = figure();
        bad.scores[1].high = 1.5;
        assert!(plot_sweep(&dir.path().join("bad.png"), &bad).is_err());
        assert!(!dir.path().join("bad.png").exists());
        let mut off = figure();
        off.references[0].points[1].1 = 1.2;
        assert!(plot_sweep(&dir.path().join("off.png"), &off).is_err());
        let mut none = figure();
        none.entropy = None;
        none.references.clear();
        plot_sweep(&dir.path().join("none.png"), &none).expect("plot without a curve");
    }
}
