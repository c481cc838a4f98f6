//! Animations of recorded episodes: one GIF frame per step, drawn on the
//! same field as [`crate::plot_field`] (the scene code is shared, see
//! `plot::draw_scenery`), with the box at the step's pose, the push regions
//! the agents chose, the trace of the box centre so far in the episode and
//! the step's rotation.
//!
//! The field does not change from frame to frame, so it is drawn once into
//! a background that every frame starts from. Frames are encoded with one
//! palette for the whole file (the colours every frame draws exactly, then
//! the background's most common ones) and as the rectangle that changed
//! since the previous frame, the unchanged pixels in it transparent: a
//! 150-step episode stays a few hundred kilobytes, and a pixel of the box
//! decodes to exactly [`BOX_RGB`].

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::plot::{
    closed, draw_box, draw_field_mesh, draw_scenery, field_chart, plot_failure, FieldChart,
    FieldDrawing, BOX_EDGE_RGB, FIELD_MARGIN_PX, FIELD_TITLE_PX, FIELD_X_LABEL_PX,
    FIELD_Y_LABEL_PX, FONT,
};
use crate::report::{write_atomically, OutputError, WriteFailure};

/// The narrowest frame: the axes' label areas and margins take 80 px.
pub const MIN_WIDTH_PX: u32 = 200;
/// The widest frame (a GIF could be 65,535 px; a frame buffer that wide is
/// a mistake, not a wish).
pub const MAX_WIDTH_PX: u32 = 4096;
/// The tallest frame; the height follows from the width and the field.
pub const MAX_HEIGHT_PX: u32 = 4096;
/// Frame rates a GIF can hold: its delays are whole hundredths of a second,
/// and most viewers slow anything under 2 of them down.
pub const FPS_RANGE: std::ops::RangeInclusive<u32> = 1..=50;
/// How long the last frame of each episode stays, hundredths of a second,
/// so that an episode's end can be seen before the next one (or the loop)
/// starts; at least one frame's time.
pub const EPISODE_END_PAUSE_CS: u16 = 100;

/// The box's fill in every frame, opaque (the field drawing's box colour on
/// white), so a pixel inside the box has exactly this colour.
pub const BOX_RGB: (u8, u8, u8) = (196, 158, 118);
/// A region at least one agent chose this step.
pub const CHOSEN_REGION_RGB: (u8, u8, u8) = (230, 110, 20);
/// Trace dots: the step from here turned the box by a positive angle, a
/// negative one, or not at all; and steps whose move collided.
pub const TRACE_POSITIVE_RGB: (u8, u8, u8) = (200, 30, 30);
/// See [`TRACE_POSITIVE_RGB`].
pub const TRACE_NEGATIVE_RGB: (u8, u8, u8) = (30, 80, 200);
/// See [`TRACE_POSITIVE_RGB`].
pub const TRACE_NONE_RGB: (u8, u8, u8) = (120, 120, 120);
/// See [`TRACE_POSITIVE_RGB`].
pub const TRACE_COLLIDED_RGB: (u8, u8, u8) = (0, 0, 0);
const REGION_OUTLINE_RGB: (u8, u8, u8) = (160, 160, 160);
const TRACE_LINE_RGB: (u8, u8, u8) = (90, 90, 90);
const TEXT_RGB: (u8, u8, u8) = (0, 0, 0);
const WHITE_RGB: (u8, u8, u8) = (255, 255, 255);

fn rgb((r, g, b): (u8, u8, u8)) -> RGBColor {
    RGBColor(r, g, b)
}

/// The box's half extents along its own axes, metres. Its own x axis points
/// along the heading; R1/R2 push on its +x face, R3/R4 on its -x face, R5
/// on its +y face and R6 on its -y face (`boxpush_box_world::Region`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxShape {
    /// Half the side along the box's own x axis (the heading).
    pub half_x_m: f64,
    /// Half the side along the box's own y axis.
    pub half_y_m: f64,
}

/// One step as a frame shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderStep {
    /// The episode, as the recording numbers it.
    pub episode: u32,
    /// The step within the episode (0: from the start pose).
    pub step: u32,
    /// Box centre before the step, metres.
    pub centre_m: (f64, f64),
    /// Box heading before the step, degrees counter-clockwise from field x.
    pub heading_deg: f64,
    /// The team's rotation this step, degrees.
    pub rotation_deg: f64,
    /// The move collided.
    pub collided: bool,
    /// How many agents chose each region R1..R6 this step, when the
    /// recording says (a bag's push choices; a step log does not).
    pub agents_per_region: Option<[u32; 6]>,
}

/// How to render.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Frame width, pixels ([`MIN_WIDTH_PX`]..=[`MAX_WIDTH_PX`]); the height
    /// keeps one metre the same number of pixels along x and y.
    pub width_px: u32,
    /// Frames per second, in [`FPS_RANGE`].
    pub fps: u32,
    /// The box.
    pub box_shape: BoxShape,
}

/// Where a frame puts the field: its size and the pixel of a point in
/// field metres, as the frame's chart maps it (so a test can look at the
/// pixel where it expects the box).
#[derive(Clone)]
pub struct FrameLayout {
    field_m: (f64, f64),
    size_px: (u32, u32),
    px_per_m: f64,
    coord: Cartesian2d<RangedCoordf64, RangedCoordf64>,
}

impl std::fmt::Debug for FrameLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameLayout")
            .field("size_px", &self.size_px)
            .field("px_per_m", &self.px_per_m)
            .finish_non_exhaustive()
    }
}

impl FrameLayout {
    /// The layout of frames `width_px` wide of a field `width_m` x
    /// `height_m`: the field drawing's margins, axes and title strip, the
    /// plotting area as wide as the rest.
    pub fn new(width_m: f64, height_m: f64, width_px: u32) -> Result<FrameLayout, String> {
        if !(width_m.is_finite() && width_m > 0.0 && height_m.is_finite() && height_m > 0.0) {
            return Err(format!(
                "the field must be > 0 m each way, got {width_m} x {height_m} m"
            ));
        }
        if !(MIN_WIDTH_PX..=MAX_WIDTH_PX).contains(&width_px) {
            return Err(format!(
                "a frame must be {MIN_WIDTH_PX} to {MAX_WIDTH_PX} px wide, got {width_px}"
            ));
        }
        let plot_w = width_px - 2 * FIELD_MARGIN_PX - FIELD_Y_LABEL_PX;
        let px_per_m = f64::from(plot_w) / width_m;
        let plot_h = (height_m * px_per_m).round().max(1.0);
        let extra_h = 2 * FIELD_MARGIN_PX + FIELD_X_LABEL_PX + FIELD_TITLE_PX;
        if plot_h > f64::from(MAX_HEIGHT_PX - extra_h) {
            return Err(format!(
                "a {width_m} x {height_m} m field {width_px} px wide would be {plot_h} px tall \
                 (at most {MAX_HEIGHT_PX}); ask for a narrower frame"
            ));
        }
        let size_px = (width_px, plot_h as u32 + extra_h);
        // The chart's own mapping, taken from a chart built as every frame
        // builds it, rather than restated.
        let mut scratch = vec![0u8; frame_bytes(size_px)];
        let coord = {
            let root = BitMapBackend::with_buffer(&mut scratch, size_px).into_drawing_area();
            let (_, body) = root.split_vertically(FIELD_TITLE_PX);
            let chart =
                field_chart(&body, (width_m, height_m)).map_err(|failure| match failure {
                    WriteFailure::Plot(message) => message,
                    WriteFailure::Io(e) => e.to_string(),
                })?;
            chart.as_coord_spec().clone()
        };
        Ok(FrameLayout {
            field_m: (width_m, height_m),
            size_px,
            px_per_m,
            coord,
        })
    }

    /// Width and height of a frame, pixels.
    pub fn size_px(&self) -> (u32, u32) {
        self.size_px
    }

    /// Pixels per metre, along x and y alike.
    pub fn px_per_m(&self) -> f64 {
        self.px_per_m
    }

    /// The pixel (column, row from the top) of a point in field metres.
    pub fn pixel_of(&self, point_m: (f64, f64)) -> (i32, i32) {
        self.coord.translate(&point_m)
    }
}

fn frame_bytes((w, h): (u32, u32)) -> usize {
    w as usize * h as usize * 3
}

fn invalid(path: &Path, reason: impl Into<String>) -> OutputError {
    OutputError::InvalidDrawing {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn gif_failure(e: gif::EncodingError) -> WriteFailure {
    match e {
        gif::EncodingError::Io(e) => WriteFailure::Io(e),
        other => WriteFailure::Plot(format!("GIF encoding: {other}")),
    }
}

/// Why the steps cannot be drawn, if they cannot.
fn steps_problem(steps: &[RenderStep], options: &RenderOptions) -> Option<String> {
    if steps.is_empty() {
        return Some("no steps to render".to_owned());
    }
    if !FPS_RANGE.contains(&options.fps) {
        return Some(format!(
            "the frame rate must be {} to {} frames per second, got {}",
            FPS_RANGE.start(),
            FPS_RANGE.end(),
            options.fps
        ));
    }
    let shape = options.box_shape;
    if !(shape.half_x_m.is_finite()
        && shape.half_x_m > 0.0
        && shape.half_y_m.is_finite()
        && shape.half_y_m > 0.0)
    {
        return Some(format!(
            "the box must be > 0 m each way, got half extents {} x {} m",
            shape.half_x_m, shape.half_y_m
        ));
    }
    steps
        .iter()
        .find(|s| {
            !(s.centre_m.0.is_finite()
                && s.centre_m.1.is_finite()
                && s.heading_deg.is_finite()
                && s.rotation_deg.is_finite())
        })
        .map(|s| {
            format!(
                "episode {} step {}: the pose and rotation must be finite numbers",
                s.episode, s.step
            )
        })
}

/// Renders `steps` (in order; consecutive steps of the same episode form
/// one trace) as an animated GIF at `path`, written atomically like every
/// figure, one frame per step. `on_frame` is told how many frames are done
/// after each one (for a progress bar).
pub fn render_gif(
    path: &Path,
    field: &FieldDrawing,
    steps: &[RenderStep],
    options: &RenderOptions,
    on_frame: &mut dyn FnMut(usize),
) -> Result<(), OutputError> {
    if let Some(reason) = field.problem().or_else(|| steps_problem(steps, options)) {
        return Err(invalid(path, reason));
    }
    let layout = FrameLayout::new(field.width_m, field.height_m, options.width_px)
        .map_err(|reason| invalid(path, reason))?;
    let delay_cs = (100.0 / f64::from(options.fps)).round() as u16;

    write_atomically(path, ".gif", |temp| {
        let size = layout.size_px;
        let (w, h) = (size.0 as u16, size.1 as u16);
        let mut background = vec![255u8; frame_bytes(size)];
        draw_background(&mut background, field, &layout)?;
        let mut palette = FramePalette::new(&background);
        let file = File::create(temp)?;
        let mut encoder =
            gif::Encoder::new(BufWriter::new(file), w, h, &palette.rgb).map_err(gif_failure)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(gif_failure)?;
        let mut frame = vec![0u8; background.len()];
        let mut previous: Option<Vec<u8>> = None;
        let mut episode_start = 0;
        for (i, step) in steps.iter().enumerate() {
            if step.episode != steps[episode_start].episode {
                episode_start = i;
            }
            frame.copy_from_slice(&background);
            draw_step(&mut frame, &layout, &steps[episode_start..=i], options)?;
            let last_of_episode = steps.get(i + 1).is_none_or(|n| n.episode != step.episode);
            let delay = if last_of_episode {
                delay_cs.max(EPISODE_END_PAUSE_CS)
            } else {
                delay_cs
            };
            let mut encoded = palette.frame(&frame, previous.as_deref(), size);
            encoded.delay = delay;
            encoder.write_frame(&encoded).map_err(gif_failure)?;
            match &mut previous {
                Some(p) => p.copy_from_slice(&frame),
                None => previous = Some(frame.clone()),
            }
            on_frame(i + 1);
        }
        let mut file = encoder.into_inner()?;
        file.flush()?;
        Ok(())
    })
}

/// The field without the box, a white title strip above it, and the trace's
/// key at the strip's right end.
fn draw_background(
    buffer: &mut [u8],
    field: &FieldDrawing,
    layout: &FrameLayout,
) -> Result<(), WriteFailure> {
    let root = BitMapBackend::with_buffer(buffer, layout.size_px).into_drawing_area();
    root.fill(&WHITE).map_err(plot_failure)?;
    let (title_area, body) = root.split_vertically(FIELD_TITLE_PX);
    let mut chart = field_chart(&body, (field.width_m, field.height_m))?;
    draw_field_mesh(&mut chart)?;
    draw_scenery(&mut chart, field, layout.px_per_m, false)?;

    // The key: one dot and word per trace colour, right-aligned.
    let key = [
        (TRACE_POSITIVE_RGB, "+ turn"),
        (TRACE_NEGATIVE_RGB, "- turn"),
        (TRACE_NONE_RGB, "none"),
        (TRACE_COLLIDED_RGB, "collided"),
    ];
    let font = TextStyle::from((FONT, 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let y = FIELD_TITLE_PX as i32 / 2;
    let widths: Vec<i32> = key
        .iter()
        .map(|(_, word)| {
            title_area
                .estimate_text_size(word, &font)
                .map_or(40, |(w, _)| w as i32)
        })
        .collect();
    let total: i32 = widths.iter().map(|w| w + 22).sum();
    let mut x = layout.size_px.0 as i32 - FIELD_MARGIN_PX as i32 - total;
    // A frame too narrow for the key goes without it.
    if x > layout.size_px.0 as i32 / 2 {
        for ((colour, word), width) in key.iter().zip(widths) {
            title_area
                .draw(&Circle::new((x + 4, y), 4, rgb(*colour).filled()))
                .map_err(plot_failure)?;
            title_area
                .draw_text(word, &font, (x + 11, y))
                .map_err(plot_failure)?;
            x += width + 22;
        }
    }
    root.present().map_err(plot_failure)?;
    Ok(())
}

/// A box-frame point in field metres.
fn to_field(step: &RenderStep, (u, v): (f64, f64)) -> (f64, f64) {
    let (s, c) = step.heading_deg.to_radians().sin_cos();
    (
        step.centre_m.0 + u * c - v * s,
        step.centre_m.1 + u * s + v * c,
    )
}

/// The six regions as box-frame rectangles `[u0, u1] x [v0, v1]`, R1..R6, a
/// strip `depth` deep a gap `gap` off each face; the two halves of a long
/// face are parted by the gap too.
fn region_rects(shape: BoxShape, depth: f64, gap: f64) -> [[f64; 4]; 6] {
    let (hx, hy) = (shape.half_x_m, shape.half_y_m);
    let (near, far) = (hx + gap, hx + gap + depth);
    let half = gap / 2.0;
    [
        [near, far, half, hy],
        [near, far, -hy, -half],
        [-far, -near, -hy, -half],
        [-far, -near, half, hy],
        [-hx, hx, hy + gap, hy + gap + depth],
        [-hx, hx, -hy - gap - depth, -hy - gap],
    ]
}

/// One frame: the trace of `episode` (the steps of this episode so far, the
/// last one the step drawn), the box, its regions and the step's text.
fn draw_step(
    buffer: &mut [u8],
    layout: &FrameLayout,
    episode: &[RenderStep],
    options: &RenderOptions,
) -> Result<(), WriteFailure> {
    let Some(step) = episode.last() else {
        return Ok(());
    };
    let root = BitMapBackend::with_buffer(buffer, layout.size_px).into_drawing_area();
    let (title_area, body) = root.split_vertically(FIELD_TITLE_PX);
    let mut chart: FieldChart<'_, '_> = field_chart(&body, layout.field_m)?;
    // The trace under the box, so the box covers where it is now.
    draw_trace(&mut chart, episode)?;
    draw_posed_box(&mut chart, step, options.box_shape)?;
    if let Some(counts) = step.agents_per_region {
        let px = 1.0 / layout.px_per_m;
        draw_regions(&mut chart, step, options.box_shape, &counts, px)?;
    }
    let font = TextStyle::from((FONT, 17).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    title_area
        .draw_text(
            &step_caption(step),
            &font,
            (FIELD_MARGIN_PX as i32, FIELD_TITLE_PX as i32 / 2),
        )
        .map_err(plot_failure)?;
    root.present().map_err(plot_failure)?;
    Ok(())
}

/// The path of the box's centre so far, and a dot per earlier step in the
/// colour of what that step did.
fn draw_trace(chart: &mut FieldChart<'_, '_>, episode: &[RenderStep]) -> Result<(), WriteFailure> {
    let centres: Vec<(f64, f64)> = episode.iter().map(|s| s.centre_m).collect();
    if centres.len() > 1 {
        chart
            .draw_series([PathElement::new(
                centres.clone(),
                rgb(TRACE_LINE_RGB).stroke_width(1),
            )])
            .map_err(plot_failure)?;
    }
    let before = &episode[..episode.len().saturating_sub(1)];
    chart
        .draw_series(before.iter().map(|s| {
            let colour = if s.collided {
                TRACE_COLLIDED_RGB
            } else if s.rotation_deg > 0.0 {
                TRACE_POSITIVE_RGB
            } else if s.rotation_deg < 0.0 {
                TRACE_NEGATIVE_RGB
            } else {
                TRACE_NONE_RGB
            };
            Circle::new(s.centre_m, 3, rgb(colour).filled())
        }))
        .map_err(plot_failure)?;
    Ok(())
}

/// The box at the step's pose, with its heading.
fn draw_posed_box(
    chart: &mut FieldChart<'_, '_>,
    step: &RenderStep,
    shape: BoxShape,
) -> Result<(), WriteFailure> {
    let (hx, hy) = (shape.half_x_m, shape.half_y_m);
    let corners = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)].map(|p| to_field(step, p));
    draw_box(chart, &corners, rgb(BOX_RGB).filled())?;
    // The heading, as a stroke inside the box that leaves its centre free.
    chart
        .draw_series([PathElement::new(
            [
                to_field(step, (0.3 * hx, 0.0)),
                to_field(step, (0.85 * hx, 0.0)),
            ],
            BOX_EDGE_RGB.stroke_width(2),
        )])
        .map_err(plot_failure)?;
    Ok(())
}

/// The six regions round the box: a chosen one filled, with its agent count
/// beside it; the others outlined. `px` is one pixel in metres.
fn draw_regions(
    chart: &mut FieldChart<'_, '_>,
    step: &RenderStep,
    shape: BoxShape,
    counts: &[u32; 6],
    px: f64,
) -> Result<(), WriteFailure> {
    let (hx, hy) = (shape.half_x_m, shape.half_y_m);
    let depth = (0.35 * hx.min(hy)).max(7.0 * px);
    let gap = 2.0 * px;
    let label = TextStyle::from((FONT, 14).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    for (rect, &count) in region_rects(shape, depth, gap).iter().zip(counts) {
        let [u0, u1, v0, v1] = *rect;
        let outline = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)].map(|p| to_field(step, p));
        if count == 0 {
            chart
                .draw_series([PathElement::new(
                    closed(&outline),
                    rgb(REGION_OUTLINE_RGB).stroke_width(1),
                )])
                .map_err(plot_failure)?;
            continue;
        }
        chart
            .draw_series([Polygon::new(
                outline.to_vec(),
                rgb(CHOSEN_REGION_RGB).filled(),
            )])
            .map_err(plot_failure)?;
        // The count just outside the strip, away from the box.
        let (cu, cv) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
        let out = 9.0 * px;
        let (lu, lv) = if u0 >= hx {
            (u1 + out, cv)
        } else if u1 <= -hx {
            (u0 - out, cv)
        } else if v0 >= hy {
            (cu, v1 + out)
        } else {
            (cu, v0 - out)
        };
        chart
            .draw_series([Text::new(
                count.to_string(),
                to_field(step, (lu, lv)),
                label.clone(),
            )])
            .map_err(plot_failure)?;
    }
    Ok(())
}

/// The title strip's text: which step, its rotation, and whether it collided.
fn step_caption(step: &RenderStep) -> String {
    let rotation = if step.rotation_deg == 0.0 {
        "0".to_owned()
    } else {
        format!("{:+}", step.rotation_deg)
    };
    let mut text = format!(
        "episode {}, step {}: rotation {rotation} deg",
        step.episode, step.step
    );
    if step.collided {
        text.push_str(", collided");
    }
    text
}

/// Index of the transparent entry: pixels a frame leaves as they were.
const TRANSPARENT: u8 = 255;

/// The file's one palette and the pixel-to-entry lookup.
struct FramePalette {
    /// 256 RGB entries; the last is the transparent one.
    rgb: Vec<u8>,
    entries: Vec<[u8; 3]>,
    /// Every colour seen so far and its nearest entry.
    nearest: HashMap<[u8; 3], u8>,
}

impl FramePalette {
    /// The colours frames draw on top of the field first (so they decode
    /// exactly), then the background's commonest until 255 entries.
    fn new(background: &[u8]) -> FramePalette {
        let mut entries: Vec<[u8; 3]> = Vec::with_capacity(usize::from(TRANSPARENT));
        for (r, g, b) in [
            WHITE_RGB,
            TEXT_RGB,
            BOX_RGB,
            (BOX_EDGE_RGB.0, BOX_EDGE_RGB.1, BOX_EDGE_RGB.2),
            CHOSEN_REGION_RGB,
            REGION_OUTLINE_RGB,
            TRACE_LINE_RGB,
            TRACE_POSITIVE_RGB,
            TRACE_NEGATIVE_RGB,
            TRACE_NONE_RGB,
            TRACE_COLLIDED_RGB,
        ] {
            if !entries.contains(&[r, g, b]) {
                entries.push([r, g, b]);
            }
        }
        let mut counts: HashMap<[u8; 3], u32> = HashMap::new();
        for px in background.chunks_exact(3) {
            *counts.entry([px[0], px[1], px[2]]).or_default() += 1;
        }
        let mut common: Vec<([u8; 3], u32)> = counts.into_iter().collect();
        // Ties broken by colour, so the same field always gives the same file.
        common.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        for (colour, _) in common {
            if entries.len() == usize::from(TRANSPARENT) {
                break;
            }
            if !entries.contains(&colour) {
                entries.push(colour);
            }
        }
        let mut rgb: Vec<u8> = entries.iter().flatten().copied().collect();
        rgb.resize(256 * 3, 0);
        let nearest = entries
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as u8))
            .collect();
        FramePalette {
            rgb,
            entries,
            nearest,
        }
    }

    fn index_of(&mut self, colour: [u8; 3]) -> u8 {
        let entries = &self.entries;
        *self.nearest.entry(colour).or_insert_with(|| {
            let distance = |e: &[u8; 3]| {
                e.iter()
                    .zip(&colour)
                    .map(|(&a, &b)| (i32::from(a) - i32::from(b)).pow(2))
                    .sum::<i32>()
            };
            entries
                .iter()
                .enumerate()
                .min_by_key(|(_, e)| distance(e))
                .map_or(0, |(i, _)| i as u8)
        })
    }

    /// `frame` as a GIF frame: whole when it is the first, else the
    /// rectangle that differs from `previous` with the pixels that do not
    /// differ transparent (a 1-pixel transparent frame if nothing does).
    fn frame(
        &mut self,
        frame: &[u8],
        previous: Option<&[u8]>,
        (w, h): (u32, u32),
    ) -> gif::Frame<'static> {
        let (w, h) = (w as usize, h as usize);
        let Some(previous) = previous else {
            let indices: Vec<u8> = frame
                .chunks_exact(3)
                .map(|p| self.index_of([p[0], p[1], p[2]]))
                .collect();
            return gif::Frame {
                width: w as u16,
                height: h as u16,
                buffer: indices.into(),
                dispose: gif::DisposalMethod::Keep,
                ..gif::Frame::default()
            };
        };
        let differs = |x: usize, y: usize| {
            let i = 3 * (y * w + x);
            frame[i..i + 3] != previous[i..i + 3]
        };
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for y in 0..h {
            let row = 3 * y * w..3 * (y + 1) * w;
            if frame[row.clone()] == previous[row] {
                continue;
            }
            y0 = y0.min(y);
            y1 = y1.max(y + 1);
            let first = (0..w).find(|&x| differs(x, y)).unwrap_or(0);
            let last = (0..w).rev().find(|&x| differs(x, y)).unwrap_or(w - 1);
            x0 = x0.min(first);
            x1 = x1.max(last + 1);
        }
        if y1 == 0 {
            return gif::Frame {
                width: 1,
                height: 1,
                buffer: vec![TRANSPARENT].into(),
                transparent: Some(TRANSPARENT),
                dispose: gif::DisposalMethod::Keep,
                ..gif::Frame::default()
            };
        }
        let mut indices = Vec::with_capacity((x1 - x0) * (y1 - y0));
        for y in y0..y1 {
            for x in x0..x1 {
                let i = 3 * (y * w + x);
                indices.push(if differs(x, y) {
                    self.index_of([frame[i], frame[i + 1], frame[i + 2]])
                } else {
                    TRANSPARENT
                });
            }
        }
        gif::Frame {
            left: x0 as u16,
            top: y0 as u16,
            width: (x1 - x0) as u16,
            height: (y1 - y0) as u16,
            buffer: indices.into(),
            transparent: Some(TRANSPARENT),
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::plot::LabelledPolygon;

    fn field() -> FieldDrawing {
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
                label: String::new(),
                corners_m: vec![(1.0, 1.0), (2.0, 1.0), (2.0, 1.1)],
            }],
        }
    }

    fn options() -> RenderOptions {
        RenderOptions {
            width_px: 480,
            fps: 10,
            box_shape: BoxShape {
                half_x_m: 0.5,
                half_y_m: 2.0,
            },
        }
    }

    fn steps(episodes: u32, per_episode: u32) -> Vec<RenderStep> {
        (0..episodes)
            .flat_map(|e| {
                (0..per_episode).map(move |s| RenderStep {
                    episode: e,
                    step: s,
                    centre_m: (4.0 + f64::from(s) * 0.5, 5.0 - f64::from(e)),
                    heading_deg: 5.0 * f64::from(s),
                    rotation_deg: [5.0, -5.0, 0.0][s as usize % 3],
                    collided: s == 2,
                    agents_per_region: (e == 0).then_some([2, 0, 1, 0, 0, 3]),
                })
            })
            .collect()
    }

    /// Every frame of a GIF composed, as RGBA images of the whole canvas.
    fn decode(path: &Path) -> (u16, u16, Vec<Vec<u8>>, Vec<u16>) {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(File::open(path).unwrap()).unwrap();
        let (w, h) = (decoder.width(), decoder.height());
        let mut canvas = vec![0u8; usize::from(w) * usize::from(h) * 4];
        let (mut frames, mut delays) = (Vec::new(), Vec::new());
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            for y in 0..usize::from(frame.height) {
                for x in 0..usize::from(frame.width) {
                    let src = 4 * (y * usize::from(frame.width) + x);
                    if frame.buffer[src + 3] == 0 {
                        continue;
                    }
                    let (cx, cy) = (x + usize::from(frame.left), y + usize::from(frame.top));
                    let dst = 4 * (cy * usize::from(w) + cx);
                    canvas[dst..dst + 4].copy_from_slice(&frame.buffer[src..src + 4]);
                }
            }
            frames.push(canvas.clone());
            delays.push(frame.delay);
        }
        (w, h, frames, delays)
    }

    fn pixel(frame: &[u8], w: u16, (x, y): (i32, i32)) -> (u8, u8, u8) {
        let i = 4 * (y as usize * usize::from(w) + x as usize);
        (frame[i], frame[i + 1], frame[i + 2])
    }

    #[test]
    fn one_frame_per_step_with_the_box_where_the_step_has_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.gif");
        let steps = steps(2, 4);
        let mut done = Vec::new();
        render_gif(&path, &field(), &steps, &options(), &mut |n| done.push(n)).unwrap();
        assert_eq!(done, (1..=8).collect::<Vec<_>>());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "a temporary file was left behind");

        let (w, h, frames, delays) = decode(&path);
        let layout = FrameLayout::new(24.0, 10.0, 480).unwrap();
        assert_eq!((u32::from(w), u32::from(h)), layout.size_px());
        assert_eq!(frames.len(), steps.len());
        // The end of each episode lingers.
        assert_eq!(delays, vec![10, 10, 10, 100, 10, 10, 10, 100]);
        for (frame, step) in frames.iter().zip(&steps) {
            let centre = layout.pixel_of(step.centre_m);
            assert_eq!(pixel(frame, w, centre), BOX_RGB, "{step:?}");
        }
        // Where the box was at step 0 and no longer is at step 3, 1.5 m on.
        let start = layout.pixel_of((4.0, 5.0));
        assert_ne!(pixel(&frames[3], w, start), BOX_RGB);
        // A corner of the field, far from any box.
        let corner = layout.pixel_of((23.0, 9.5));
        assert_ne!(pixel(&frames[0], w, corner), BOX_RGB);
        // Frame 0 of episode 0 shows R6's strip chosen (3 agents), below the box.
        let below = layout.pixel_of((4.0, 5.0 - 2.0 - 0.2));
        assert_eq!(pixel(&frames[0], w, below), CHOSEN_REGION_RGB);
    }

    #[test]
    fn the_layout_is_the_charts_mapping() {
        let layout = FrameLayout::new(6.0, 4.8, 640).unwrap();
        let (w, h) = layout.size_px();
        assert_eq!(w, 640);
        let plot_w = 640 - 2 * FIELD_MARGIN_PX - FIELD_Y_LABEL_PX;
        assert!((layout.px_per_m() - f64::from(plot_w) / 6.0).abs() < 1e-12);
        let extra = 2 * FIELD_MARGIN_PX + FIELD_X_LABEL_PX + FIELD_TITLE_PX;
        assert_eq!(h - extra, (4.8 * layout.px_per_m()).round() as u32);
        let (x0, y0) = layout.pixel_of((0.0, 0.0));
        let (x1, y1) = layout.pixel_of((6.0, 4.8));
        assert!(
            x1 > x0 && y1 < y0,
            "y grows upwards in metres, down in pixels"
        );
        assert!(((x1 - x0) as f64 - f64::from(plot_w)).abs() <= 1.0);
    }

    #[test]
    fn bad_requests_are_refused_and_write_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.gif");
        let mut none = |_| {};
        let err = render_gif(&path, &field(), &[], &options(), &mut none).unwrap_err();
        assert!(err.to_string().contains("no steps"), "{err}");
        assert!(err.to_string().contains("bad.gif"), "{err}");
        let mut fast = options();
        fast.fps = 0;
        let err = render_gif(&path, &field(), &steps(1, 2), &fast, &mut none).unwrap_err();
        assert!(err.to_string().contains("frame rate"), "{err}");
        let mut narrow = options();
        narrow.width_px = 10;
        let err = render_gif(&path, &field(), &steps(1, 2), &narrow, &mut none).unwrap_err();
        assert!(err.to_string().contains("px wide"), "{err}");
        let mut nan = steps(1, 2);
        nan[1].heading_deg = f64::NAN;
        let err = render_gif(&path, &field(), &nan, &options(), &mut none).unwrap_err();
        assert!(err.to_string().contains("step 1"), "{err}");
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
    }
}
