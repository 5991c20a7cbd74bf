//! `stc simulate` and `stc presets` through the binary a user runs.

use crate::{output, stderr};
use std::path::Path;

fn preset_toml(name: &str) -> toml::Table {
    let o = output(&["presets", "--show", name]);
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8(o.stdout).unwrap().parse().unwrap()
}

fn set(table: &mut toml::Table, dotted: &str, value: toml::Value) {
    let mut parts: Vec<&str> = dotted.split('.').collect();
    let last = parts.pop().unwrap();
    let mut t = table;
    for p in parts {
        t = t
            .get_mut(p)
            .and_then(|v| v.as_table_mut())
            .unwrap_or_else(|| panic!("no table {p}"));
    }
    t.insert(last.to_string(), value);
}

fn write(dir: &Path, name: &str, table: &toml::Table) -> String {
    let path = dir.join(name);
    std::fs::write(&path, toml::to_string(table).unwrap()).unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn every_invalid_value_gets_its_own_message_and_exit_code_2() {
    use toml::Value::{Float, Integer, String as S};
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, &str, toml::Value, &str)> = vec![
        (
            "paper-reach",
            "horizon_s",
            Float(-1.0),
            "`horizon_s`: must be > 0",
        ),
        (
            "paper-reach",
            "horizon_s",
            Float(f64::NAN),
            "`horizon_s`: must be a finite number",
        ),
        (
            "paper-reach",
            "plant_step_s",
            Float(0.003),
            "`plant_step_s`: must divide horizon_s",
        ),
        (
            "paper-reach",
            "metric_step_s",
            Float(0.0),
            "`metric_step_s`: must be > 0",
        ),
        (
            "paper-reach",
            "metric_step_s",
            Float(0.007),
            "`metric_step_s`: must divide horizon_s",
        ),
        ("paper-reach", "name", S(" ".into()), "`name`: must not be empty"),
        (
            "paper-reach",
            "robot.start.x",
            Float(f64::INFINITY),
            "`robot.start.x`: must be a finite number",
        ),
        (
            "paper-reach",
            "controller.approach.lambda",
            Float(0.0),
            "`controller.approach.lambda`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.approach.k_v1",
            Float(-0.1),
            "`controller.approach.k_v1`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.approach.k_w1",
            Float(0.0),
            "`controller.approach.k_w1`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.tracking.k_v2",
            Float(0.0),
            "`controller.tracking.k_v2`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.tracking.k_w2",
            Float(-2.0),
            "`controller.tracking.k_w2`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.switch_distance_m",
            Float(0.0),
            "`controller.switch_distance_m`: must be > 0",
        ),
        (
            "paper-reach",
            "controller.arrival_tolerance_m",
            Float(-0.01),
            "`controller.arrival_tolerance_m`: must be >= 0",
        ),
        (
            "paper-experiment",
            "controller.arrival_tolerance_m",
            Float(2.0),
            "`controller.arrival_tolerance_m`: must be smaller",
        ),
        (
            "paper-reach",
            "trigger.v0",
            Float(0.0),
            "`trigger.v0`: must be > 0",
        ),
        (
            "paper-reach",
            "trigger.scan_step_s",
            Float(0.0),
            "`trigger.scan_step_s`: must be > 0",
        ),
        (
            "paper-reach",
            "trigger.resolution_s",
            // Neither refined to 1 µs nor the scan step (1 ms): refused.
            Float(1e-4),
            "`trigger.resolution_s`: must be at most 1e-6 s, or equal to trigger.scan_step_s",
        ),
        (
            "paper-reach",
            "trigger.min_interval_s",
            Float(-1.0),
            "`trigger.min_interval_s`: must be > 0",
        ),
        (
            "paper-reach",
            "trigger.max_interval_s",
            Float(0.0),
            "`trigger.max_interval_s`: must be > 0",
        ),
        (
            "paper-reach",
            "trigger.max_updates",
            Integer(0),
            "`trigger.max_updates`: must be >= 1",
        ),
        (
            "paper-track",
            "reference.radius",
            Float(0.0),
            "`reference.radius`: must be > 0",
        ),
        (
            "paper-track",
            "reference.duration_s",
            Float(-3.0),
            "`reference.duration_s`: must be > 0",
        ),
        (
            "paper-track",
            "reference.speed",
            Float(f64::NAN),
            "`reference.speed`: must be a finite number",
        ),
        (
            "paper-experiment",
            "reference.laps",
            Integer(0),
            "`reference.laps`: must be >= 1",
        ),
        (
            "paper-experiment",
            "reference.speed",
            Float(-0.3),
            "`reference.speed`: must be > 0",
        ),
        (
            "paper-reach",
            "trigger.bogus",
            Integer(1),
            "unknown field `bogus`",
        ),
        (
            "paper-reach",
            "trigger.rule",
            S("sometimes".into()),
            "unknown variant `sometimes`",
        ),
        (
            "paper-reach",
            "controller.mode",
            S("drift".into()),
            "unknown variant `drift`",
        ),
    ];
    let mut messages = std::collections::HashSet::new();
    for (i, (base, key, value, expected)) in cases.into_iter().enumerate() {
        let mut t = preset_toml(base);
        set(&mut t, key, value);
        let file = write(dir.path(), &format!("case{i}.toml"), &t);
        let o = output(&["simulate", "--scenario", &file]);
        assert_eq!(o.status.code(), Some(2), "{key}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(expected), "{key}: expected {expected:?} in {err:?}");
        assert!(!err.contains("panicked"), "{err}");
        messages.insert(err.lines().next().unwrap_or_default().replace(&file, ""));
    }
    // Every case produced a message of its own.
    assert_eq!(messages.len(), 29);
}

#[test]
fn bad_preset_trigger_and_file_exit_2() {
    for args in [
        vec!["simulate", "--preset", "no-such"],
        vec!["simulate", "--trigger", "sometimes"],
        vec!["simulate", "--trigger", "periodic:-1"],
        vec!["simulate", "--scenario", "/nonexistent/scenario.toml"],
        vec!["presets", "--show", "no-such"],
        vec!["simulate", "--bogus-flag"],
    ] {
        let o = output(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).is_empty());
    }
}

#[test]
fn json_report_has_the_documented_fields_and_presets_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let direct = output(&["simulate", "--preset", "paper-reach", "--json"]);
    assert!(direct.status.success());
    let v: serde_json::Value = serde_json::from_slice(&direct.stdout).unwrap();
    for key in [
        "scenario",
        "trigger",
        "duration_s",
        "updates",
        "update_times_s",
        "d_rms_m",
        "switch_time_s",
        "phases",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert!(v["switch_time_s"].is_null());
    assert!(v["phases"]["approaching"]["updates"].is_u64());
    assert!(v["phases"]["tracking"].get("d_rms_m").is_some());
    let file = write(dir.path(), "reach.toml", &preset_toml("paper-reach"));
    let via_file = output(&["simulate", "--scenario", &file, "--json"]);
    assert_eq!(direct.stdout, via_file.stdout);
    let summary = output(&["simulate", "--preset", "paper-reach"]);
    assert!(String::from_utf8_lossy(&summary.stdout).contains("updates         4"));
}

#[test]
fn help_explains_every_subcommand() {
    for args in [
        vec!["--help"],
        vec!["simulate", "--help"],
        vec!["presets", "--help"],
    ] {
        let o = output(&args);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"));
    }
}
