//! A config section as ROS 2 parameters, and back.
//!
//! A task config is a ROS 2 parameter file, in which nested keys are how ROS 2 spells
//! dotted parameter names: `push: {unit_rotation_deg: 5.0}` under `box_world` is the
//! parameter `push.unit_rotation_deg` of the `box_world` node. [`flatten`] turns a section
//! into those parameters, [`declare`] declares them on a node, and [`with_parameter`] applies
//! one `ros2 param set` to the section by re-reading it through serde, so the struct's own
//! types and `deny_unknown_fields` judge the new value, and the caller then runs the same
//! validation as for the file.

use ros2_client::ParameterValue;

use crate::NodeParameters;
use serde::{de::DeserializeOwned, Serialize};
use serde_yaml_ng::{Mapping, Number, Value};

/// Every leaf of `section` as (dotted name, value), in the section's field order.
pub fn flatten<T: Serialize>(section: &T) -> Result<Vec<(String, ParameterValue)>, String> {
    let value = serde_yaml_ng::to_value(section).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    walk(&value, String::new(), &mut out)?;
    Ok(out)
}

fn walk(
    value: &Value,
    name: String,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    match value {
        Value::Mapping(map) => {
            for (key, child) in map {
                let key = key
                    .as_str()
                    .ok_or_else(|| format!("{name}: a key that is not a string"))?;
                let child_name = if name.is_empty() {
                    key.to_owned()
                } else {
                    format!("{name}.{key}")
                };
                walk(child, child_name, out)?;
            }
            Ok(())
        }
        leaf => {
            out.push((
                name.clone(),
                to_parameter(leaf).map_err(|e| format!("{name}: {e}"))?,
            ));
            Ok(())
        }
    }
}

fn to_parameter(value: &Value) -> Result<ParameterValue, String> {
    Ok(match value {
        Value::Null => ParameterValue::NotSet,
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) => match n.as_i64() {
            Some(i) if !n.is_f64() => ParameterValue::Integer(i),
            _ => ParameterValue::Double(n.as_f64().ok_or("a number out of range")?),
        },
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items) => {
            if items.iter().all(|v| v.as_bool().is_some()) && !items.is_empty() {
                ParameterValue::BooleanArray(items.iter().filter_map(Value::as_bool).collect())
            } else if items.iter().all(|v| v.is_i64()) {
                ParameterValue::IntegerArray(items.iter().filter_map(Value::as_i64).collect())
            } else if items.iter().all(|v| v.as_f64().is_some()) {
                ParameterValue::DoubleArray(items.iter().filter_map(Value::as_f64).collect())
            } else if items.iter().all(|v| v.as_str().is_some()) {
                ParameterValue::StringArray(
                    items
                        .iter()
                        .filter_map(|v| v.as_str().map(str::to_owned))
                        .collect(),
                )
            } else {
                return Err("a list ROS 2 parameters cannot hold (mixed or nested)".to_owned());
            }
        }
        Value::Mapping(_) | Value::Tagged(_) => {
            return Err("a value ROS 2 parameters cannot hold".to_owned())
        }
    })
}

fn to_yaml(value: &ParameterValue) -> Result<Value, String> {
    Ok(match value {
        ParameterValue::NotSet => return Err("a parameter cannot be unset".to_owned()),
        ParameterValue::Boolean(b) => Value::Bool(*b),
        ParameterValue::Integer(i) => Value::Number(Number::from(*i)),
        ParameterValue::Double(d) => Value::Number(Number::from(*d)),
        ParameterValue::String(s) => Value::String(s.clone()),
        ParameterValue::ByteArray(b) => {
            Value::Sequence(b.iter().map(|&x| Value::Number(Number::from(x))).collect())
        }
        ParameterValue::BooleanArray(b) => {
            Value::Sequence(b.iter().map(|&x| Value::Bool(x)).collect())
        }
        ParameterValue::IntegerArray(v) => {
            Value::Sequence(v.iter().map(|&x| Value::Number(Number::from(x))).collect())
        }
        ParameterValue::DoubleArray(v) => {
            Value::Sequence(v.iter().map(|&x| Value::Number(Number::from(x))).collect())
        }
        ParameterValue::StringArray(v) => {
            Value::Sequence(v.iter().map(|x| Value::String(x.clone())).collect())
        }
    })
}

/// A parameter value typed on a command line, read as YAML the way `ros2 param set` reads
/// it: `true` is a boolean, `3` an integer, `0.5` a double, `[1, 2]` an integer array, and
/// anything else a string.
pub fn parse_value(text: &str) -> Result<ParameterValue, String> {
    let value: Value = serde_yaml_ng::from_str(text).unwrap_or(Value::String(text.to_owned()));
    match value {
        Value::Null => Ok(ParameterValue::String(text.to_owned())),
        other => to_parameter(&other),
    }
}

/// Declares every leaf of `section` on `options`, named `prefix` + dotted name.
pub fn declare<T: Serialize>(
    mut options: NodeParameters,
    prefix: &str,
    section: &T,
) -> Result<NodeParameters, String> {
    for (name, value) in flatten(section)? {
        options = options.declare_parameter(&format!("{prefix}{name}"), value);
    }
    Ok(options)
}

/// `section` with its leaf `name` (dotted) set to `value`, re-read through serde. An
/// integer is accepted where the leaf is a floating-point number (`ros2 param set n x 1`
/// sends an integer); any other change of type, or a name that is not a leaf, is refused
/// with a message saying why.
pub fn with_parameter<T: Serialize + DeserializeOwned>(
    section: &T,
    name: &str,
    value: &ParameterValue,
) -> Result<T, String> {
    let mut root = serde_yaml_ng::to_value(section).map_err(|e| e.to_string())?;
    let mut slot = &mut root;
    for key in name.split('.') {
        let map: &mut Mapping = slot
            .as_mapping_mut()
            .ok_or_else(|| format!("{name} is not a parameter of this node"))?;
        slot = map
            .get_mut(key)
            .ok_or_else(|| format!("{name} is not a parameter of this node"))?;
    }
    if slot.is_mapping() {
        return Err(format!("{name} is a group of parameters, not one"));
    }
    let mut new = to_yaml(value)?;
    if let (Value::Number(old), Value::Number(n)) = (&*slot, &new) {
        if old.is_f64() && !n.is_f64() {
            new = Value::Number(Number::from(n.as_f64().unwrap_or(f64::NAN)));
        }
    }
    *slot = new;
    serde_yaml_ng::from_value(root).map_err(|e| format!("{name}: {e}"))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        radius_m: f64,
        steps: u32,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Section {
        obstacle: Inner,
        dueling: bool,
        hidden_sizes: Vec<u32>,
    }

    fn section() -> Section {
        Section {
            obstacle: Inner {
                radius_m: 2.0,
                steps: 150,
            },
            dueling: true,
            hidden_sizes: vec![64, 64],
        }
    }

    #[test]
    fn leaves_become_dotted_parameters() {
        assert_eq!(
            flatten(&section()).unwrap(),
            vec![
                ("obstacle.radius_m".to_owned(), ParameterValue::Double(2.0)),
                ("obstacle.steps".to_owned(), ParameterValue::Integer(150)),
                ("dueling".to_owned(), ParameterValue::Boolean(true)),
                (
                    "hidden_sizes".to_owned(),
                    ParameterValue::IntegerArray(vec![64, 64])
                ),
            ]
        );
    }

    #[test]
    fn command_line_values_read_as_ros2_param_set_reads_them() {
        assert_eq!(parse_value("true"), Ok(ParameterValue::Boolean(true)));
        assert_eq!(parse_value("3"), Ok(ParameterValue::Integer(3)));
        assert_eq!(parse_value("0.5"), Ok(ParameterValue::Double(0.5)));
        assert_eq!(
            parse_value("train"),
            Ok(ParameterValue::String("train".into()))
        );
        assert_eq!(
            parse_value("[1, 2]"),
            Ok(ParameterValue::IntegerArray(vec![1, 2]))
        );
        assert!(parse_value("{a: 1}").is_err());
    }

    #[test]
    fn a_set_goes_through_the_types_of_the_section() {
        let s = section();
        let wider = with_parameter(&s, "obstacle.radius_m", &ParameterValue::Integer(3)).unwrap();
        assert_eq!(wider.obstacle.radius_m, 3.0);
        let longer = with_parameter(&s, "obstacle.steps", &ParameterValue::Integer(9)).unwrap();
        assert_eq!(longer.obstacle.steps, 9);
        for (name, value) in [
            ("obstacle.steps", ParameterValue::Double(1.5)),
            ("obstacle.steps", ParameterValue::Integer(-1)),
            ("dueling", ParameterValue::String("yes".into())),
            ("obstacle", ParameterValue::Double(1.0)),
            ("obstacle.colour", ParameterValue::Double(1.0)),
            ("nothing", ParameterValue::Boolean(true)),
        ] {
            assert!(
                with_parameter(&s, name, &value).is_err(),
                "{name} = {value:?}"
            );
        }
    }
}
