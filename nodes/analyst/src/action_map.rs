//! Action maps: where, on the field, the team turned the box by how much.
//!
//! [`ActionMaps`] is fed the box world's messages one at a time, in any
//! order — [`RotationEvent`]s (one per step: the rotation the team's pushes
//! gave the box and the pose it pushed from) and [`BoxState`]s (the last one
//! of an episode says `done` and whether it was a `success`) — and keeps, per
//! rotation magnitude, the box centres where it happened and whether each
//! lies in the effective learning region ([`LearningRegion`]). The live
//! analyst node and `boxpush analyze` (offline, from a bag) both feed one,
//! and [`crate::analysis::analyse`] turns it into the threshold and the
//! entropy report.
//!
//! What counts, precisely:
//!
//! - A rotation's **magnitude** is |rotation_deg| / unit_rotation_deg,
//!   rounded to a whole number of units (the world only makes whole units;
//!   an event more than 1e-6 units off the grid is refused, since it means
//!   the config's unit is not the one the data were made with).
//! - Only **applied** rotations go into the maps: an event with `collided`
//!   was a rejected move that did not turn the box; it is counted apart.
//!   Magnitude 0 (no turn) is counted apart too.
//! - One event per (episode, step): a repeat of a pair already seen (the
//!   same message delivered or recorded twice) is dropped and counted, so
//!   every episode's data count once. Episode ids must therefore be unique
//!   across the data (the world numbers episodes from 0 for its lifetime).
//! - An episode has **ended** once any of its `BoxState`s says `done`; it
//!   was successful if any of them says `success`. With
//!   [`ActionMapParams::successful_episodes_only`], only ended, successful
//!   episodes go into the counts, whatever order their events and states
//!   arrived in.
//! - A **run** is one counted episode. With
//!   [`ActionMapParams::distinct_runs_only`], an episode whose events (step,
//!   magnitude, box centre, collided; in step order) are bit-identical to an
//!   earlier counted episode's *from the same source* is a repeat and is left
//!   out: a trained team run greedily repeats one trajectory exactly, and
//!   twenty copies of it are one observation, not twenty. A **source** is one
//!   stretch of episodes from one team ([`ActionMaps::begin_source`]; one bag
//!   per trained seed offline, the one world live); identical runs from two
//!   sources both count, since two seeds that agree are two observations.
//!
//! Everything is kept as plain lists and sets and only summarised when asked
//! ([`ActionMaps::counts`]), so the result does not depend on how the two
//! topics' messages interleave. Feeding a message does no allocation beyond
//! the amortised growth of the event list ([`ActionMaps::reserve`] avoids even
//! that when the number of events is known, as it is for a bag) and a few
//! bytes for each new episode.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hash, Hasher};

use boxpush_msgs::{BoxState, RotationEvent};
use serde::{Deserialize, Serialize};

use crate::params::{ActionMapParams, RegionShape};

/// Largest rotation magnitude accepted, in units. The world can turn the box
/// by at most team size units a step, and `MAX_TEAM_SIZE` is 1000; a larger
/// magnitude is damaged data, and refusing it keeps the per-magnitude tables
/// small.
pub const MAX_MAGNITUDE_UNITS: u32 = 10_000;

/// How far (in units) a rotation may lie from a whole number of units and
/// still count as that number: loose enough for degrees that went through
/// decimal text, tight enough to catch data made with another unit.
const GRID_TOLERANCE_UNITS: f64 = 1e-6;

/// Slack, metres, for "the region lies inside the field", so a corner typed
/// as the field's edge is not refused over rounding.
const FIELD_EDGE_TOLERANCE_M: f64 = 1e-9;

/// Why a learning region or an accumulator's settings were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ActionMapError {
    /// One shape of the region (or the whole region) is unusable.
    #[error("{}: {reason}", region_key(shape.as_deref(), field))]
    Region {
        /// The offending shape's name; `None` for the region as a whole.
        shape: Option<String>,
        /// The shape's field at fault (`rectangle_m` or `polygon_m`), if one.
        field: Option<&'static str>,
        /// What is wrong.
        reason: String,
    },
    /// The unit rotation was zero, negative, NaN or infinite.
    #[error("unit rotation must be a finite number of degrees greater than 0, got {unit_deg} deg")]
    InvalidUnit {
        /// The rejected unit rotation, degrees.
        unit_deg: f64,
    },
    /// The field's size was zero, negative, NaN or infinite.
    #[error("field must have a finite, positive width and height, got {width_m} x {height_m} m")]
    InvalidField {
        /// Width, metres.
        width_m: f64,
        /// Height, metres.
        height_m: f64,
    },
    /// `min_count_per_run` was 0, negative, NaN or infinite.
    #[error("min_count_per_run must be a finite number greater than 0, got {value}")]
    InvalidLimit {
        /// The rejected limit.
        value: f64,
    },
}

/// `learning_region[.<shape>[.<field>]]`: where in the `action_map` config
/// section a region problem is (the config validator names keys with it).
pub fn region_key(shape: Option<&str>, field: &Option<&'static str>) -> String {
    match (shape, field) {
        (Some(shape), Some(field)) => format!("learning_region.{shape}.{field}"),
        (Some(shape), None) => format!("learning_region.{shape}"),
        _ => "learning_region".to_string(),
    }
}

fn region_error(
    shape: &str,
    field: Option<&'static str>,
    reason: impl Into<String>,
) -> ActionMapError {
    ActionMapError::Region {
        shape: Some(shape.to_string()),
        field,
        reason: reason.into(),
    }
}

const RECTANGLE: Option<&str> = Some("rectangle_m");
const POLYGON: Option<&str> = Some("polygon_m");

/// One checked shape, with its bounding box for a quick reject.
#[derive(Debug, Clone, PartialEq)]
struct Shape {
    /// The shape's name in the config.
    name: String,
    /// Corners in order (4 for a rectangle).
    corners: Vec<(f64, f64)>,
    /// Rectangles take the exact closed test; polygons the crossing test.
    is_rectangle: bool,
    min: (f64, f64),
    max: (f64, f64),
}

impl Shape {
    fn contains(&self, x: f64, y: f64) -> bool {
        if x < self.min.0 || x > self.max.0 || y < self.min.1 || y > self.max.1 {
            return false;
        }
        // The bounding box of a rectangle is the rectangle.
        self.is_rectangle || polygon_contains(&self.corners, x, y)
    }
}

/// Crossing-number test; points on an edge count as inside, like a
/// rectangle's edges, so a rectangle typed as a polygon gives the same
/// counts.
fn polygon_contains(corners: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut inside = false;
    let mut j = corners.len() - 1;
    for i in 0..corners.len() {
        let (xi, yi) = corners[i];
        let (xj, yj) = corners[j];
        let cross = (xj - xi) * (y - yi) - (yj - yi) * (x - xi);
        let on_edge = cross == 0.0
            && x >= xi.min(xj)
            && x <= xi.max(xj)
            && y >= yi.min(yj)
            && y <= yi.max(yj);
        if on_edge {
            return true;
        }
        if (yi > y) != (yj > y) && x < xi + (y - yi) * (xj - xi) / (yj - yi) {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Orientation of the triangle (a, b, c): > 0 counter-clockwise.
fn orient(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
}

fn on_segment(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> bool {
    p.0 >= a.0.min(b.0) && p.0 <= a.0.max(b.0) && p.1 >= a.1.min(b.1) && p.1 <= a.1.max(b.1)
}

/// Whether the closed segments ab and cd share a point.
fn segments_meet(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> bool {
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// The effective learning region: a union of rectangles and polygons in the
/// world frame, checked to be usable and to lie inside the field.
#[derive(Debug, Clone, PartialEq)]
pub struct LearningRegion {
    shapes: Vec<Shape>,
}

impl LearningRegion {
    /// Checks every shape against a `width_m` x `height_m` field (origin at
    /// the lower-left corner) and builds the region. Refused: an empty
    /// list; non-finite numbers; a rectangle with no width or height; a
    /// polygon with fewer than 3 corners, a repeated corner, no area or
    /// crossing edges; any shape reaching outside the field.
    pub fn new(
        shapes: &BTreeMap<String, RegionShape>,
        width_m: f64,
        height_m: f64,
    ) -> Result<Self, ActionMapError> {
        if !(width_m.is_finite() && width_m > 0.0 && height_m.is_finite() && height_m > 0.0) {
            return Err(ActionMapError::InvalidField { width_m, height_m });
        }
        if shapes.is_empty() {
            return Err(ActionMapError::Region {
                shape: None,
                field: None,
                reason: "is empty: it needs at least one named shape with a rectangle_m or a \
                         polygon_m"
                    .to_string(),
            });
        }
        let mut checked = Vec::with_capacity(shapes.len());
        for (name, shape) in shapes {
            let (corners, is_rectangle, field) =
                match (&shape.rectangle_m, &shape.polygon_m) {
                    (Some(r), None) => (check_rectangle(name, r)?, true, RECTANGLE),
                    (None, Some(p)) => (check_polygon(name, p)?, false, POLYGON),
                    (Some(_), Some(_)) => return Err(region_error(
                        name,
                        None,
                        "has both rectangle_m and polygon_m; give one (add another shape for the \
                         other)",
                    )),
                    (None, None) => {
                        return Err(region_error(
                            name,
                            None,
                            "has neither rectangle_m [x_min, x_max, y_min, y_max] nor polygon_m \
                         [x0, y0, x1, y1, ...]",
                        ))
                    }
                };
            let min = corners.iter().fold((f64::INFINITY, f64::INFINITY), |m, c| {
                (m.0.min(c.0), m.1.min(c.1))
            });
            let max = corners
                .iter()
                .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |m, c| {
                    (m.0.max(c.0), m.1.max(c.1))
                });
            let tol = FIELD_EDGE_TOLERANCE_M;
            if min.0 < -tol || min.1 < -tol || max.0 > width_m + tol || max.1 > height_m + tol {
                return Err(region_error(
                    name,
                    field,
                    format!(
                        "reaches outside the {width_m} x {height_m} m field: it spans x {} to {} \
                         and y {} to {} m",
                        min.0, max.0, min.1, max.1
                    ),
                ));
            }
            checked.push(Shape {
                name: name.clone(),
                corners,
                is_rectangle,
                min,
                max,
            });
        }
        Ok(Self { shapes: checked })
    }

    /// Whether the point (metres) lies in the region (edges included).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        self.shapes.iter().any(|s| s.contains(x_m, y_m))
    }

    /// Each shape's name and corners in order, for drawing.
    pub fn outlines(&self) -> impl Iterator<Item = (&str, &[(f64, f64)])> + '_ {
        self.shapes
            .iter()
            .map(|s| (s.name.as_str(), s.corners.as_slice()))
    }
}

fn check_rectangle(name: &str, r: &[f64]) -> Result<Vec<(f64, f64)>, ActionMapError> {
    let &[x_min, x_max, y_min, y_max] = r else {
        return Err(region_error(
            name,
            RECTANGLE,
            format!(
                "needs 4 numbers [x_min, x_max, y_min, y_max], got {}",
                r.len()
            ),
        ));
    };
    if r.iter().any(|v| !v.is_finite()) {
        return Err(region_error(
            name,
            RECTANGLE,
            format!("has a coordinate that is not a finite number: {r:?}"),
        ));
    }
    if x_min >= x_max || y_min >= y_max {
        return Err(region_error(
            name,
            RECTANGLE,
            format!(
                "is degenerate: needs x_min < x_max and y_min < y_max, got x {x_min} to {x_max} \
                 and y {y_min} to {y_max}"
            ),
        ));
    }
    Ok(vec![
        (x_min, y_min),
        (x_max, y_min),
        (x_max, y_max),
        (x_min, y_max),
    ])
}

fn check_polygon(name: &str, flat: &[f64]) -> Result<Vec<(f64, f64)>, ActionMapError> {
    if !flat.len().is_multiple_of(2) {
        return Err(region_error(
            name,
            POLYGON,
            format!(
                "needs x, y pairs [x0, y0, x1, y1, ...], got an odd count of {} numbers",
                flat.len()
            ),
        ));
    }
    if flat.len() < 6 {
        return Err(region_error(
            name,
            POLYGON,
            format!("needs at least 3 corners, got {}", flat.len() / 2),
        ));
    }
    let corners: Vec<(f64, f64)> = flat.chunks_exact(2).map(|p| (p[0], p[1])).collect();
    if let Some(i) = corners
        .iter()
        .position(|c| !(c.0.is_finite() && c.1.is_finite()))
    {
        return Err(region_error(
            name,
            POLYGON,
            format!("corner {i} is not a pair of finite numbers"),
        ));
    }
    let n = corners.len();
    for i in 0..n {
        if corners[i] == corners[(i + 1) % n] {
            return Err(region_error(
                name,
                POLYGON,
                format!(
                    "is degenerate: corners {i} and {} are the same point {:?}",
                    (i + 1) % n,
                    corners[i]
                ),
            ));
        }
    }
    // Non-adjacent edges must not meet; O(n^2) is nothing for hand-typed
    // polygons.
    for i in 0..n {
        for j in (i + 1)..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            if segments_meet(
                corners[i],
                corners[(i + 1) % n],
                corners[j],
                corners[(j + 1) % n],
            ) {
                return Err(region_error(
                    name,
                    POLYGON,
                    format!(
                        "crosses itself: edge {i}-{} meets edge {j}-{}",
                        (i + 1) % n,
                        (j + 1) % n
                    ),
                ));
            }
        }
    }
    let twice_area: f64 = (0..n)
        .map(|i| {
            let (a, b) = (corners[i], corners[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum();
    if twice_area.abs() <= 1e-12 {
        return Err(region_error(
            name,
            POLYGON,
            "is degenerate: its corners enclose no area (all on one line?)",
        ));
    }
    Ok(corners)
}

/// Two runs' events, each in step order, are bit-identical.
fn same_run(a: &[&MapEvent], b: &[&MapEvent]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            (x.step, x.magnitude_units, x.collided) == (y.step, y.magnitude_units, y.collided)
                && x.x_m.to_bits() == y.x_m.to_bits()
                && x.y_m.to_bits() == y.y_m.to_bits()
        })
}

/// A rotation event as the maps keep it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MapEvent {
    /// Episode id.
    pub episode: u32,
    /// Step within the episode.
    pub step: u32,
    /// |rotation| in whole units.
    pub magnitude_units: u32,
    /// Box centre before the step, metres.
    pub x_m: f64,
    /// Box centre before the step, metres.
    pub y_m: f64,
    /// The centre lies in the learning region.
    pub inside: bool,
    /// The move was rejected (the rotation did not happen).
    pub collided: bool,
}

/// Why one rotation event was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EventError {
    /// The rotation or the box centre is NaN or infinite.
    #[error(
        "rotation event of episode {episode} step {step} has a non-finite value (rotation \
         {rotation_deg} deg, centre ({x_m}, {y_m}) m)"
    )]
    NonFinite {
        /// Episode id.
        episode: u32,
        /// Step.
        step: u32,
        /// The rotation, degrees.
        rotation_deg: f64,
        /// The centre, metres.
        x_m: f64,
        /// The centre, metres.
        y_m: f64,
    },
    /// The rotation is not a whole number of units.
    #[error(
        "rotation event of episode {episode} step {step} turns {rotation_deg} deg, which is not a \
         whole number of the unit rotation {unit_deg} deg (was the data made with another \
         push.unit_rotation_deg?)"
    )]
    OffGrid {
        /// Episode id.
        episode: u32,
        /// Step.
        step: u32,
        /// The rotation, degrees.
        rotation_deg: f64,
        /// The configured unit, degrees.
        unit_deg: f64,
    },
    /// The rotation exceeds `MAX_MAGNITUDE_UNITS`.
    #[error(
        "rotation event of episode {episode} step {step} turns {rotation_deg} deg, more than \
         {limit} units of {unit_deg} deg"
    )]
    TooLarge {
        /// Episode id.
        episode: u32,
        /// Step.
        step: u32,
        /// The rotation, degrees.
        rotation_deg: f64,
        /// The configured unit, degrees.
        unit_deg: f64,
        /// `MAX_MAGNITUDE_UNITS`.
        limit: u32,
    },
    /// An event for this (episode, step) was already taken; this one was
    /// dropped. Not damage as such: callers usually just count it.
    #[error("a second rotation event for episode {episode} step {step} was dropped")]
    Duplicate {
        /// Episode id.
        episode: u32,
        /// Step.
        step: u32,
    },
}

/// Events refused so far, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RejectedEvents {
    /// Non-finite rotation or centre.
    pub non_finite: u64,
    /// Rotation off the unit grid.
    pub off_grid: u64,
    /// Rotation above `MAX_MAGNITUDE_UNITS`.
    pub too_large: u64,
    /// Second and later events for one (episode, step).
    pub duplicate: u64,
}

impl RejectedEvents {
    /// Events refused as damaged (everything but duplicates).
    pub fn damaged(&self) -> u64 {
        self.non_finite + self.off_grid + self.too_large
    }
}

/// How an episode ended, from its `done` states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct EpisodeEnd {
    success: bool,
}

/// splitmix64's finaliser as the hash of an (episode, step) key: the keys
/// are dense small integers, which SipHash would spend most of the per-event
/// time on; the result does not depend on the hash (only membership is
/// asked), so nothing about the output changes with it.
#[derive(Debug, Default, Clone, Copy)]
struct StepKeyHasher(u64);

impl Hasher for StepKeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(self.0 ^ u64::from(b));
        }
    }

    fn write_u32(&mut self, n: u32) {
        self.write_u64(u64::from(n));
    }

    fn write_u64(&mut self, n: u64) {
        let mut z = n.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        self.0 = z ^ (z >> 31);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

type StepKeys = HashSet<u64, BuildHasherDefault<StepKeyHasher>>;

/// Steps below this are kept as one bit each per episode (the world's episodes have
/// `episode.max_steps` = 150 steps); later steps go to a set of (episode, step) keys.
const DENSE_STEPS: u32 = 256;
const DENSE_WORDS: usize = (DENSE_STEPS / 64) as usize;

/// The (episode, step) pairs that have an event. Events come in runs of one episode, so the
/// common case is a bit test in the last episode's bitset: no hashing, and a few cache lines
/// for all the data instead of a set of a million keys.
#[derive(Debug, Clone, Default)]
struct SeenSteps {
    /// Episode → its bitset in `dense`.
    slots: HashMap<u32, usize, BuildHasherDefault<StepKeyHasher>>,
    dense: Vec<[u64; DENSE_WORDS]>,
    /// The episode looked up last, and its slot.
    last: Option<(u32, usize)>,
    /// Steps from `DENSE_STEPS` on.
    sparse: StepKeys,
}

impl SeenSteps {
    /// Marks (episode, step) seen; `false` if it already was (and then nothing changes).
    fn insert(&mut self, episode: u32, step: u32) -> bool {
        if step >= DENSE_STEPS {
            return self
                .sparse
                .insert((u64::from(episode) << 32) | u64::from(step));
        }
        let slot = match self.last {
            Some((last, slot)) if last == episode => slot,
            _ => {
                let fresh = self.dense.len();
                let slot = *self.slots.entry(episode).or_insert(fresh);
                if slot == fresh {
                    self.dense.push([0; DENSE_WORDS]);
                }
                self.last = Some((episode, slot));
                slot
            }
        };
        let (word, bit) = ((step / 64) as usize, 1u64 << (step % 64));
        let Some(words) = self.dense.get_mut(slot) else {
            return false; // unreachable: every slot has its bitset
        };
        let fresh = words[word] & bit == 0;
        words[word] |= bit;
        fresh
    }
}

/// Counts for one rotation magnitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagnitudeCount {
    /// The magnitude, whole units (1, 2, ...).
    pub magnitude_units: u32,
    /// The magnitude in degrees.
    pub degrees: f64,
    /// Applied rotations with the box centre in the learning region.
    pub inside: u64,
    /// Counted runs with at least one of those (at most `inside`): the
    /// threshold rule's confidence counts runs, not rotations, for its lower
    /// bound (see [`crate::analysis`]).
    pub runs_inside: u64,
    /// Applied rotations elsewhere.
    pub outside: u64,
    /// Rejected (colliding) rotations in the region; not in `inside`.
    pub collided_inside: u64,
    /// Rejected rotations elsewhere; not in `outside`.
    pub collided_outside: u64,
}

/// What went into the counts, and what did not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagnitudeCounts {
    /// One row per magnitude 1..=largest seen (applied or collided), in
    /// order; rows of magnitudes that never happened are zero.
    pub rows: Vec<MagnitudeCount>,
    /// Largest applied magnitude, 0 when there was none.
    pub largest_applied_units: u32,
    /// Applied events with no rotation (magnitude 0).
    pub zero_rotation_events: u64,
    /// Events counted (every magnitude, collided included).
    pub events_counted: u64,
    /// Events left out: their episode did not (yet) end in success (only
    /// with `successful_episodes_only`) or repeats a counted run.
    pub events_excluded: u64,
    /// Runs counted: episodes whose events went into the counts.
    pub episodes_counted: u64,
    /// Episodes with events left out because they did not end in success.
    pub episodes_excluded: u64,
    /// Episodes left out as repeats of a counted run of their source.
    pub repeats_folded: u64,
    /// Sources (trained teams, bags) among the counted runs.
    pub sources: u64,
}

impl MagnitudeCounts {
    /// The row for `units` (>= 1), if it is in the table.
    pub fn row(&self, units: u32) -> Option<&MagnitudeCount> {
        units.checked_sub(1).and_then(|i| self.rows.get(i as usize))
    }

    /// Applied rotations of `units` inside the region; 0 beyond the table.
    pub fn inside(&self, units: u32) -> u64 {
        self.row(units).map_or(0, |r| r.inside)
    }
}

/// The accumulator; see the module documentation.
#[derive(Debug, Clone)]
pub struct ActionMaps {
    unit_rotation_deg: f64,
    params: ActionMapParams,
    region: LearningRegion,
    events: Vec<MapEvent>,
    seen_steps: SeenSteps,
    /// Episodes with at least one taken rotation event.
    rotation_episodes: BTreeSet<u32>,
    /// The last episode added to `rotation_episodes`: events come in runs of
    /// one episode, so this skips the set for all but the first of a run.
    last_rotation_episode: Option<u32>,
    ended: BTreeMap<u32, EpisodeEnd>,
    /// The first episode of each source after the first, ascending.
    source_starts: Vec<u32>,
    states: u64,
    rejected: RejectedEvents,
}

/// The runs that go into the counts: see the module documentation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CountedRuns {
    /// Each counted episode and its source (0, 1, ...).
    pub source_of: BTreeMap<u32, u32>,
    /// Episodes left out as repeats of a counted one from the same source.
    pub repeats: u64,
    /// Episodes with events left out because they did not end in success.
    pub unsuccessful: u64,
}

impl CountedRuns {
    /// Whether `episode`'s events go into the counts.
    pub fn counts(&self, episode: u32) -> bool {
        self.source_of.contains_key(&episode)
    }

    /// Distinct sources among the counted runs.
    pub fn sources(&self) -> u64 {
        self.source_of.values().collect::<BTreeSet<_>>().len() as u64
    }
}

impl ActionMaps {
    /// An empty accumulator for a world whose pushes turn the box by
    /// `unit_rotation_deg` (the world config's `push.unit_rotation_deg`) on
    /// a `field_width_m` x `field_height_m` field.
    pub fn new(
        unit_rotation_deg: f64,
        params: &ActionMapParams,
        field_width_m: f64,
        field_height_m: f64,
    ) -> Result<Self, ActionMapError> {
        if !(unit_rotation_deg.is_finite() && unit_rotation_deg > 0.0) {
            return Err(ActionMapError::InvalidUnit {
                unit_deg: unit_rotation_deg,
            });
        }
        if !(params.min_count_per_run.is_finite() && params.min_count_per_run > 0.0) {
            return Err(ActionMapError::InvalidLimit {
                value: params.min_count_per_run,
            });
        }
        let region = LearningRegion::new(&params.learning_region, field_width_m, field_height_m)?;
        Ok(Self {
            unit_rotation_deg,
            params: params.clone(),
            region,
            events: Vec::new(),
            seen_steps: SeenSteps::default(),
            rotation_episodes: BTreeSet::new(),
            last_rotation_episode: None,
            ended: BTreeMap::new(),
            source_starts: Vec::new(),
            states: 0,
            rejected: RejectedEvents::default(),
        })
    }

    /// Makes room for `events` more rotation events, so that adding them
    /// allocates nothing.
    pub fn reserve(&mut self, events: usize) {
        self.events.reserve(events);
    }

    /// Takes one rotation event. An `Err` says why it was not taken (it is
    /// also counted in [`ActionMaps::rejected`]); the accumulator is
    /// unchanged by a refused event.
    pub fn add_rotation(&mut self, event: &RotationEvent) -> Result<(), EventError> {
        let (episode, step) = (event.episode, event.step);
        let rotation_deg = event.rotation_deg;
        if !(rotation_deg.is_finite() && event.box_x_m.is_finite() && event.box_y_m.is_finite()) {
            self.rejected.non_finite += 1;
            return Err(EventError::NonFinite {
                episode,
                step,
                rotation_deg,
                x_m: event.box_x_m,
                y_m: event.box_y_m,
            });
        }
        let unit_deg = self.unit_rotation_deg;
        let units = rotation_deg.abs() / unit_deg;
        let rounded = units.round();
        if rounded > f64::from(MAX_MAGNITUDE_UNITS) {
            self.rejected.too_large += 1;
            return Err(EventError::TooLarge {
                episode,
                step,
                rotation_deg,
                unit_deg,
                limit: MAX_MAGNITUDE_UNITS,
            });
        }
        if (units - rounded).abs() > GRID_TOLERANCE_UNITS {
            self.rejected.off_grid += 1;
            return Err(EventError::OffGrid {
                episode,
                step,
                rotation_deg,
                unit_deg,
            });
        }
        if !self.seen_steps.insert(episode, step) {
            self.rejected.duplicate += 1;
            return Err(EventError::Duplicate { episode, step });
        }
        if self.last_rotation_episode != Some(episode) {
            self.rotation_episodes.insert(episode);
            self.last_rotation_episode = Some(episode);
        }
        self.events.push(MapEvent {
            episode,
            step,
            // In 0..=MAX_MAGNITUDE_UNITS, checked above.
            magnitude_units: rounded as u32,
            x_m: event.box_x_m,
            y_m: event.box_y_m,
            inside: self.region.contains(event.box_x_m, event.box_y_m),
            collided: event.collided,
        });
        Ok(())
    }

    /// Takes one state: a `done` state ends its episode (once, however many
    /// arrive; `success` if any says so). Other states are only counted.
    pub fn add_state(&mut self, state: &BoxState) {
        self.states += 1;
        if state.done {
            self.ended
                .entry(state.episode)
                .and_modify(|end| end.success |= state.success)
                .or_insert(EpisodeEnd {
                    success: state.success,
                });
        }
    }

    /// The unit rotation, degrees.
    pub fn unit_rotation_deg(&self) -> f64 {
        self.unit_rotation_deg
    }

    /// The settings the maps were made with.
    pub fn params(&self) -> &ActionMapParams {
        &self.params
    }

    /// The learning region.
    pub fn region(&self) -> &LearningRegion {
        &self.region
    }

    /// Every taken rotation event, in the order taken.
    pub fn events(&self) -> &[MapEvent] {
        &self.events
    }

    /// One past the largest episode id of any event or state taken so far (0 when
    /// empty): where the episodes of a further run can start without meeting these.
    pub fn next_free_episode(&self) -> u32 {
        let last_rotation = self.rotation_episodes.last().copied();
        let last_end = self.ended.keys().next_back().copied();
        last_rotation
            .max(last_end)
            .map_or(0, |e| e.saturating_add(1))
    }

    /// Starts a new source (see the module documentation): the episodes from
    /// [`ActionMaps::next_free_episode`] on belong to it. Returns that episode
    /// id, the offset a caller adds to the new source's own episode numbers.
    pub fn begin_source(&mut self) -> u32 {
        let start = self.next_free_episode();
        if start > 0 && self.source_starts.last() != Some(&start) {
            self.source_starts.push(start);
        }
        start
    }

    /// The source `episode` belongs to.
    fn source_of(&self, episode: u32) -> u32 {
        // At most u32::MAX sources, since each holds at least one episode id.
        self.source_starts.partition_point(|&s| s <= episode) as u32
    }

    /// Distinct episodes that have ended (a `done` state arrived).
    pub fn episodes_ended(&self) -> u64 {
        self.ended.len() as u64
    }

    /// Distinct episodes that ended in success.
    pub fn episodes_succeeded(&self) -> u64 {
        self.ended.values().filter(|e| e.success).count() as u64
    }

    /// Distinct episodes with at least one taken rotation event.
    pub fn episodes_with_rotations(&self) -> u64 {
        self.rotation_episodes.len() as u64
    }

    /// States taken.
    pub fn states(&self) -> u64 {
        self.states
    }

    /// Events refused so far.
    pub fn rejected(&self) -> RejectedEvents {
        self.rejected
    }

    /// Whether `episode` passes the success filter.
    fn successful_if_asked(&self, episode: u32) -> bool {
        !self.params.successful_episodes_only
            || self.ended.get(&episode).is_some_and(|end| end.success)
    }

    /// The runs that go into the counts: successful (if asked) and, with
    /// `distinct_runs_only`, not a repeat of an earlier run of their source.
    pub fn counted_runs(&self) -> CountedRuns {
        let mut runs = CountedRuns::default();
        let mut by_episode: BTreeMap<u32, Vec<&MapEvent>> = BTreeMap::new();
        for event in &self.events {
            by_episode.entry(event.episode).or_default().push(event);
        }
        // (source, fingerprint) -> the counted episodes with it; a full comparison
        // settles a shared fingerprint, so a hash collision cannot fold two runs.
        let mut seen: HashMap<(u32, u64), Vec<Vec<&MapEvent>>> = HashMap::new();
        for (episode, mut events) in by_episode {
            if !self.successful_if_asked(episode) {
                runs.unsuccessful += 1;
                continue;
            }
            let source = self.source_of(episode);
            if self.params.distinct_runs_only {
                events.sort_unstable_by_key(|e| e.step);
                let mut hasher = std::collections::hash_map::DefaultHasher::new();
                for e in &events {
                    (
                        e.step,
                        e.magnitude_units,
                        e.x_m.to_bits(),
                        e.y_m.to_bits(),
                        e.collided,
                    )
                        .hash(&mut hasher);
                }
                let earlier = seen.entry((source, hasher.finish())).or_default();
                if earlier.iter().any(|run| same_run(run, &events)) {
                    runs.repeats += 1;
                    continue;
                }
                earlier.push(events);
            }
            runs.source_of.insert(episode, source);
        }
        runs
    }

    /// The events that go into the counts (see the module documentation).
    pub fn counted_events(&self) -> impl Iterator<Item = &MapEvent> + '_ {
        let runs = self.counted_runs();
        self.events.iter().filter(move |e| runs.counts(e.episode))
    }

    /// Counts per magnitude over the events that go into the counts.
    pub fn counts(&self) -> MagnitudeCounts {
        let runs = self.counted_runs();
        let counted_events = || self.events.iter().filter(|e| runs.counts(e.episode));
        let largest = counted_events()
            .map(|e| e.magnitude_units)
            .max()
            .unwrap_or(0);
        let mut rows: Vec<MagnitudeCount> = (1..=largest)
            .map(|units| MagnitudeCount {
                magnitude_units: units,
                degrees: f64::from(units) * self.unit_rotation_deg,
                inside: 0,
                runs_inside: 0,
                outside: 0,
                collided_inside: 0,
                collided_outside: 0,
            })
            .collect();
        // (magnitude, episode) pairs with an applied rotation inside.
        let mut runs_inside: BTreeSet<(u32, u32)> = BTreeSet::new();
        let mut zero = 0;
        let mut counted = 0;
        let mut largest_applied = 0;
        for event in counted_events() {
            counted += 1;
            let Some(row) = event
                .magnitude_units
                .checked_sub(1)
                .and_then(|i| rows.get_mut(i as usize))
            else {
                if !event.collided {
                    zero += 1;
                }
                continue;
            };
            match (event.collided, event.inside) {
                (false, true) => {
                    row.inside += 1;
                    if runs_inside.insert((event.magnitude_units, event.episode)) {
                        row.runs_inside += 1;
                    }
                }
                (false, false) => row.outside += 1,
                (true, true) => row.collided_inside += 1,
                (true, false) => row.collided_outside += 1,
            }
            if !event.collided {
                largest_applied = largest_applied.max(event.magnitude_units);
            }
        }
        MagnitudeCounts {
            rows,
            largest_applied_units: largest_applied,
            zero_rotation_events: zero,
            events_counted: counted,
            events_excluded: self.events.len() as u64 - counted,
            episodes_counted: runs.source_of.len() as u64,
            episodes_excluded: runs.unsuccessful,
            repeats_folded: runs.repeats,
            sources: runs.sources(),
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn region(shapes: Vec<(&str, RegionShape)>) -> BTreeMap<String, RegionShape> {
        shapes
            .into_iter()
            .map(|(name, shape)| (name.to_string(), shape))
            .collect()
    }

    fn params(successful_only: bool) -> ActionMapParams {
        ActionMapParams {
            learning_region: region(vec![(
                "approach",
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]),
            min_count_per_run: 0.5,
            successful_episodes_only: successful_only,
            distinct_runs_only: true,
        }
    }

    fn event(episode: u32, step: u32, rotation_deg: f64, x: f64) -> RotationEvent {
        RotationEvent {
            episode,
            step,
            rotation_deg,
            box_x_m: x,
            box_y_m: 5.0,
            heading_deg: 0.0,
            collided: false,
            team_size: 10,
            pushing_agents: 10,
        }
    }

    fn done(episode: u32, success: bool) -> BoxState {
        BoxState {
            episode,
            done: true,
            success,
            ..BoxState::default()
        }
    }

    #[test]
    fn rectangles_and_polygons_agree_and_edges_count() {
        let rect = LearningRegion::new(&params(true).learning_region, 24.0, 10.0).unwrap();
        let poly = LearningRegion::new(
            &region(vec![(
                "p",
                RegionShape::polygon(&[(7.0, 0.0), (12.0, 0.0), (12.0, 10.0), (7.0, 10.0)]),
            )]),
            24.0,
            10.0,
        )
        .unwrap();
        for (x, y) in [
            (7.0, 5.0),
            (12.0, 10.0),
            (9.0, 0.0),
            (6.99, 5.0),
            (12.01, 3.0),
            (8.0, 4.0),
        ] {
            assert_eq!(rect.contains(x, y), poly.contains(x, y), "({x}, {y})");
        }
        assert!(rect.contains(7.0, 0.0) && !rect.contains(6.9, 0.0));
        // A triangle: (8, 1) is inside, (11, 9) is not.
        let tri = LearningRegion::new(
            &region(vec![(
                "t",
                RegionShape::polygon(&[(7.0, 0.0), (12.0, 0.0), (7.0, 10.0)]),
            )]),
            24.0,
            10.0,
        )
        .unwrap();
        assert!(tri.contains(8.0, 1.0) && !tri.contains(11.0, 9.0));
    }

    #[test]
    fn bad_regions_are_refused_naming_the_shape() {
        let check = |shapes: Vec<(&str, RegionShape)>| {
            LearningRegion::new(&region(shapes), 24.0, 10.0)
                .unwrap_err()
                .to_string()
        };
        let rect = RegionShape::rectangle;
        let poly = |corners: &[(f64, f64)]| RegionShape::polygon(corners);
        assert!(check(vec![]).starts_with("learning_region: is empty"));
        let e = check(vec![
            ("a", rect(1.0, 2.0, 1.0, 2.0)),
            ("b", rect(5.0, 5.0, 0.0, 1.0)),
        ]);
        assert!(
            e.starts_with("learning_region.b.rectangle_m: is degenerate"),
            "{e}"
        );
        let e = check(vec![("a", rect(20.0, 30.0, 0.0, 1.0))]);
        assert!(e.contains("reaches outside the 24 x 10 m field"), "{e}");
        let e = check(vec![("a", rect(f64::NAN, 3.0, 0.0, 1.0))]);
        assert!(e.contains("not a finite number"), "{e}");
        let short = RegionShape {
            rectangle_m: Some(vec![1.0, 2.0, 3.0]),
            polygon_m: None,
        };
        assert!(check(vec![("a", short)]).contains("needs 4 numbers"));
        let both = RegionShape {
            rectangle_m: Some(vec![1.0, 2.0, 1.0, 2.0]),
            polygon_m: Some(vec![1.0, 1.0, 2.0, 1.0, 2.0, 2.0]),
        };
        let e = check(vec![("a", both)]);
        assert!(e.starts_with("learning_region.a: has both"), "{e}");
        let neither = RegionShape {
            rectangle_m: None,
            polygon_m: None,
        };
        assert!(check(vec![("a", neither)]).contains("has neither"));
        let e = check(vec![("p", poly(&[(1.0, 1.0), (2.0, 2.0)]))]);
        assert!(
            e.starts_with("learning_region.p.polygon_m: needs at least 3 corners, got 2"),
            "{e}"
        );
        let odd = RegionShape {
            rectangle_m: None,
            polygon_m: Some(vec![1.0, 1.0, 2.0, 1.0, 2.0]),
        };
        assert!(check(vec![("p", odd)]).contains("odd count of 5"));
        let e = check(vec![("p", poly(&[(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]))]);
        assert!(e.contains("no area"), "{e}");
        let e = check(vec![("p", poly(&[(1.0, 1.0), (1.0, 1.0), (3.0, 3.0)]))]);
        assert!(e.contains("same point"), "{e}");
        // A bow tie.
        let e = check(vec![(
            "p",
            poly(&[(1.0, 1.0), (3.0, 3.0), (3.0, 1.0), (1.0, 3.0)]),
        )]);
        assert!(e.contains("crosses itself"), "{e}");
        let e = LearningRegion::new(&params(true).learning_region, 0.0, 10.0).unwrap_err();
        assert!(matches!(e, ActionMapError::InvalidField { .. }));
    }

    #[test]
    fn counts_split_by_magnitude_region_and_collision() {
        let mut maps = ActionMaps::new(5.0, &params(false), 24.0, 10.0).unwrap();
        let events = [
            event(0, 0, 5.0, 8.0),             // 1 unit inside
            event(0, 1, -5.0, 8.0),            // 1 unit inside (sign does not matter)
            event(0, 2, 10.0, 4.0),            // 2 units outside
            event(0, 3, 0.0, 8.0),             // no turn
            event(0, 4, 15.0, 9.0),            // 3 units inside
            event(0, 5, 4.999_999_999_9, 3.0), // 1 unit, decimal noise
        ];
        for e in &events {
            maps.add_rotation(e).unwrap();
        }
        let mut collided = event(0, 6, 20.0, 8.0);
        collided.collided = true;
        maps.add_rotation(&collided).unwrap();
        let c = maps.counts();
        let got: Vec<(u32, u64, u64, u64)> = c
            .rows
            .iter()
            .map(|r| (r.magnitude_units, r.inside, r.outside, r.collided_inside))
            .collect();
        assert_eq!(
            got,
            vec![(1, 2, 1, 0), (2, 0, 1, 0), (3, 1, 0, 0), (4, 0, 0, 1)]
        );
        assert_eq!(c.largest_applied_units, 3);
        assert_eq!(c.zero_rotation_events, 1);
        assert_eq!(c.events_counted, 7);
        assert_eq!(c.rows[1].degrees, 10.0);
        assert_eq!(c.episodes_counted, 1);
    }

    #[test]
    fn damaged_events_are_refused_and_counted() {
        let mut maps = ActionMaps::new(5.0, &params(false), 24.0, 10.0).unwrap();
        assert!(matches!(
            maps.add_rotation(&event(0, 0, f64::NAN, 8.0)),
            Err(EventError::NonFinite { .. })
        ));
        assert!(matches!(
            maps.add_rotation(&event(0, 1, 7.0, 8.0)),
            Err(EventError::OffGrid { .. })
        ));
        let e = maps.add_rotation(&event(0, 2, 1e9, 8.0)).unwrap_err();
        assert!(matches!(e, EventError::TooLarge { .. }), "{e}");
        let mut far = event(0, 3, 5.0, f64::INFINITY);
        far.box_y_m = 1.0;
        assert!(maps.add_rotation(&far).is_err());
        let r = maps.rejected();
        assert_eq!((r.non_finite, r.off_grid, r.too_large), (2, 1, 1));
        assert_eq!(r.damaged(), 4);
        assert!(maps.events().is_empty());
        assert!(maps.counts().rows.is_empty());
    }

    #[test]
    fn an_episode_counts_once_whatever_the_interleaving() {
        // Two successful episodes and one failed, each with events and a
        // done state (three distinct runs); feed them in several orders,
        // with repeats.
        let mut messages: Vec<Result<RotationEvent, BoxState>> = Vec::new();
        for episode in 0..3u32 {
            for step in 0..6u32 {
                let deg = 5.0 * f64::from(step % 3 + 1);
                let x = 6.0 + f64::from(step) + 0.1 * f64::from(episode);
                messages.push(Ok(event(episode, step, deg, x)));
            }
            messages.push(Err(done(episode, episode != 1)));
        }
        let feed = |order: &[usize], repeat: bool| {
            let mut maps = ActionMaps::new(5.0, &params(true), 24.0, 10.0).unwrap();
            for &i in order {
                let times = if repeat { 2 } else { 1 };
                for _ in 0..times {
                    match &messages[i] {
                        Ok(e) => {
                            let _ = maps.add_rotation(e);
                        }
                        Err(s) => maps.add_state(s),
                    }
                }
            }
            maps
        };
        let forward: Vec<usize> = (0..messages.len()).collect();
        let backward: Vec<usize> = forward.iter().rev().copied().collect();
        // States first, then every event: the states arrive before the
        // events they end.
        let mut states_first: Vec<usize> = forward
            .iter()
            .copied()
            .filter(|&i| messages[i].is_err())
            .collect();
        states_first.extend(forward.iter().copied().filter(|&i| messages[i].is_ok()));
        let reference = feed(&forward, false);
        let counts = reference.counts();
        assert_eq!(counts.episodes_counted, 2);
        assert_eq!(counts.episodes_excluded, 1);
        assert_eq!(counts.events_counted, 12);
        assert_eq!(counts.events_excluded, 6);
        assert_eq!(reference.episodes_ended(), 3);
        assert_eq!(reference.episodes_succeeded(), 2);
        for (order, repeat) in [
            (&backward, false),
            (&states_first, false),
            (&forward, true),
            (&backward, true),
        ] {
            let maps = feed(order, repeat);
            assert_eq!(maps.counts(), counts, "order {order:?}, repeat {repeat}");
            assert_eq!(maps.episodes_ended(), 3);
            assert_eq!(maps.episodes_with_rotations(), 3);
            if repeat {
                assert_eq!(maps.rejected().duplicate, 18);
            }
        }
        // Every episode counts when success is not asked for.
        let mut all = ActionMaps::new(5.0, &params(false), 24.0, 10.0).unwrap();
        for e in messages.iter().flatten() {
            all.add_rotation(e).unwrap();
        }
        assert_eq!(all.counts().episodes_counted, 3);
        assert_eq!(all.counts().events_counted, 18);
    }

    #[test]
    fn an_episode_without_its_done_state_waits() {
        let mut maps = ActionMaps::new(5.0, &params(true), 24.0, 10.0).unwrap();
        maps.add_rotation(&event(4, 0, 5.0, 8.0)).unwrap();
        assert_eq!(maps.counts().events_counted, 0);
        assert_eq!(maps.counts().events_excluded, 1);
        maps.add_state(&BoxState {
            episode: 4,
            ..BoxState::default()
        });
        assert_eq!(maps.counts().events_counted, 0);
        maps.add_state(&done(4, false));
        maps.add_state(&done(4, true));
        assert_eq!(maps.counts().events_counted, 1);
        assert_eq!(maps.episodes_ended(), 1);
        assert_eq!(maps.states(), 3);
    }

    /// Episodes `first..first + n`, each one 10-deg turn at x = 9 then one 5-deg turn
    /// at `x`, all successful.
    fn add_runs(maps: &mut ActionMaps, first: u32, n: u32, x: f64) {
        for episode in first..first + n {
            maps.add_rotation(&event(episode, 0, 10.0, 9.0)).unwrap();
            maps.add_rotation(&event(episode, 1, 5.0, x)).unwrap();
            maps.add_state(&done(episode, true));
        }
    }

    #[test]
    fn repeated_runs_of_one_source_count_once_and_other_sources_count_again() {
        let mut maps = ActionMaps::new(5.0, &params(true), 24.0, 10.0).unwrap();
        assert_eq!(maps.begin_source(), 0);
        add_runs(&mut maps, 0, 5, 10.0); // five copies of one run
        add_runs(&mut maps, 5, 1, 10.5); // a different run
        let counts = maps.counts();
        assert_eq!(
            (
                counts.episodes_counted,
                counts.repeats_folded,
                counts.sources
            ),
            (2, 4, 1)
        );
        assert_eq!((counts.inside(1), counts.inside(2)), (2, 2));
        assert_eq!(counts.events_excluded, 8);

        // The same run from a second source (another seed) is a second observation.
        assert_eq!(maps.begin_source(), 6);
        add_runs(&mut maps, 6, 3, 10.0);
        let counts = maps.counts();
        assert_eq!(
            (
                counts.episodes_counted,
                counts.repeats_folded,
                counts.sources
            ),
            (3, 6, 2)
        );
        assert_eq!(counts.inside(1), 3);
        let runs = maps.counted_runs();
        assert_eq!(
            runs.source_of,
            BTreeMap::from([(0, 0), (5, 0), (6, 1)]),
            "the first of each kind is the one kept"
        );

        // A run differing in one bit of one centre is not a repeat.
        add_runs(&mut maps, 9, 1, f64::from_bits(10.0f64.to_bits() + 1));
        assert_eq!(maps.counts().episodes_counted, 4);

        let mut p = params(true);
        p.distinct_runs_only = false;
        let mut every = ActionMaps::new(5.0, &p, 24.0, 10.0).unwrap();
        add_runs(&mut every, 0, 5, 10.0);
        let counts = every.counts();
        assert_eq!((counts.episodes_counted, counts.repeats_folded), (5, 0));
        assert_eq!(counts.inside(2), 5);
    }

    #[test]
    fn settings_are_checked() {
        let mut p = params(true);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            p.min_count_per_run = bad;
            assert!(matches!(
                ActionMaps::new(5.0, &p, 24.0, 10.0),
                Err(ActionMapError::InvalidLimit { .. })
            ));
        }
        assert!(matches!(
            ActionMaps::new(0.0, &params(true), 24.0, 10.0),
            Err(ActionMapError::InvalidUnit { .. })
        ));
    }
}
