//! What RViz and Foxglove draw of a run: the world as `visualization_msgs` markers and the
//! box's pose as a `world` → `box` transform, built from the world's own geometry. DDS-free,
//! so the node only publishes what these functions return, and tests check them alone.
//!
//! Everything is in [`WORLD_FRAME`], metres, z up, on the z = 0 plane: the world's own
//! coordinates (the authors' pixels times `metres_per_px`, as in `BoxState`). Markers are
//! grouped by namespace, so a display can hide a group: the scenery (`walls`, `obstacle`,
//! `finish`, `goal`, `learning_region`) is sent once, the moving parts (`box`, `agents`)
//! after every step and the `trace` every few, each replacing the last by namespace and id.

use boxpush_msgs::{
    ColorRGBA, Header, Marker, MarkerArray, Point, Pose, Quaternion, TFMessage, Time, Transform,
    TransformStamped, Vector3, BOX_FRAME, WORLD_FRAME,
};

use crate::{BoxPose, Region, Scenery};

/// Height of the drawn walls, obstacle and box, metres: flat shapes that still read as
/// solid in a 3D view.
const SOLID_HEIGHT_M: f64 = 0.05;
/// Width of drawn lines (walls, outlines, the trace), as a share of the field's width.
const LINE_WIDTH_SHARE: f64 = 1.0 / 300.0;

/// Tableau-10 colours: agent `i` gets `AGENT_COLOURS[i % 10]`, so neighbouring ids differ.
const AGENT_COLOURS: [[f32; 3]; 10] = [
    [0.122, 0.467, 0.706],
    [1.000, 0.498, 0.055],
    [0.173, 0.627, 0.173],
    [0.839, 0.153, 0.157],
    [0.580, 0.404, 0.741],
    [0.549, 0.337, 0.294],
    [0.890, 0.467, 0.761],
    [0.498, 0.498, 0.498],
    [0.737, 0.741, 0.133],
    [0.090, 0.745, 0.812],
];

/// The colour agent `id` is drawn in.
pub fn agent_colour(id: usize) -> ColorRGBA {
    let [r, g, b] = AGENT_COLOURS[id % AGENT_COLOURS.len()];
    ColorRGBA { r, g, b, a: 1.0 }
}

fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

fn header(stamp: Time) -> Header {
    Header {
        stamp,
        frame_id: WORLD_FRAME.to_owned(),
    }
}

fn point(x: f64, y: f64) -> Point {
    Point { x, y, z: 0.0 }
}

fn marker(stamp: Time, ns: &str, id: i32, type_: i32) -> Marker {
    Marker {
        header: header(stamp),
        ns: ns.to_owned(),
        id,
        type_,
        action: Marker::ADD,
        ..Marker::default()
    }
}

fn outline(
    stamp: Time,
    ns: &str,
    id: i32,
    corners: &[(f64, f64)],
    width: f64,
    colour: ColorRGBA,
) -> Marker {
    let mut m = marker(stamp, ns, id, Marker::LINE_STRIP);
    m.points = corners.iter().map(|&(x, y)| point(x, y)).collect();
    if let Some(&(x, y)) = corners.first() {
        m.points.push(point(x, y));
    }
    m.scale.x = width;
    m.color = colour;
    m
}

/// The parts of the picture that never move: the walls (the inner walls, or the field's
/// edges where the world has none), the obstacle disc, the finish line, the goal and the
/// learning region's outlines (`learning_region_m`: one polygon per shape, metres).
pub fn scenery_markers(
    scenery: &Scenery,
    learning_region_m: &[Vec<(f64, f64)>],
    stamp: Time,
) -> MarkerArray {
    let line = scenery.width_m * LINE_WIDTH_SHARE;
    let mut markers = Vec::new();

    let mut walls = marker(stamp, "walls", 0, Marker::LINE_LIST);
    let segments: Vec<[f64; 4]> = if scenery.walls_m.is_empty() {
        let (w, h) = (scenery.width_m, scenery.height_m);
        vec![
            [0.0, 0.0, w, 0.0],
            [w, 0.0, w, h],
            [w, h, 0.0, h],
            [0.0, h, 0.0, 0.0],
        ]
    } else {
        scenery.walls_m.clone()
    };
    for [x0, y0, x1, y1] in segments {
        walls.points.push(point(x0, y0));
        walls.points.push(point(x1, y1));
    }
    walls.scale.x = 2.0 * line;
    walls.color = rgba(0.2, 0.2, 0.2, 1.0);
    markers.push(walls);

    let mut obstacle = marker(stamp, "obstacle", 0, Marker::CYLINDER);
    let (cx, cy) = scenery.disc_centre_m;
    obstacle.pose.position = Point {
        x: cx,
        y: cy,
        z: SOLID_HEIGHT_M / 2.0,
    };
    obstacle.scale = Vector3 {
        x: 2.0 * scenery.disc_radius_m,
        y: 2.0 * scenery.disc_radius_m,
        z: SOLID_HEIGHT_M,
    };
    obstacle.color = rgba(0.55, 0.27, 0.07, 1.0);
    markers.push(obstacle);

    let mut finish = marker(stamp, "finish", 0, Marker::LINE_STRIP);
    finish.points = vec![
        point(scenery.finish_x_m, 0.0),
        point(scenery.finish_x_m, scenery.height_m),
    ];
    finish.scale.x = line;
    finish.color = rgba(0.0, 0.6, 0.0, 1.0);
    markers.push(finish);

    let mut goal = marker(stamp, "goal", 0, Marker::SPHERE);
    goal.pose.position = point(scenery.goal_m.0, scenery.goal_m.1);
    let size = 6.0 * line;
    goal.scale = Vector3 {
        x: size,
        y: size,
        z: size,
    };
    goal.color = rgba(0.0, 0.6, 0.0, 1.0);
    markers.push(goal);

    for (id, corners) in learning_region_m.iter().enumerate() {
        markers.push(outline(
            stamp,
            "learning_region",
            id as i32,
            corners,
            line,
            rgba(0.3, 0.3, 0.9, 0.8),
        ));
    }
    MarkerArray { markers }
}

/// Where an agent pushing from `region` stands, in the box frame (x along the heading,
/// across the short side; y along the long side), for a box of `size_m` (x, y extents):
/// just outside the face the region is on, `k` places further out for the k-th agent there,
/// so every agent stays visible. The layout is [`crate::region`]'s.
pub fn region_anchor_box_frame(region: Region, size_m: (f64, f64), k: usize) -> (f64, f64) {
    let (hx, hy) = (size_m.0 / 2.0, size_m.1 / 2.0);
    let step = 0.12 * size_m.0.min(size_m.1);
    let out = step * (1.0 + k as f64);
    match region {
        Region::R1 => (hx + out, hy / 2.0),
        Region::R2 => (hx + out, -hy / 2.0),
        Region::R3 => (-hx - out, -hy / 2.0),
        Region::R4 => (-hx - out, hy / 2.0),
        Region::R5 => (0.0, hy + out),
        Region::R6 => (0.0, -hy - out),
    }
}

/// A box-frame point in the world frame at `pose`.
fn to_world(pose: &BoxPose, (u, v): (f64, f64)) -> (f64, f64) {
    let (s, c) = pose.heading_deg.to_radians().sin_cos();
    (pose.x_m + u * c - v * s, pose.y_m + u * s + v * c)
}

/// The parts that move with every step: the box at `pose` (`size_m` as
/// [`crate::WorldParams::box_size_m`]) and the agents, one `SPHERE_LIST` whose point `k`
/// stands at the region its agent pushes from, in that agent's colour (`regions[i]` is
/// agent `i`'s; `None` for one that is absent, left out). Two markers, so the array stays
/// under one datagram (about 0.5 KB for 10 agents) and is never sent in fragments.
pub fn moving_markers(
    pose: &BoxPose,
    size_m: (f64, f64),
    regions: &[Option<Region>],
    stamp: Time,
) -> MarkerArray {
    let mut body = marker(stamp, "box", 0, Marker::CUBE);
    body.pose = Pose {
        position: Point {
            x: pose.x_m,
            y: pose.y_m,
            z: SOLID_HEIGHT_M / 2.0,
        },
        orientation: Quaternion::from_yaw_deg(pose.heading_deg),
    };
    body.scale = Vector3 {
        x: size_m.0,
        y: size_m.1,
        z: SOLID_HEIGHT_M,
    };
    body.color = rgba(0.85, 0.65, 0.13, 0.9);

    let radius = 0.1 * size_m.0.min(size_m.1);
    let mut agents = marker(stamp, "agents", 0, Marker::SPHERE_LIST);
    agents.scale = Vector3 {
        x: 2.0 * radius,
        y: 2.0 * radius,
        z: 2.0 * radius,
    };
    agents.color = rgba(1.0, 1.0, 1.0, 1.0);
    let mut placed = [0usize; 6];
    for (id, region) in regions.iter().enumerate() {
        let Some(region) = region else { continue };
        let slot = &mut placed[usize::from(region.index() - 1)];
        let (x, y) = to_world(pose, region_anchor_box_frame(*region, size_m, *slot));
        *slot += 1;
        agents.points.push(Point { x, y, z: radius });
        agents.colors.push(agent_colour(id));
    }
    MarkerArray {
        markers: vec![body, agents],
    }
}

/// The trace of the box centre this episode (`trace_m`, a point per state so far), as one
/// `LINE_STRIP`. Sent every [`TRACE_EVERY_STEPS`] steps and at the end of an episode, not
/// every step: it grows with the episode, and a viewer keeps the last one until replaced.
pub fn trace_markers(trace_m: &[(f64, f64)], line_width_m: f64, stamp: Time) -> MarkerArray {
    let mut trace = marker(stamp, "trace", 0, Marker::LINE_STRIP);
    trace.points = trace_m.iter().map(|&(x, y)| point(x, y)).collect();
    trace.scale.x = line_width_m;
    trace.color = rgba(0.85, 0.1, 0.1, 0.8);
    MarkerArray {
        markers: vec![trace],
    }
}

/// Steps between two traces.
pub const TRACE_EVERY_STEPS: u32 = 10;

/// Width of the trace line for a field `width_m` wide.
pub fn trace_width_m(width_m: f64) -> f64 {
    width_m * LINE_WIDTH_SHARE
}

/// `/tf`: [`WORLD_FRAME`] → [`BOX_FRAME`] at `pose`.
pub fn box_transform(pose: &BoxPose, stamp: Time) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: header(stamp),
            child_frame_id: BOX_FRAME.to_owned(),
            transform: Transform {
                translation: Vector3 {
                    x: pose.x_m,
                    y: pose.y_m,
                    z: 0.0,
                },
                rotation: Quaternion::from_yaw_deg(pose.heading_deg),
            },
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x_m: f64, y_m: f64, heading_deg: f64) -> BoxPose {
        BoxPose {
            x_m,
            y_m,
            heading_units: 0,
            heading_deg,
        }
    }

    #[test]
    fn agents_stand_outside_the_face_of_their_region_in_their_colour() {
        let size = (0.6, 1.5);
        // Heading 90 degrees: box x points along world y.
        let p = pose(2.0, 3.0, 90.0);
        let regions = [Some(Region::R1), Some(Region::R5), Some(Region::R1), None];
        let m = moving_markers(&p, size, &regions, Time::default());
        let ns: Vec<&str> = m.markers.iter().map(|m| m.ns.as_str()).collect();
        assert_eq!(ns, ["box", "agents"]);
        let agents = &m.markers[1];
        assert_eq!(agents.type_, Marker::SPHERE_LIST);
        // The absent agent is left out; the others keep their colours.
        assert_eq!(agents.points.len(), 3);
        assert_eq!(
            agents.colors,
            [agent_colour(0), agent_colour(1), agent_colour(2)]
        );
        assert_ne!(agent_colour(0), agent_colour(1));
        // R1: box (+hx + out, +hy/2) = (0.3 + 0.072, 0.375) -> world (2 - 0.375, 3 + 0.372).
        let a0 = agents.points[0];
        assert!(
            (a0.x - (2.0 - 0.375)).abs() < 1e-9 && (a0.y - 3.372).abs() < 1e-9,
            "{a0:?}"
        );
        // R5: box (0, hy + out) -> world (2 - 0.822, 3).
        let a1 = agents.points[1];
        assert!((a1.x - (2.0 - 0.75 - 0.072)).abs() < 1e-9 && (a1.y - 3.0).abs() < 1e-9);
        // The second agent on R1 stands one place further out.
        let a2 = agents.points[2];
        assert!((a2.y - (3.0 + 0.3 + 0.144)).abs() < 1e-9, "{a2:?}");
        let body = &m.markers[0];
        assert_eq!(body.type_, Marker::CUBE);
        assert!((body.pose.orientation.z - 45f64.to_radians().sin()).abs() < 1e-12);
        assert_eq!((body.scale.x, body.scale.y), size);
        assert!(m.markers.iter().all(|m| m.header.frame_id == WORLD_FRAME));
        // A team of 10 stays under one datagram (no fragments: docs/jazzy.md).
        let ten = [Some(Region::R3); 10];
        let bytes = boxpush_msgs::to_cdr(&moving_markers(&p, size, &ten, Time::default()))
            .expect("encodes");
        assert!(bytes.len() < 1000, "{} bytes", bytes.len());
    }

    #[test]
    fn the_trace_is_one_line_through_every_centre() {
        let t = trace_markers(&[(0.0, 1.0), (0.5, 1.0), (1.0, 1.5)], 0.02, Time::default());
        assert_eq!(t.markers.len(), 1);
        let line = &t.markers[0];
        assert_eq!(
            (line.ns.as_str(), line.type_),
            ("trace", Marker::LINE_STRIP)
        );
        assert_eq!(line.points.len(), 3);
        assert_eq!((line.points[2].x, line.points[2].y), (1.0, 1.5));
        assert_eq!(line.scale.x, 0.02);
    }

    #[test]
    fn the_scenery_has_walls_obstacle_finish_goal_and_each_learning_shape() {
        let scenery = Scenery {
            width_m: 6.0,
            height_m: 3.0,
            disc_centre_m: (2.5, 1.5),
            disc_radius_m: 0.3,
            finish_x_m: 5.0,
            goal_m: (5.5, 1.5),
            walls_m: vec![[0.0, 0.0, 6.0, 0.0], [0.0, 3.0, 6.0, 3.0]],
            start_box_m: [(0.0, 0.0); 4],
        };
        let region = vec![vec![(1.8, 0.0), (3.0, 0.0), (3.0, 3.0), (1.8, 3.0)]];
        let m = scenery_markers(&scenery, &region, Time::default());
        let ns: Vec<&str> = m.markers.iter().map(|m| m.ns.as_str()).collect();
        assert_eq!(
            ns,
            ["walls", "obstacle", "finish", "goal", "learning_region"]
        );
        assert_eq!(
            m.markers[0].points.len(),
            4,
            "two wall segments, two points each"
        );
        assert_eq!(m.markers[1].scale.x, 0.6);
        assert_eq!(m.markers[4].points.len(), 5, "a closed outline");
        // No inner walls: the field's edges are drawn.
        let open = Scenery {
            walls_m: Vec::new(),
            ..scenery
        };
        assert_eq!(
            scenery_markers(&open, &[], Time::default()).markers[0]
                .points
                .len(),
            8
        );
    }

    #[test]
    fn the_transform_puts_the_box_frame_at_the_pose() {
        let tf = box_transform(&pose(1.0, 2.0, 180.0), Time { sec: 3, nanosec: 4 });
        let t = &tf.transforms[0];
        assert_eq!(
            (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
            (WORLD_FRAME, BOX_FRAME)
        );
        assert_eq!(
            (t.transform.translation.x, t.transform.translation.y),
            (1.0, 2.0)
        );
        assert!((t.transform.rotation.z - 1.0).abs() < 1e-12);
        assert_eq!(t.header.stamp, Time { sec: 3, nanosec: 4 });
    }
}
