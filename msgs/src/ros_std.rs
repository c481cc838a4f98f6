//! The standard ROS 2 Jazzy messages boxpush publishes for RViz and Foxglove: markers
//! (`visualization_msgs`), transforms (`tf2_msgs`), images (`sensor_msgs`) and the types they
//! nest. Each is a serde struct with its fields in the order of the Jazzy interface file, so
//! its CDR is what an rclcpp or rclpy node sends. The definition texts are the field and
//! constant lines of those files without their comments: that is what a ros2msg reader and
//! the RIHS01 type hash look at.

use serde::{Deserialize, Serialize};

use crate::schema::{RosMessage, SchemaDependency};

const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
const DURATION_MSG: &str = "int32 sec\nuint32 nanosec\n";
const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const COLOR_RGBA_MSG: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const POINT_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const VECTOR3_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION_MSG: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE_MSG: &str = "Point position\nQuaternion orientation\n";
const TRANSFORM_MSG: &str = "Vector3 translation\nQuaternion rotation\n";
const TRANSFORM_STAMPED_MSG: &str =
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
const TF_MESSAGE_MSG: &str = "geometry_msgs/TransformStamped[] transforms\n";
const UV_COORDINATE_MSG: &str = "float32 u\nfloat32 v\n";
const MESH_FILE_MSG: &str = "string filename\nuint8[] data\n";
const COMPRESSED_IMAGE_MSG: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const IMAGE_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
uint8 is_bigendian\nuint32 step\nuint8[] data\n";
const MARKER_MSG: &str = "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\n\
int32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n\
int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
bool mesh_use_embedded_materials\n";
const MARKER_ARRAY_MSG: &str = "Marker[] markers\n";

const fn dep(name: &'static str, definition: &'static str) -> SchemaDependency {
    SchemaDependency { name, definition }
}

// The dependency lists in rosbag2's order: depth first, each type's own nested types sorted
// by name, each type once.
const TIME: SchemaDependency = dep("builtin_interfaces/Time", TIME_MSG);
const DURATION: SchemaDependency = dep("builtin_interfaces/Duration", DURATION_MSG);
const HEADER: SchemaDependency = dep("std_msgs/Header", HEADER_MSG);
const COLOR_RGBA: SchemaDependency = dep("std_msgs/ColorRGBA", COLOR_RGBA_MSG);
const POINT: SchemaDependency = dep("geometry_msgs/Point", POINT_MSG);
const VECTOR3: SchemaDependency = dep("geometry_msgs/Vector3", VECTOR3_MSG);
const QUATERNION: SchemaDependency = dep("geometry_msgs/Quaternion", QUATERNION_MSG);
const POSE: SchemaDependency = dep("geometry_msgs/Pose", POSE_MSG);
const TRANSFORM: SchemaDependency = dep("geometry_msgs/Transform", TRANSFORM_MSG);
const TRANSFORM_STAMPED: SchemaDependency =
    dep("geometry_msgs/TransformStamped", TRANSFORM_STAMPED_MSG);
const UV_COORDINATE: SchemaDependency = dep("visualization_msgs/UVCoordinate", UV_COORDINATE_MSG);
const MESH_FILE: SchemaDependency = dep("visualization_msgs/MeshFile", MESH_FILE_MSG);
const COMPRESSED_IMAGE: SchemaDependency = dep("sensor_msgs/CompressedImage", COMPRESSED_IMAGE_MSG);
const MARKER: SchemaDependency = dep("visualization_msgs/Marker", MARKER_MSG);

const HEADER_DEPS: &[SchemaDependency] = &[TIME];
const POSE_DEPS: &[SchemaDependency] = &[POINT, QUATERNION];
const TRANSFORM_DEPS: &[SchemaDependency] = &[QUATERNION, VECTOR3];
const TRANSFORM_STAMPED_DEPS: &[SchemaDependency] = &[TRANSFORM, QUATERNION, VECTOR3, HEADER, TIME];
const TF_MESSAGE_DEPS: &[SchemaDependency] = &[
    TRANSFORM_STAMPED,
    TRANSFORM,
    QUATERNION,
    VECTOR3,
    HEADER,
    TIME,
];
const IMAGE_DEPS: &[SchemaDependency] = &[HEADER, TIME];
const MARKER_DEPS: &[SchemaDependency] = &[
    DURATION,
    POINT,
    POSE,
    QUATERNION,
    VECTOR3,
    COMPRESSED_IMAGE,
    HEADER,
    TIME,
    COLOR_RGBA,
    MESH_FILE,
    UV_COORDINATE,
];
const MARKER_ARRAY_DEPS: &[SchemaDependency] = &[
    MARKER,
    DURATION,
    POINT,
    POSE,
    QUATERNION,
    VECTOR3,
    COMPRESSED_IMAGE,
    HEADER,
    TIME,
    COLOR_RGBA,
    MESH_FILE,
    UV_COORDINATE,
];

macro_rules! ros_message {
    ($ty:ty, $package:literal, $name:literal, $definition:expr, $deps:expr) => {
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            fn definition() -> &'static str {
                $definition
            }
            fn dependencies() -> &'static [SchemaDependency] {
                $deps
            }
        }
    };
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// The time `nanos` nanoseconds after the epoch (seconds saturate at `i32::MAX`).
    pub fn from_nanos(nanos: u64) -> Self {
        Self {
            sec: i32::try_from(nanos / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (nanos % 1_000_000_000) as u32,
        }
    }
}

/// `builtin_interfaces/msg/Duration`; zero in a marker's `lifetime` means forever.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`: when, and in which frame.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When the data was made.
    pub stamp: Time,
    /// The frame the data is in, e.g. `world`.
    pub frame_id: String,
}

/// `std_msgs/msg/ColorRGBA`, each channel 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity (0 is invisible).
    pub a: f32,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`; the default is the identity, as the .msg defaults say.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::from_yaw_deg(0.0)
    }
}

impl Quaternion {
    /// A rotation of `yaw_deg` degrees about z (counter-clockwise seen from above).
    pub fn from_yaw_deg(yaw_deg: f64) -> Self {
        let half = yaw_deg.to_radians() / 2.0;
        Self {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Where.
    pub position: Point,
    /// Which way.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// The child frame's origin in the parent frame.
    pub translation: Vector3,
    /// The child frame's rotation in the parent frame.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` → `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// When, and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`, what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    /// The mesh's file name.
    pub filename: String,
    /// The mesh file's bytes.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    /// When, and the camera frame.
    pub header: Header,
    /// `jpeg` or `png`.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/Image`: an uncompressed image, row after row.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Image {
    /// When, and the frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel layout, e.g. [`Image::RGB8`].
    pub encoding: String,
    /// 1 when multi-byte channels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Vec<u8>,
}

impl Image {
    /// Three bytes a pixel: red, green, blue.
    pub const RGB8: &'static str = "rgb8";
}

/// `visualization_msgs/msg/Marker`: one shape for RViz or Foxglove to draw.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    /// When, and the frame the pose is in.
    pub header: Header,
    /// Namespace: with `id`, what a later marker replaces.
    pub ns: String,
    /// Id within `ns`.
    pub id: i32,
    /// Shape, one of the type constants ([`Marker::CUBE`], ...).
    #[serde(rename = "type")]
    pub type_: i32,
    /// [`Marker::ADD`], [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Where the shape is.
    pub pose: Pose,
    /// Its size, metres (per type: box edges, line width, text height, ...).
    pub scale: Vector3,
    /// Its colour.
    pub color: ColorRGBA,
    /// How long it stays; zero is until replaced.
    pub lifetime: Duration,
    /// Re-transform with the frame every time it is drawn.
    pub frame_locked: bool,
    /// The points of line, list and points types.
    pub points: Vec<Point>,
    /// Per-point colours (empty: `color` for all).
    pub colors: Vec<ColorRGBA>,
    /// Texture (unused here).
    pub texture_resource: String,
    /// Texture (unused here).
    pub texture: CompressedImage,
    /// Texture coordinates (unused here).
    pub uv_coordinates: Vec<UVCoordinate>,
    /// The text of [`Marker::TEXT_VIEW_FACING`].
    pub text: String,
    /// Mesh (unused here).
    pub mesh_resource: String,
    /// Mesh (unused here).
    pub mesh_file: MeshFile,
    /// Mesh (unused here).
    pub mesh_use_embedded_materials: bool,
}

#[allow(missing_docs)]
impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ARROW_STRIP: i32 = 12;
    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

ros_message!(Time, "builtin_interfaces", "Time", TIME_MSG, &[]);
ros_message!(
    Duration,
    "builtin_interfaces",
    "Duration",
    DURATION_MSG,
    &[]
);
ros_message!(Header, "std_msgs", "Header", HEADER_MSG, HEADER_DEPS);
ros_message!(ColorRGBA, "std_msgs", "ColorRGBA", COLOR_RGBA_MSG, &[]);
ros_message!(Point, "geometry_msgs", "Point", POINT_MSG, &[]);
ros_message!(Vector3, "geometry_msgs", "Vector3", VECTOR3_MSG, &[]);
ros_message!(
    Quaternion,
    "geometry_msgs",
    "Quaternion",
    QUATERNION_MSG,
    &[]
);
ros_message!(Pose, "geometry_msgs", "Pose", POSE_MSG, POSE_DEPS);
ros_message!(
    Transform,
    "geometry_msgs",
    "Transform",
    TRANSFORM_MSG,
    TRANSFORM_DEPS
);
ros_message!(
    TransformStamped,
    "geometry_msgs",
    "TransformStamped",
    TRANSFORM_STAMPED_MSG,
    TRANSFORM_STAMPED_DEPS
);
ros_message!(
    TFMessage,
    "tf2_msgs",
    "TFMessage",
    TF_MESSAGE_MSG,
    TF_MESSAGE_DEPS
);
ros_message!(
    UVCoordinate,
    "visualization_msgs",
    "UVCoordinate",
    UV_COORDINATE_MSG,
    &[]
);
ros_message!(
    MeshFile,
    "visualization_msgs",
    "MeshFile",
    MESH_FILE_MSG,
    &[]
);
ros_message!(
    CompressedImage,
    "sensor_msgs",
    "CompressedImage",
    COMPRESSED_IMAGE_MSG,
    IMAGE_DEPS
);
ros_message!(Image, "sensor_msgs", "Image", IMAGE_MSG, IMAGE_DEPS);
ros_message!(
    Marker,
    "visualization_msgs",
    "Marker",
    MARKER_MSG,
    MARKER_DEPS
);
ros_message!(
    MarkerArray,
    "visualization_msgs",
    "MarkerArray",
    MARKER_ARRAY_MSG,
    MARKER_ARRAY_DEPS
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{from_cdr, to_cdr};

    #[test]
    fn a_marker_array_round_trips_through_cdr() {
        let marker = Marker {
            header: Header {
                stamp: Time::from_nanos(1_500_000_001),
                frame_id: "world".into(),
            },
            ns: "box".into(),
            id: 3,
            type_: Marker::LINE_STRIP,
            pose: Pose {
                position: Point {
                    x: 1.0,
                    y: 2.0,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw_deg(90.0),
            },
            points: vec![
                Point::default(),
                Point {
                    x: 1.0,
                    y: 0.5,
                    z: 0.0,
                },
            ],
            text: "step 3".into(),
            ..Marker::default()
        };
        let array = MarkerArray {
            markers: vec![marker.clone(), marker],
        };
        let bytes = to_cdr(&array).expect("encodes");
        assert_eq!(from_cdr::<MarkerArray>(&bytes).expect("decodes"), array);
        assert_eq!(
            MarkerArray::ros_type_name(),
            "visualization_msgs/msg/MarkerArray"
        );
        assert_eq!(
            MarkerArray::dds_type_name(),
            "visualization_msgs::msg::dds_::MarkerArray_"
        );
    }

    #[test]
    fn the_time_splits_nanoseconds_and_the_yaw_is_a_unit_quaternion_about_z() {
        assert_eq!(
            Time::from_nanos(2_000_000_123),
            Time {
                sec: 2,
                nanosec: 123
            }
        );
        let q = Quaternion::from_yaw_deg(180.0);
        assert!((q.z - 1.0).abs() < 1e-12 && q.w.abs() < 1e-12);
        assert_eq!(Quaternion::default().w, 1.0);
    }

    #[test]
    fn each_dependency_list_holds_exactly_the_nested_types_once() {
        // Every nested type named in a definition (transitively) is in the list, once.
        fn nested(definition: &str, package: &str) -> Vec<String> {
            definition
                .lines()
                .filter_map(|l| l.split_whitespace().next())
                .filter(|t| {
                    !t.contains('=') && t.chars().next().is_some_and(char::is_uppercase)
                        || t.contains('/')
                })
                .map(|t| t.trim_end_matches("[]").to_owned())
                .map(|t| {
                    if t.contains('/') {
                        t
                    } else {
                        format!("{package}/{t}")
                    }
                })
                .collect()
        }
        fn check<T: RosMessage>() {
            let deps = T::dependencies();
            let names: Vec<&str> = deps.iter().map(|d| d.name).collect();
            let mut unique = names.clone();
            unique.sort_unstable();
            unique.dedup();
            assert_eq!(unique.len(), names.len(), "{}: {names:?}", T::NAME);
            let mut wanted: Vec<String> = nested(T::definition(), T::PACKAGE);
            for d in deps {
                let package = d.name.split('/').next().unwrap_or_default();
                wanted.extend(nested(d.definition, package));
            }
            for w in wanted {
                assert!(
                    names.contains(&w.as_str()),
                    "{}: {w} not in {names:?}",
                    T::NAME
                );
            }
        }
        check::<MarkerArray>();
        check::<Marker>();
        check::<Image>();
        check::<TFMessage>();
        check::<TransformStamped>();
        check::<Pose>();
    }
}
