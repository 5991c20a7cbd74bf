//! The JSON channels' schemas: self-contained objects that name their fields.

use stc_viewer::messages::{
    json_schema, ChannelLoadMessage, CountersMessage, RunMessage, TrackMessage, UpdateMessage,
    ViewerStatsMessage,
};

#[test]
fn schemas_are_self_contained_objects() {
    for bytes in [
        json_schema::<RunMessage>(),
        json_schema::<UpdateMessage>(),
        json_schema::<TrackMessage>(),
        json_schema::<CountersMessage>(),
        json_schema::<ChannelLoadMessage>(),
        json_schema::<ViewerStatsMessage>(),
    ] {
        let text = String::from_utf8(bytes).unwrap();
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(value["type"], "object", "{text}");
        assert!(!text.contains("$ref"), "{text}");
        assert!(
            value["required"].as_array().is_some_and(|r| !r.is_empty()),
            "{text}"
        );
    }
}

#[test]
fn update_schema_names_its_fields() {
    let value: serde_json::Value = serde_json::from_slice(&json_schema::<UpdateMessage>()).unwrap();
    let props = value["properties"].as_object().unwrap();
    for key in ["robot", "index", "t_s", "x", "y", "interval_s", "next_t_s"] {
        assert!(props.contains_key(key), "{key} missing in {value}");
    }
}
