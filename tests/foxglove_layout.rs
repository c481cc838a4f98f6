//! `config/foxglove_layout.json`, the Foxglove layout we ship for recorded bags and live
//! runs: every panel the layout tree names is configured, and every topic and message path
//! it reads is one the nodes publish, with a field of that name in the topic's type. A
//! renamed topic or field fails here instead of leaving an empty panel.

use std::collections::BTreeSet;

use boxpush_msgs::{
    BoxState, Image, MarkerArray, RosMessage, RotationEvent, ACTION_MAP_IMAGE_TOPIC,
    ENTROPY_IMAGE_TOPIC, MARKERS_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use serde_json::Value;

use crate::util::root;

fn layout() -> Value {
    let path = root().join("config/foxglove_layout.json");
    let text = std::fs::read_to_string(&path).expect("the layout");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The topic's type definition (its own fields), or None for a topic we do not publish.
fn definition(topic: &str) -> Option<&'static str> {
    match topic {
        t if t == STATE_TOPIC => Some(BoxState::definition()),
        t if t == ROTATION_TOPIC => Some(RotationEvent::definition()),
        t if t == MARKERS_TOPIC => Some(MarkerArray::definition()),
        t if t == ACTION_MAP_IMAGE_TOPIC || t == ENTROPY_IMAGE_TOPIC => Some(Image::definition()),
        _ => None,
    }
}

fn has_field(definition: &str, field: &str) -> bool {
    definition.lines().any(|line| {
        let mut words = line.split_whitespace();
        words.next().is_some_and(|t| !t.starts_with('#')) && words.next() == Some(field)
    })
}

fn panel_ids(node: &Value, out: &mut BTreeSet<String>) {
    match node {
        Value::String(id) => {
            out.insert(id.clone());
        }
        Value::Object(split) => {
            for key in ["first", "second"] {
                panel_ids(&split[key], out);
            }
        }
        other => panic!("not a layout node: {other}"),
    }
}

#[test]
fn the_foxglove_layout_shows_our_topics_and_fields() {
    let layout = layout();
    let configs = layout["configById"].as_object().expect("configById");
    let mut in_tree = BTreeSet::new();
    panel_ids(&layout["layout"], &mut in_tree);
    let configured: BTreeSet<String> = configs.keys().cloned().collect();
    assert_eq!(in_tree, configured, "every panel placed and configured");
    let kinds: BTreeSet<&str> = configured
        .iter()
        .filter_map(|id| id.split('!').next())
        .collect();
    assert_eq!(kinds, BTreeSet::from(["3D", "Image", "Plot"]));

    let mut topics = BTreeSet::new();
    for (id, config) in configs {
        if let Some(shown) = config["topics"].as_object() {
            topics.extend(shown.keys().cloned());
        }
        if let Some(image) = config["imageMode"]["imageTopic"].as_str() {
            topics.insert(image.to_owned());
        }
        for path in config["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().expect("a message path");
            let (topic, field) = value
                .split_once('.')
                .unwrap_or_else(|| panic!("{id}: {value} names no field"));
            let def = definition(topic).unwrap_or_else(|| panic!("{id}: {topic} is not ours"));
            assert!(has_field(def, field), "{id}: {topic} has no field {field}");
            topics.insert(topic.to_owned());
        }
    }
    for topic in &topics {
        assert!(
            definition(topic).is_some(),
            "{topic} is not a topic we publish"
        );
    }
    for wanted in [
        MARKERS_TOPIC,
        ACTION_MAP_IMAGE_TOPIC,
        STATE_TOPIC,
        ROTATION_TOPIC,
    ] {
        assert!(topics.contains(wanted), "{wanted} not shown: {topics:?}");
    }
    assert_eq!(configs["3D!boxpush_field"]["followTf"], "world");
}
