//! `stc channel saturate` through the binary a user runs.

use crate::{json, output, stderr};

#[test]
fn saturate_prints_the_measured_figures_and_the_durations_it_used() {
    // The same saturation twice: as JSON, then in the readable form.
    let saturate = [
        "channel",
        "saturate",
        "--stations",
        "10",
        "--seconds",
        "2",
        "--retry-limit",
        "none",
    ];
    let v = json(&output(&[&saturate[..], &["--json"]].concat()));
    for key in [
        "throughput_fraction",
        "collision_probability",
        "slot_s",
        "t_success_s",
        "t_collision_s",
        "payload_s",
    ] {
        assert!(v[key].is_f64(), "{key} in {v}");
    }
    assert_eq!(v["retry_limit"], serde_json::Value::Null);
    assert_eq!(v["t_success_s"].as_f64(), Some(334e-6));
    let p = v["collision_probability"].as_f64().unwrap();
    assert!(p > 0.3 && p < 0.45, "{p}");
    // The readable form names the same figures; the same seed gives the same numbers.
    let text = output(&saturate);
    assert!(text.status.success());
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(text.contains(&format!("collision_probability {p:.4}")), "{text}");
    assert!(text.contains("t_collision_s"), "{text}");
}

#[test]
fn bad_channel_input_exits_2_naming_the_argument_or_key() {
    let dir = tempfile::tempdir().unwrap();
    let over = dir.path().join("over.toml");
    std::fs::write(&over, "[[background]]\nrate_hz = 3000.0\npayload_bytes = 1500\n").unwrap();
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "slot_us = 9\n").unwrap();
    let over = over.to_string_lossy().into_owned();
    let unknown = unknown.to_string_lossy().into_owned();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--stations", "0"], "--stations"),
        (vec!["--stations", "20000"], "--stations"),
        (vec!["--stations", "5", "--seconds", "-1"], "--seconds"),
        (vec!["--stations", "5", "--seconds", "NaN"], "--seconds"),
        (
            vec!["--stations", "5", "--payload-bytes", "5000"],
            "--payload-bytes",
        ),
        (vec!["--stations", "5", "--retry-limit", "0"], "--retry-limit"),
        (vec!["--stations", "5", "--retry-limit", "never"], "--retry-limit"),
        (vec!["--stations", "five"], "--stations"),
        (vec!["--stations", "5", "--medium", &over], "`background`"),
        (vec!["--stations", "5", "--medium", &unknown], "unknown field"),
        (
            vec!["--stations", "5", "--medium", "/nonexistent/medium.toml"],
            "--medium",
        ),
    ];
    for (extra, expect) in cases {
        let mut args = vec!["channel", "saturate"];
        args.extend(extra.iter().copied());
        let o = output(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}: nothing runs");
    }
}
