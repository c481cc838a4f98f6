//! RIHS01 type description hashes: what Jazzy's recorder stores as a topic's
//! `type_description_hash` (metadata.yaml) and `topic_type_hash` (MCAP channel metadata).
//!
//! The hash is the SHA-256 of a JSON text describing the type's fields and, sorted by name,
//! every type it nests (REP 2011; rosidl_generator_type_description). Comments, constants
//! (`int32 ARROW=0`, `string S = "x"`) and default values (`float64 w 1`) are not part of it:
//! the type description has no constants, and the generator deletes each field's
//! `default_value` before hashing. So two texts that differ only there hash alike. The JSON
//! is written as Python's `json.dumps` writes it (`", "` and `": "` separators), because that
//! is what the reference implementation hashes. `tests/python_readers.rs` checks the result
//! against Python rosbags' `Typestore.hash_rihs01`, and `tests/jazzy_msgs.rs` against the
//! hashes the Jazzy generators wrote for boxpush_msgs and for the standard types.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use boxpush_msgs::{RosMessage, SCHEMA_DELIMITER};
use sha2::{Digest, Sha256};

/// The RIHS01 hash of one of this crate's message types, e.g. `RIHS01_1f0c…`.
pub fn type_hash<T: RosMessage>() -> String {
    // Our schema texts always parse (msgs' tests tie them to the .msg files), but a hash is
    // optional metadata: an empty string is what Jazzy stores when it does not know one.
    rihs01_from_ros2msg_schema(&T::ros_type_name(), &T::schema_text()).unwrap_or_default()
}

/// The RIHS01 hash of `type_name` (`pkg/msg/Type`) from a complete `ros2msg` schema text as
/// rosbag2 stores it in MCAP (the type's .msg text, then each nested type after a line of 80
/// `=` and `MSG: pkg/Type`). `None` when the text cannot be parsed or lacks a nested type.
pub fn rihs01_from_ros2msg_schema(type_name: &str, schema_text: &str) -> Option<String> {
    let (package, _) = split_type_name(type_name)?;
    let mut definitions: BTreeMap<String, &str> = BTreeMap::new();
    let delimiter = format!("\n{SCHEMA_DELIMITER}\n");
    let mut sections = schema_text.split(delimiter.as_str());
    definitions.insert(type_name.to_owned(), sections.next()?);
    for section in sections {
        let (header, body) = section.split_once('\n').unwrap_or((section, ""));
        let name = header.strip_prefix("MSG: ")?.trim();
        definitions.insert(qualify(name, package)?, body);
    }

    let mut described: BTreeMap<String, String> = BTreeMap::new();
    describe(type_name, &definitions, &mut described, 0)?;
    let own = described.remove(type_name)?;
    let referenced: Vec<String> = described.into_values().collect();
    let json = format!(
        "{{\"type_description\": {own}, \"referenced_type_descriptions\": [{}]}}",
        referenced.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    let mut hex = String::with_capacity(7 + 64);
    hex.push_str("RIHS01_");
    for byte in digest {
        let _ = write!(hex, "{byte:02x}");
    }
    Some(hex)
}

/// Nesting deeper than this is taken as a cycle (impossible in valid ROS 2 types).
const MAX_DEPTH: usize = 64;

/// Adds the JSON description of `type_name` and of every type it nests to `described`.
fn describe(
    type_name: &str,
    definitions: &BTreeMap<String, &str>,
    described: &mut BTreeMap<String, String>,
    depth: usize,
) -> Option<()> {
    if described.contains_key(type_name) {
        return Some(());
    }
    if depth > MAX_DEPTH {
        return None;
    }
    let (package, _) = split_type_name(type_name)?;
    let definition = definitions.get(type_name)?;
    let mut fields = Vec::new();
    let mut nested = Vec::new();
    for line in definition.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(typ), Some(name)) = (words.next(), words.next()) else {
            return None;
        };
        if name.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            continue; // a constant, not a field
        }
        let field = FieldType::parse(typ, package)?;
        if !field.nested_type_name.is_empty() {
            nested.push(field.nested_type_name.clone());
        }
        fields.push(field.json(name));
    }
    if fields.is_empty() {
        // rosidl gives an empty message this placeholder member (C has no empty structs).
        fields.push(
            FieldType {
                type_id: FIELD_UINT8,
                capacity: 0,
                string_capacity: 0,
                nested_type_name: String::new(),
            }
            .json("structure_needs_at_least_one_member"),
        );
    }
    described.insert(
        type_name.to_owned(),
        format!(
            "{{\"type_name\": \"{type_name}\", \"fields\": [{}]}}",
            fields.join(", ")
        ),
    );
    for name in nested {
        describe(&name, definitions, described, depth + 1)?;
    }
    Some(())
}

const FIELD_NESTED: u32 = 1;
const FIELD_UINT8: u32 = 3;
const FIELD_STRING: u32 = 17;
const FIELD_WSTRING: u32 = 18;
const FIELD_BOUNDED_STRING: u32 = 21;
const FIELD_BOUNDED_WSTRING: u32 = 22;
const ARRAY_OFFSET: u32 = 48;
const BOUNDED_SEQUENCE_OFFSET: u32 = 96;
const UNBOUNDED_SEQUENCE_OFFSET: u32 = 144;

/// A field's type as type_description_interfaces/FieldType describes it.
struct FieldType {
    type_id: u32,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

impl FieldType {
    fn parse(typ: &str, package: &str) -> Option<Self> {
        let (base, offset, capacity) = match typ.split_once('[') {
            None => (typ, 0, 0),
            Some((base, rest)) => {
                let inside = rest.strip_suffix(']')?;
                if inside.is_empty() {
                    (base, UNBOUNDED_SEQUENCE_OFFSET, 0)
                } else if let Some(bound) = inside.strip_prefix("<=") {
                    (base, BOUNDED_SEQUENCE_OFFSET, bound.parse().ok()?)
                } else {
                    (base, ARRAY_OFFSET, inside.parse().ok()?)
                }
            }
        };
        let (base, string_bound) = match base.split_once("<=") {
            Some((base, bound)) => (base, Some(bound.parse::<u64>().ok()?)),
            None => (base, None),
        };
        let (id, string_capacity, nested) = match (base, string_bound) {
            ("string", None) => (FIELD_STRING, 0, String::new()),
            ("string", Some(n)) => (FIELD_BOUNDED_STRING, n, String::new()),
            ("wstring", None) => (FIELD_WSTRING, 0, String::new()),
            ("wstring", Some(n)) => (FIELD_BOUNDED_WSTRING, n, String::new()),
            (_, Some(_)) => return None,
            (primitive, None) => match primitive_id(primitive) {
                Some(id) => (id, 0, String::new()),
                None => (FIELD_NESTED, 0, qualify(primitive, package)?),
            },
        };
        Some(Self {
            type_id: id + offset,
            capacity,
            string_capacity,
            nested_type_name: nested,
        })
    }

    fn json(&self, name: &str) -> String {
        format!(
            "{{\"name\": \"{name}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \
             \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            self.type_id, self.capacity, self.string_capacity, self.nested_type_name
        )
    }
}

/// type_description_interfaces/FieldType ids of the primitive .msg types. `char` is
/// rosidl's deprecated alias of uint8 and `byte` is an octet, as rosidl_adapter translates
/// them to IDL before the description is built.
fn primitive_id(name: &str) -> Option<u32> {
    Some(match name {
        "int8" => 2,
        "uint8" | "char" => FIELD_UINT8,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        _ => return None,
    })
}

/// `pkg/msg/Type` split into package and type.
fn split_type_name(type_name: &str) -> Option<(&str, &str)> {
    let mut parts = type_name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(package), Some(_interface), Some(name), None)
            if !package.is_empty() && !name.is_empty() =>
        {
            Some((package, name))
        }
        _ => None,
    }
}

/// A type as a field or a `MSG:` line names it (`Type`, `pkg/Type` or `pkg/msg/Type`), as a
/// full `pkg/msg/Type` name; a bare name belongs to `package`.
fn qualify(name: &str, package: &str) -> Option<String> {
    let valid = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [typ] if valid(typ) => Some(format!("{package}/msg/{typ}")),
        [pkg, typ] if valid(pkg) && valid(typ) => Some(format!("{pkg}/msg/{typ}")),
        [pkg, interface, typ] if valid(pkg) && valid(interface) && valid(typ) => {
            Some(format!("{pkg}/{interface}/{typ}"))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use boxpush_msgs::{BoxState, EntropyReport, EntropyRow};

    #[test]
    fn hashes_are_rihs01_strings() {
        for hash in [
            type_hash::<BoxState>(),
            type_hash::<EntropyRow>(),
            type_hash::<EntropyReport>(),
        ] {
            assert!(hash.starts_with("RIHS01_"), "{hash}");
            assert_eq!(hash.len(), 7 + 64, "{hash}");
            assert!(hash[7..]
                .chars()
                .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
        }
        assert_ne!(type_hash::<EntropyRow>(), type_hash::<EntropyReport>());
    }

    #[test]
    fn comments_and_constants_do_not_change_the_hash() {
        let plain = rihs01_from_ros2msg_schema("p/msg/T", "uint8 a\nfloat64[3] b\n").unwrap();
        let commented = rihs01_from_ros2msg_schema(
            "p/msg/T",
            "# header\nuint8 X=1\nuint8 a  # trailing\n\nfloat64[3] b\n",
        )
        .unwrap();
        assert_eq!(plain, commented);
        let renamed = rihs01_from_ros2msg_schema("p/msg/T", "uint8 c\nfloat64[3] b\n").unwrap();
        assert_ne!(plain, renamed);
    }

    #[test]
    fn default_values_and_every_constant_form_leave_the_hash_alone() {
        let plain =
            rihs01_from_ros2msg_schema("p/msg/T", "float64 w\nstring s\nint32[] v\nuint8[3] a\n")
                .unwrap();
        let decorated = rihs01_from_ros2msg_schema(
            "p/msg/T",
            "int32 ARROW=0\nint32 SPACED = -3\nstring NAME=\"a=b # c\"\nstring OTHER = 'x'\n\
             float64 w 1\nstring s \"a # b\"  # the comment\nint32[] v [1, 2, 3]\n\
             uint8[3] a [0, 1, 2]\n",
        )
        .unwrap();
        assert_eq!(plain, decorated);
    }

    /// The Jazzy hashes of the standard types boxpush publishes: Quaternion has default
    /// values, Marker constants. From the type description files of the Jazzy wheels
    /// (`share/<pkg>/msg/<Type>.json`, visualization_msgs and sensor_msgs 5.3.6; tests/
    /// jazzy_msgs.rs reads them there) and, for TFMessage, which has no wheel, from rosbags
    /// 0.11.9's Jazzy typestore (`hash_rihs01`), which agrees with the wheels on the others.
    #[test]
    fn standard_types_hash_as_jazzy_does() {
        use boxpush_msgs::{Image, Marker, MarkerArray, Quaternion, TFMessage};
        let cases = [
            (
                type_hash::<Quaternion>(),
                "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
            ),
            (
                type_hash::<Marker>(),
                "RIHS01_45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0",
            ),
            (
                type_hash::<MarkerArray>(),
                "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
            ),
            (
                type_hash::<Image>(),
                "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
            ),
            (
                type_hash::<TFMessage>(),
                "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
            ),
        ];
        for (ours, jazzy) in cases {
            assert_eq!(ours, jazzy);
        }
    }

    #[test]
    fn nested_types_need_their_definitions() {
        assert_eq!(
            rihs01_from_ros2msg_schema("p/msg/T", "Missing[] rows\n"),
            None
        );
        let schema = format!("Row[] rows\n\n{SCHEMA_DELIMITER}\nMSG: p/Row\nuint32 n\n");
        assert!(rihs01_from_ros2msg_schema("p/msg/T", &schema).is_some());
        assert_eq!(rihs01_from_ros2msg_schema("not a type", "uint8 a\n"), None);
        assert_eq!(rihs01_from_ros2msg_schema("p/msg/T", "uint8\n"), None);
    }

    #[test]
    fn field_types_follow_type_description_interfaces() {
        let json = |typ: &str| FieldType::parse(typ, "p").unwrap().json("x");
        assert!(json("float64[9]").contains("\"type_id\": 59, \"capacity\": 9"));
        assert!(json("Row[]").contains("\"type_id\": 145, \"capacity\": 0"));
        assert!(json("Row[]").contains("\"nested_type_name\": \"p/msg/Row\""));
        assert!(json("uint8[<=4]").contains("\"type_id\": 99, \"capacity\": 4"));
        assert!(
            json("string<=5").contains("\"type_id\": 21, \"capacity\": 0, \"string_capacity\": 5")
        );
        assert!(json("bool").contains("\"type_id\": 15"));
    }
}
