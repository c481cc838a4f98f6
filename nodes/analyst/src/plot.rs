//! PNG figures: the paper's Fig. 3(a) (team-rotation distributions), Fig.
//! 3(b) (total entropy), Fig. 7 (effective entropy with its optimum), a
//! drawing of the task field, and action maps on it (Figs. 5, 6 and 9).
//!
//! Every figure is written atomically like the CSV (see `report`): it is
//! rendered to a hidden `.…tmp.png` beside the destination and renamed. The
//! temporary name keeps the `.png` ending because plotters picks the image
//! encoder from the extension.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::entropy::EntropyTable;
use crate::report::{write_atomically, OutputError, WriteFailure};

/// Size of the entropy charts, pixels.
const CHART_SIZE_PX: (u32, u32) = (1024, 640);
/// The field drawing's scale is chosen so the field fills at most this many
/// pixels in either direction; one metre is the same number of pixels along
/// x and y, so the drawing keeps the field's aspect ratio.
const FIELD_MAX_EXTENT_PX: f64 = 1100.0;
/// Margins of the field drawing, pixels: outer margin, axis label areas and
/// the title strip.
pub(crate) const FIELD_MARGIN_PX: u32 = 15;
pub(crate) const FIELD_Y_LABEL_PX: u32 = 50;
pub(crate) const FIELD_X_LABEL_PX: u32 = 40;
pub(crate) const FIELD_TITLE_PX: u32 = 36;
/// z-score of a two-sided 95 % interval, for the Monte Carlo error bars.
const Z_95: f64 = 1.96;
pub(crate) const FONT: &str = "sans-serif";

/// Plotters' errors are generic over the backend; as text they can travel in
/// `OutputError` without making it generic too.
pub(crate) fn plot_failure<E: std::fmt::Display>(e: E) -> WriteFailure {
    WriteFailure::Plot(e.to_string())
}

fn invalid(path: &Path, reason: impl Into<String>) -> OutputError {
    OutputError::InvalidDrawing {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Upper end of a y axis that starts at 0: a little headroom above `max`,
/// and a non-empty range even when every value is 0.
fn y_top(max: f64) -> f64 {
    if max > 0.0 {
        max * 1.1
    } else {
        1.0
    }
}

/// A y range around `lo..=hi` with 10 % padding on each side. The entropy
/// curves differ by hundredths of a bit near the optimum, so an axis from 0
/// would flatten the very peak the figure is there to show.
fn y_around(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let span = hi - lo;
    let pad = if span > 0.0 { 0.1 * span } else { 0.5 };
    (lo - pad)..(hi + pad)
}

/// Axis labels for degrees and metres: f64's own Display, which prints
/// whole numbers without a trailing ".0" and keeps 2.5 as 2.5.
fn plain_number(x: &f64) -> String {
    format!("{x}")
}

/// Team-size axis: one integer slot per size with a free slot at each end,
/// so the first and last points do not sit on the frame.
fn team_axis(table: &EntropyTable) -> std::ops::Range<i32> {
    let max_team = table.rows().len() as i32;
    0..max_team + 1
}

/// Like paper Fig. 3(a): probability of each team rotation (degrees) for
/// the listed team sizes, one line per size with a legend. Dashed lines
/// mark +/- the table's threshold, for comparison with Fig. 7.
pub fn plot_rotation_distributions(
    table: &EntropyTable,
    team_sizes: &[usize],
    path: &Path,
) -> Result<(), OutputError> {
    if team_sizes.is_empty() {
        return Err(invalid(path, "no team sizes to plot"));
    }
    let mut rows = Vec::with_capacity(team_sizes.len());
    for &n in team_sizes {
        let row = table.row(n).ok_or_else(|| {
            invalid(
                path,
                format!(
                    "team size {n} is not in the table (1..={})",
                    table.rows().len()
                ),
            )
        })?;
        rows.push(row);
    }
    let unit_deg = table.threshold().unit_deg();
    let threshold_deg = table.threshold().threshold_deg();
    let range_units = rows
        .iter()
        .map(|r| r.distribution.range_units())
        .max()
        .unwrap_or(1);
    let x_max = (range_units as f64 + 0.5) * unit_deg;
    let p_max = rows
        .iter()
        .flat_map(|r| r.distribution.probabilities().iter().copied())
        .fold(0.0, f64::max);

    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, CHART_SIZE_PX).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("Team rotation distribution (unit {unit_deg} deg, uniform regions)"),
                (FONT, 24),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(-x_max..x_max, 0.0..y_top(p_max))
            .map_err(plot_failure)?;
        chart
            .configure_mesh()
            .x_label_formatter(&plain_number)
            .x_desc("team rotation (deg)")
            .y_desc("probability")
            .draw()
            .map_err(plot_failure)?;

        let threshold_style = ShapeStyle::from(&BLACK.mix(0.5)).stroke_width(1);
        for x in [-threshold_deg, threshold_deg] {
            if x.abs() <= x_max {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(x, 0.0), (x, y_top(p_max))],
                        6,
                        4,
                        threshold_style,
                    ))
                    .map_err(plot_failure)?;
            }
        }

        for (i, row) in rows.iter().enumerate() {
            let style = ShapeStyle::from(&Palette99::pick(i)).stroke_width(2);
            // Rotations the regions cannot produce stay off the line, so a
            // layout like [2, 0, 2] does not zig-zag through zeros.
            let points: Vec<(f64, f64)> = row
                .distribution
                .iter()
                .filter(|&(_, p)| p > 0.0)
                .map(|(k, p)| (k as f64 * unit_deg, p))
                .collect();
            chart
                .draw_series(LineSeries::new(points.iter().copied(), style))
                .map_err(plot_failure)?
                .label(format!("n = {}", row.team_size))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, style.filled())))
                .map_err(plot_failure)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()
            .map_err(plot_failure)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// Like paper Fig. 3(b): exact total entropy H(n) against team size.
pub fn plot_total_entropy(table: &EntropyTable, path: &Path) -> Result<(), OutputError> {
    let points: Vec<(i32, f64)> = table
        .rows()
        .iter()
        .map(|r| (r.team_size as i32, r.total_entropy_bits))
        .collect();
    let h_min = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let h_max = points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let max_team = table.rows().len();

    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, CHART_SIZE_PX).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Total entropy (no task constraint)", (FONT, 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(team_axis(table), y_around(h_min, h_max))
            .map_err(plot_failure)?;
        chart
            .configure_mesh()
            .x_labels(max_team.clamp(2, 20) + 1)
            .x_desc("team size")
            .y_desc("total entropy (bits)")
            .draw()
            .map_err(plot_failure)?;
        let style = ShapeStyle::from(&BLUE).stroke_width(2);
        chart
            .draw_series(LineSeries::new(points.iter().copied(), style))
            .map_err(plot_failure)?;
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, style.filled())))
            .map_err(plot_failure)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// Like paper Fig. 7: exact effective entropy EE(n) against team size as a
/// line, Monte Carlo estimates as points with +/- 1.96 standard-error bars,
/// and the argmax marked. The title gives the threshold and unit rotation.
pub fn plot_effective_entropy(table: &EntropyTable, path: &Path) -> Result<(), OutputError> {
    let exact: Vec<(i32, f64)> = table
        .rows()
        .iter()
        .map(|r| (r.team_size as i32, r.effective_entropy_bits))
        .collect();
    let (y_min, y_max) =
        table
            .rows()
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                let half_width = Z_95 * r.mc_standard_error_bits;
                (
                    lo.min(r.effective_entropy_bits)
                        .min(r.mc_effective_entropy_bits - half_width),
                    hi.max(r.effective_entropy_bits)
                        .max(r.mc_effective_entropy_bits + half_width),
                )
            });
    let y_range = y_around(y_min, y_max);
    let best = table.optimal_team_size();
    let best_point = (best.team_size as i32, best.effective_entropy_bits);
    let threshold = table.threshold();
    let samples = table.params().samples;
    let max_team = table.rows().len();

    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, CHART_SIZE_PX).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Effective entropy (threshold {} deg, unit {} deg)",
                    threshold.threshold_deg(),
                    threshold.unit_deg()
                ),
                (FONT, 24),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(team_axis(table), y_range.clone())
            .map_err(plot_failure)?;
        chart
            .configure_mesh()
            .x_labels(max_team.clamp(2, 20) + 1)
            .x_desc("team size")
            .y_desc("effective entropy (bits)")
            .draw()
            .map_err(plot_failure)?;

        let exact_style = ShapeStyle::from(&BLUE).stroke_width(2);
        chart
            .draw_series(LineSeries::new(exact.iter().copied(), exact_style))
            .map_err(plot_failure)?
            .label("exact (convolution)")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], exact_style));
        chart
            .draw_series(
                exact
                    .iter()
                    .map(|&p| Circle::new(p, 3, exact_style.filled())),
            )
            .map_err(plot_failure)?;

        let mc_style = ShapeStyle::from(&RED).stroke_width(1).filled();
        chart
            .draw_series(table.rows().iter().map(|r| {
                let half_width = Z_95 * r.mc_standard_error_bits;
                ErrorBar::new_vertical(
                    r.team_size as i32,
                    r.mc_effective_entropy_bits - half_width,
                    r.mc_effective_entropy_bits,
                    r.mc_effective_entropy_bits + half_width,
                    mc_style,
                    8,
                )
            }))
            .map_err(plot_failure)?
            .label(format!("Monte Carlo, {samples} teams, +/-1.96 SE"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, mc_style));

        let best_style = ShapeStyle::from(&GREEN.mix(0.9)).stroke_width(3);
        chart
            .draw_series([Circle::new(best_point, 10, best_style)])
            .map_err(plot_failure)?
            .label(format!(
                "max EE {:.4} bits at n = {}",
                best.effective_entropy_bits, best.team_size
            ))
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, best_style));
        chart
            .draw_series(DashedLineSeries::new(
                [(best_point.0, y_range.start), best_point],
                6,
                4,
                ShapeStyle::from(&GREEN.mix(0.6)).stroke_width(1),
            ))
            .map_err(plot_failure)?;

        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()
            .map_err(plot_failure)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// Episodes in the moving averages of [`plot_learning_curve`].
pub const LEARNING_CURVE_WINDOW: usize = 50;

/// Means over the last `window` values (fewer at the start), one per value.
fn trailing_means(values: impl Iterator<Item = f64>, window: usize) -> Vec<f64> {
    let values: Vec<f64> = values.collect();
    let mut sum = 0.0;
    let mut out = Vec::with_capacity(values.len());
    for (i, &v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// A training run's learning curve: every episode's return (light) with
/// its moving average over [`LEARNING_CURVE_WINDOW`] episodes above, the
/// moving share of episodes that reached the goal below. `returns` and
/// `successes` hold one value per episode, in order.
pub fn plot_learning_curve(
    path: &Path,
    title: &str,
    returns: &[f64],
    successes: &[bool],
) -> Result<(), OutputError> {
    if returns.is_empty() || returns.len() != successes.len() {
        return Err(invalid(
            path,
            format!(
                "needs one return and one success flag per episode, got {} and {}",
                returns.len(),
                successes.len()
            ),
        ));
    }
    if returns.iter().any(|r| !r.is_finite()) {
        return Err(invalid(path, "every return must be finite"));
    }
    let window = LEARNING_CURVE_WINDOW;
    let mean_return = trailing_means(returns.iter().copied(), window);
    let success_rate = trailing_means(successes.iter().map(|&s| f64::from(u8::from(s))), window);
    let r_min = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let r_max = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let episodes = returns.len() as f64;

    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, CHART_SIZE_PX).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let root = root.titled(title, (FONT, 24)).map_err(plot_failure)?;
        let (upper, lower) = root.split_vertically(CHART_SIZE_PX.1 * 3 / 5);

        let mut chart = ChartBuilder::on(&upper)
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..episodes, y_around(r_min, r_max))
            .map_err(plot_failure)?;
        chart
            .configure_mesh()
            .y_desc("episode return")
            .draw()
            .map_err(plot_failure)?;
        chart
            .draw_series(LineSeries::new(
                returns.iter().enumerate().map(|(i, &r)| (i as f64, r)),
                ShapeStyle::from(&BLUE.mix(0.25)).stroke_width(1),
            ))
            .map_err(plot_failure)?
            .label("return")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.mix(0.25)));
        let mean_style = ShapeStyle::from(&BLUE).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                mean_return.iter().enumerate().map(|(i, &r)| (i as f64, r)),
                mean_style,
            ))
            .map_err(plot_failure)?
            .label(format!("mean of last {window}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], mean_style));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()
            .map_err(plot_failure)?;

        let mut chart = ChartBuilder::on(&lower)
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..episodes, 0.0..1.05)
            .map_err(plot_failure)?;
        chart
            .configure_mesh()
            .x_desc("episode")
            .y_desc(format!("goal reached (last {window})"))
            .draw()
            .map_err(plot_failure)?;
        chart
            .draw_series(LineSeries::new(
                success_rate.iter().enumerate().map(|(i, &r)| (i as f64, r)),
                ShapeStyle::from(&GREEN.mix(0.9)).stroke_width(2),
            ))
            .map_err(plot_failure)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// A polygon to draw on the field with a label at its centroid (a sensing
/// segment, a push region, a second box pose, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledPolygon {
    /// Text drawn at the polygon's vertex centroid.
    pub label: String,
    /// Corners in field coordinates, metres; at least 3.
    pub corners_m: Vec<(f64, f64)>,
}

/// Everything `plot_field` draws, in field coordinates (metres, x along the
/// corridor, y across it, origin at the lower-left corner). The caller fills
/// it from its world parameters, so this crate needs no world code.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDrawing {
    /// Title above the drawing; `None` for a default one.
    pub title: Option<String>,
    /// Corridor length along x, metres (end walls at x = 0 and x = width).
    pub width_m: f64,
    /// Corridor width along y, metres (side walls at y = 0 and y = height).
    pub height_m: f64,
    /// Centre of the disc obstacle, metres.
    pub disc_centre_m: (f64, f64),
    /// Radius of the disc obstacle, metres.
    pub disc_radius_m: f64,
    /// x of the finish line, metres.
    pub finish_x_m: f64,
    /// The goal point, drawn as '+', metres.
    pub goal_m: (f64, f64),
    /// The box's four corners in order around it, metres.
    pub box_corners_m: [(f64, f64); 4],
    /// Further polygons to outline and label.
    pub extra_polygons: Vec<LabelledPolygon>,
}

impl FieldDrawing {
    /// The widths of the gaps between the disc and the lower and upper side
    /// walls, metres (negative when the disc crosses the wall).
    pub fn gap_widths_m(&self) -> (f64, f64) {
        let (_, cy) = self.disc_centre_m;
        (
            cy - self.disc_radius_m,
            self.height_m - cy - self.disc_radius_m,
        )
    }

    /// Why the drawing cannot be drawn, if it cannot.
    pub(crate) fn problem(&self) -> Option<String> {
        if !(self.width_m.is_finite() && self.width_m > 0.0) {
            return Some(format!("field width must be > 0 m, got {} m", self.width_m));
        }
        if !(self.height_m.is_finite() && self.height_m > 0.0) {
            return Some(format!(
                "field height must be > 0 m, got {} m",
                self.height_m
            ));
        }
        if !(self.disc_radius_m.is_finite() && self.disc_radius_m >= 0.0) {
            return Some(format!(
                "disc radius must be >= 0 m, got {} m",
                self.disc_radius_m
            ));
        }
        let finite = |(x, y): (f64, f64)| x.is_finite() && y.is_finite();
        let all_finite = finite(self.disc_centre_m)
            && self.finish_x_m.is_finite()
            && finite(self.goal_m)
            && self.box_corners_m.iter().all(|&c| finite(c))
            && self
                .extra_polygons
                .iter()
                .all(|p| p.corners_m.iter().all(|&c| finite(c)));
        if !all_finite {
            return Some("every coordinate must be finite".to_string());
        }
        self.extra_polygons
            .iter()
            .find(|p| p.corners_m.len() < 3)
            .map(|p| {
                format!(
                    "polygon '{}' needs at least 3 corners, got {}",
                    p.label,
                    p.corners_m.len()
                )
            })
    }
}

/// Draws the task field: side and end walls, the disc with its two gaps
/// shaded and labelled with their widths, the finish line, the '+' goal, the
/// box, and any extra labelled polygons. One metre is the same number of
/// pixels along x and y (a 24 x 10 m field comes out about 1165 x 550 px).
pub fn plot_field(path: &Path, field: &FieldDrawing) -> Result<(), OutputError> {
    draw_field_with(path, field, |_, _| Ok(()))
}

/// Pixels per metre and image size of a field drawing. The plotting area is
/// the image less the margins and label areas, so sizing the image from
/// them makes the plotting area exactly w x h metres at the scale.
fn field_layout(field: &FieldDrawing) -> (f64, (u32, u32)) {
    let px_per_m = (FIELD_MAX_EXTENT_PX / field.width_m).min(FIELD_MAX_EXTENT_PX / field.height_m);
    let plot_w = (field.width_m * px_per_m).round().max(1.0) as u32;
    let plot_h = (field.height_m * px_per_m).round().max(1.0) as u32;
    let image_px = (
        plot_w + 2 * FIELD_MARGIN_PX + FIELD_Y_LABEL_PX,
        plot_h + 2 * FIELD_MARGIN_PX + FIELD_X_LABEL_PX + FIELD_TITLE_PX,
    );
    (px_per_m, image_px)
}

/// Draws the field like [`plot_field`], then lets `more` draw on its chart
/// (given the chart and the pixels per metre).
fn draw_field_with<F>(path: &Path, field: &FieldDrawing, more: F) -> Result<(), OutputError>
where
    F: FnOnce(&mut FieldChart<'_, '_>, f64) -> Result<(), WriteFailure>,
{
    if let Some(reason) = field.problem() {
        return Err(invalid(path, reason));
    }
    let (px_per_m, image_px) = field_layout(field);
    let title = field
        .title
        .clone()
        .unwrap_or_else(|| "Box-pushing field".to_string());

    write_atomically(path, ".png", |temp| {
        let root = BitMapBackend::new(temp, image_px).into_drawing_area();
        root.fill(&WHITE).map_err(plot_failure)?;
        let (title_area, body) = root.split_vertically(FIELD_TITLE_PX);
        title_area
            .titled(&title, (FONT, 22))
            .map_err(plot_failure)?;
        let mut chart = draw_field_body(&body, field, px_per_m)?;
        more(&mut chart, px_per_m)?;
        root.present().map_err(plot_failure)?;
        Ok(())
    })
}

/// One action map (paper Figs. 5, 6 and 9): the field as [`plot_field`]
/// draws it (the learning region is among `field.extra_polygons`), with a
/// dot at each box centre, `inside` the learning region in blue and
/// `outside` it in grey. Centres that fall on the same pixel are drawn once,
/// so a map of a million events costs no more than one of a thousand.
pub fn plot_action_map(
    path: &Path,
    field: &FieldDrawing,
    inside: &[(f64, f64)],
    outside: &[(f64, f64)],
) -> Result<(), OutputError> {
    if inside
        .iter()
        .chain(outside)
        .any(|p| !(p.0.is_finite() && p.1.is_finite()))
    {
        return Err(invalid(path, "every box centre must be finite"));
    }
    draw_field_with(path, field, |chart, px_per_m| {
        for (points, colour) in [
            (outside, RGBColor(110, 110, 110).mix(0.8)),
            (inside, RGBColor(20, 60, 220).mix(0.9)),
        ] {
            let mut pixels: Vec<(i64, i64)> = points
                .iter()
                .map(|&(x, y)| ((x * px_per_m).round() as i64, (y * px_per_m).round() as i64))
                .collect();
            pixels.sort_unstable();
            pixels.dedup();
            let style = ShapeStyle::from(&colour).filled();
            chart
                .draw_series(pixels.iter().map(|&(px, py)| {
                    Circle::new((px as f64 / px_per_m, py as f64 / px_per_m), 3, style)
                }))
                .map_err(plot_failure)?;
        }
        Ok(())
    })
}

/// The chart the field is drawn on, in field metres, for further series.
pub(crate) type FieldChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn draw_field_body<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    field: &FieldDrawing,
    px_per_m: f64,
) -> Result<FieldChart<'a, 'b>, WriteFailure> {
    let mut chart = field_chart(area, (field.width_m, field.height_m))?;
    draw_field_mesh(&mut chart)?;
    draw_scenery(&mut chart, field, px_per_m, true)?;
    Ok(chart)
}

/// The field's chart on `area`, with nothing drawn yet: the same margins,
/// label areas and metre ranges every field drawing uses, so a chart built
/// again on a copy of a drawn background maps metres to the same pixels.
pub(crate) fn field_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    (width_m, height_m): (f64, f64),
) -> Result<FieldChart<'a, 'b>, WriteFailure> {
    ChartBuilder::on(area)
        .margin(FIELD_MARGIN_PX)
        .x_label_area_size(FIELD_X_LABEL_PX)
        .y_label_area_size(FIELD_Y_LABEL_PX)
        .build_cartesian_2d(0.0..width_m, 0.0..height_m)
        .map_err(plot_failure)
}

/// The grid and the metre axes.
pub(crate) fn draw_field_mesh(chart: &mut FieldChart<'_, '_>) -> Result<(), WriteFailure> {
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(220, 220, 220))
        .x_label_formatter(&plain_number)
        .y_label_formatter(&plain_number)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(plot_failure)
}

/// Everything of the field but the grid: walls, gaps, disc, finish line,
/// goal, the box at `field.box_corners_m` when `with_box` (an animation
/// draws the box at each step's pose instead), and the extra polygons.
pub(crate) fn draw_scenery(
    chart: &mut FieldChart<'_, '_>,
    field: &FieldDrawing,
    px_per_m: f64,
    with_box: bool,
) -> Result<(), WriteFailure> {
    let label_font = TextStyle::from((FONT, 15).into_font());
    draw_walls(chart, field)?;
    draw_gaps(chart, field, px_per_m, &label_font)?;
    draw_disc(chart, field)?;
    draw_finish_line(chart, field, px_per_m, &label_font)?;
    draw_goal(chart, field, px_per_m, &label_font)?;
    if with_box {
        draw_box(chart, &field.box_corners_m, BOX_RGB.mix(0.8).filled())?;
    }
    draw_extra_polygons(chart, field, &label_font)
}

/// The side walls are what the gaps are measured against, so they are drawn
/// heavier than the end walls.
fn draw_walls(chart: &mut FieldChart<'_, '_>, field: &FieldDrawing) -> Result<(), WriteFailure> {
    let (w, h) = (field.width_m, field.height_m);
    let side_wall = ShapeStyle::from(&BLACK).stroke_width(5);
    let end_wall = ShapeStyle::from(&BLACK).stroke_width(2);
    chart
        .draw_series([
            PathElement::new([(0.0, 0.0), (w, 0.0)], side_wall),
            PathElement::new([(0.0, h), (w, h)], side_wall),
            PathElement::new([(0.0, 0.0), (0.0, h)], end_wall),
            PathElement::new([(w, 0.0), (w, h)], end_wall),
        ])
        .map_err(plot_failure)?;
    Ok(())
}

/// A shaded band from the disc to each side wall, with its width.
fn draw_gaps(
    chart: &mut FieldChart<'_, '_>,
    field: &FieldDrawing,
    px_per_m: f64,
    label_font: &TextStyle<'_>,
) -> Result<(), WriteFailure> {
    let left_centred = Pos::new(HPos::Left, VPos::Center);
    let (cx, cy) = field.disc_centre_m;
    let r = field.disc_radius_m;
    let (lower_gap, upper_gap) = field.gap_widths_m();
    let band_half_m = 6.0 / px_per_m;
    let gap_fill = RGBColor(255, 165, 0).mix(0.35).filled();
    for (gap, y0, y1) in [
        (lower_gap, 0.0, cy - r),
        (upper_gap, cy + r, field.height_m),
    ] {
        if gap <= 0.0 {
            continue;
        }
        chart
            .draw_series([Rectangle::new(
                [(cx - band_half_m, y0), (cx + band_half_m, y1)],
                gap_fill,
            )])
            .map_err(plot_failure)?;
        chart
            .draw_series(DashedLineSeries::new(
                [(cx, y0), (cx, y1)],
                5,
                4,
                ShapeStyle::from(&RGBColor(200, 100, 0)).stroke_width(2),
            ))
            .map_err(plot_failure)?;
        chart
            .draw_series([Text::new(
                format!("gap {gap:.2} m"),
                (cx + band_half_m + 4.0 / px_per_m, (y0 + y1) / 2.0),
                label_font.pos(left_centred),
            )])
            .map_err(plot_failure)?;
    }
    Ok(())
}

/// The disc, as a polygon in field coordinates so it stays a circle of the
/// right size in metres whatever the pixel scale.
fn draw_disc(chart: &mut FieldChart<'_, '_>, field: &FieldDrawing) -> Result<(), WriteFailure> {
    const DISC_VERTICES: usize = 96;
    let (cx, cy) = field.disc_centre_m;
    let r = field.disc_radius_m;
    let disc: Vec<(f64, f64)> = (0..DISC_VERTICES)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / DISC_VERTICES as f64;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect();
    chart
        .draw_series([Polygon::new(disc.clone(), RGBColor(150, 150, 150).filled())])
        .map_err(plot_failure)?;
    chart
        .draw_series([PathElement::new(closed(&disc), BLACK.stroke_width(2))])
        .map_err(plot_failure)?;
    Ok(())
}

fn draw_finish_line(
    chart: &mut FieldChart<'_, '_>,
    field: &FieldDrawing,
    px_per_m: f64,
    label_font: &TextStyle<'_>,
) -> Result<(), WriteFailure> {
    let h = field.height_m;
    let finish_style = ShapeStyle::from(&BLUE).stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(
            [(field.finish_x_m, 0.0), (field.finish_x_m, h)],
            10,
            6,
            finish_style,
        ))
        .map_err(plot_failure)?;
    chart
        .draw_series([Text::new(
            "finish",
            (field.finish_x_m + 4.0 / px_per_m, h - 8.0 / px_per_m),
            label_font.clone().color(&BLUE),
        )])
        .map_err(plot_failure)?;
    Ok(())
}

/// The goal's '+': two strokes a fixed number of pixels long.
fn draw_goal(
    chart: &mut FieldChart<'_, '_>,
    field: &FieldDrawing,
    px_per_m: f64,
    label_font: &TextStyle<'_>,
) -> Result<(), WriteFailure> {
    let (gx, gy) = field.goal_m;
    let arm_m = 10.0 / px_per_m;
    let goal_style = ShapeStyle::from(&RED).stroke_width(3);
    chart
        .draw_series([
            PathElement::new([(gx - arm_m, gy), (gx + arm_m, gy)], goal_style),
            PathElement::new([(gx, gy - arm_m), (gx, gy + arm_m)], goal_style),
        ])
        .map_err(plot_failure)?;
    chart
        .draw_series([Text::new(
            "goal",
            (gx + 1.3 * arm_m, gy + 1.3 * arm_m),
            label_font.clone().color(&RED),
        )])
        .map_err(plot_failure)?;
    Ok(())
}

/// Extra polygons, each in its own colour, labelled at the centroid.
fn draw_extra_polygons(
    chart: &mut FieldChart<'_, '_>,
    field: &FieldDrawing,
    label_font: &TextStyle<'_>,
) -> Result<(), WriteFailure> {
    let centred = Pos::new(HPos::Center, VPos::Center);
    for (i, polygon) in field.extra_polygons.iter().enumerate() {
        let colour = Palette99::pick(i);
        chart
            .draw_series([PathElement::new(
                closed(&polygon.corners_m),
                ShapeStyle::from(&colour).stroke_width(2),
            )])
            .map_err(plot_failure)?;
        let count = polygon.corners_m.len() as f64;
        let centroid = polygon
            .corners_m
            .iter()
            .fold((0.0, 0.0), |(sx, sy), &(x, y)| {
                (sx + x / count, sy + y / count)
            });
        chart
            .draw_series([Text::new(
                polygon.label.clone(),
                centroid,
                label_font.color(&colour).pos(centred),
            )])
            .map_err(plot_failure)?;
    }
    Ok(())
}

/// The box's colour; drawings fill it with some of the background showing.
const BOX_RGB: RGBColor = RGBColor(181, 134, 84);
/// The box's outline colour.
pub(crate) const BOX_EDGE_RGB: RGBColor = RGBColor(90, 60, 30);

/// The box: `corners` filled with `fill` and outlined.
pub(crate) fn draw_box(
    chart: &mut FieldChart<'_, '_>,
    corners: &[(f64, f64); 4],
    fill: ShapeStyle,
) -> Result<(), WriteFailure> {
    let corners = corners.to_vec();
    chart
        .draw_series([Polygon::new(corners.clone(), fill)])
        .map_err(plot_failure)?;
    chart
        .draw_series([PathElement::new(
            closed(&corners),
            BOX_EDGE_RGB.stroke_width(2),
        )])
        .map_err(plot_failure)?;
    Ok(())
}

/// The corners with the first repeated at the end, for drawing an outline.
pub(crate) fn closed(corners: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut path = corners.to_vec();
    if let Some(&first) = corners.first() {
        path.push(first);
    }
    path
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::entropy::EntropyTableParams;

    type Draw<'a> = dyn Fn(&Path) -> Result<(), OutputError> + 'a;

    const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

    fn assert_only_png(dir: &Path, name: &str) {
        let names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec![name.to_string()], "leftover files in {dir:?}");
        let bytes = std::fs::read(dir.join(name)).unwrap();
        assert!(bytes.len() > 1000, "{name} is only {} bytes", bytes.len());
        assert_eq!(&bytes[..8], PNG_MAGIC, "{name} is not a PNG");
    }

    fn png_size(path: &Path) -> (u32, u32) {
        // Width and height are the first two fields of the IHDR chunk,
        // which always follows the 8-byte signature and 8-byte chunk header.
        let bytes = std::fs::read(path).unwrap();
        let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
        (be(16), be(20))
    }

    fn table() -> EntropyTable {
        EntropyTable::compute(&EntropyTableParams {
            samples: 2000,
            ..EntropyTableParams::default()
        })
        .unwrap()
    }

    fn example_field() -> FieldDrawing {
        FieldDrawing {
            title: None,
            width_m: 24.0,
            height_m: 10.0,
            disc_centre_m: (12.0, 5.0),
            disc_radius_m: 2.0,
            finish_x_m: 21.0,
            goal_m: (22.0, 5.0),
            box_corners_m: [(3.5, 3.0), (4.5, 3.0), (4.5, 7.0), (3.5, 7.0)],
            extra_polygons: vec![LabelledPolygon {
                label: "R5".to_string(),
                corners_m: vec![(3.5, 7.0), (4.5, 7.0), (4.0, 7.6)],
            }],
        }
    }

    #[test]
    fn entropy_figures_are_pngs_and_leave_no_temp_file() {
        let table = table();
        let cases: [(&str, &Draw); 3] = [
            ("fig3a.png", &|p| {
                plot_rotation_distributions(&table, &(2..=10).collect::<Vec<_>>(), p)
            }),
            ("fig3b.png", &|p| plot_total_entropy(&table, p)),
            ("fig7.png", &|p| plot_effective_entropy(&table, p)),
        ];
        for (name, draw) in cases {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join(name);
            draw(&path).unwrap();
            assert_only_png(dir.path(), name);
            assert_eq!(png_size(&path), CHART_SIZE_PX);
        }
    }

    #[test]
    fn field_drawing_is_a_png_with_equal_scales() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("field.png");
        let field = example_field();
        assert_eq!(field.gap_widths_m(), (3.0, 3.0));
        plot_field(&path, &field).unwrap();
        assert_only_png(dir.path(), "field.png");
        let (w, h) = png_size(&path);
        let extra_w = 2 * FIELD_MARGIN_PX + FIELD_Y_LABEL_PX;
        let extra_h = 2 * FIELD_MARGIN_PX + FIELD_X_LABEL_PX + FIELD_TITLE_PX;
        // The plotting area is 24 x 10 m at one scale: 1100 x 458 px.
        assert_eq!((w - extra_w, h - extra_h), (1100, 458));
    }

    #[test]
    fn bad_requests_are_refused_and_write_nothing() {
        let table = table();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");

        let err = plot_rotation_distributions(&table, &[3, 11], &path).unwrap_err();
        assert!(matches!(err, OutputError::InvalidDrawing { .. }));
        assert!(err.to_string().contains("team size 11"), "{err}");
        assert!(err.to_string().contains("bad.png"), "{err}");
        assert!(plot_rotation_distributions(&table, &[], &path).is_err());

        let mut field = example_field();
        field.height_m = 0.0;
        let err = plot_field(&path, &field).unwrap_err();
        assert!(err.to_string().contains("height"), "{err}");
        let mut field = example_field();
        field.goal_m.0 = f64::NAN;
        assert!(plot_field(&path, &field).is_err());
        let mut field = example_field();
        field.extra_polygons[0].corners_m.truncate(2);
        assert!(plot_field(&path, &field).is_err());

        let missing = dir.path().join("missing").join("fig7.png");
        let err = plot_effective_entropy(&table, &missing).unwrap_err();
        assert!(err.to_string().contains("missing"), "{err}");

        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert!(names.is_empty());
    }

    #[test]
    fn learning_curve_is_a_png_and_refuses_mismatched_series() {
        let dir = tempfile::tempdir().unwrap();
        let returns: Vec<f64> = (0..120).map(|i| f64::from(i) * 0.1 - 3.0).collect();
        let successes: Vec<bool> = (0..120).map(|i| i % 3 == 0).collect();
        let path = dir.path().join("curve.png");
        plot_learning_curve(&path, "seed 0", &returns, &successes).unwrap();
        assert_only_png(dir.path(), "curve.png");
        let error = plot_learning_curve(&path, "x", &returns, &successes[1..]).unwrap_err();
        assert!(
            error.to_string().contains("one success flag per episode"),
            "{error}"
        );
        assert_eq!(
            trailing_means([1.0, 3.0, 5.0].into_iter(), 2),
            vec![1.0, 2.0, 4.0]
        );
    }
}
