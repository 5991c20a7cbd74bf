//! summary.json: what the launcher adds to the monitor's once every service has ended.

use std::path::Path;

use stc_tasks::bridge::{LinkSummary, LINK_REPORT};
use stc_tasks::monitor::{complete_summary, summary_text, UpdateStats};

fn write_summary(dir: &Path, v: serde_json::Value) -> String {
    let text = summary_text(&v).unwrap();
    std::fs::write(dir.join("summary.json"), &text).unwrap();
    text
}

fn read_summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn link(peer_lost: Option<&str>) -> LinkSummary {
    let stats = UpdateStats::of(vec![1_000, 2_000, 3_000]);
    LinkSummary {
        uplink_delay: stats,
        downlink_delay: stats,
        round_trip: stats,
        offset_uncertainty_s: Some(5e-6),
        refused_frames: 0,
        not_relayed: 0,
        peer_lost: peer_lost.map(str::to_string),
        compensation: None,
    }
}

#[test]
fn a_plain_summary_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let text = write_summary(dir, serde_json::json!({"updates": 3, "d_rms_m": 0.1 + 0.2}));
    assert!(complete_summary(dir, None).unwrap());
    assert!(complete_summary(dir, Some("a cause")).unwrap());
    assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), text);
    let none = tempfile::tempdir().unwrap();
    assert!(!complete_summary(none.path(), None).unwrap());
}

#[test]
fn the_link_report_is_folded_in_and_every_other_byte_stays() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let fields = serde_json::json!({"updates": 3, "d_rms_m": 0.1 + 0.2, "zeta": [1.5e-300]});
    let text = write_summary(dir, fields);
    std::fs::write(dir.join(LINK_REPORT), serde_json::to_string(&link(None)).unwrap()).unwrap();
    complete_summary(dir, None).unwrap();
    assert!(!dir.join(LINK_REPORT).exists());
    let mut done = read_summary(dir);
    let folded: LinkSummary = serde_json::from_value(done["link"].clone()).unwrap();
    assert_eq!(folded, link(None));
    assert!(done.get("end_reason").is_none());
    done.as_object_mut().unwrap().remove("link");
    assert_eq!(summary_text(&done).unwrap(), text);
}

#[test]
fn in_simulated_time_the_link_report_stays_beside_an_untouched_summary() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let text = write_summary(dir, serde_json::json!({"clock": "sim", "updates": 3}));
    let report = serde_json::to_string(&link(None)).unwrap();
    std::fs::write(dir.join(LINK_REPORT), &report).unwrap();
    assert!(complete_summary(dir, None).unwrap());
    assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), text);
    assert_eq!(std::fs::read_to_string(dir.join(LINK_REPORT)).unwrap(), report);
}

#[test]
fn a_run_stopped_early_says_why_before_what_was_recorded() {
    // The peer's loss the bridge reported goes before the launcher's cause.
    for (peer_lost, expected) in [
        (
            Some("the robot host disappeared"),
            "the robot host disappeared; recorded up to 2 s",
        ),
        (None, "the bridge exited; recorded up to 2 s"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let dir = dir.path();
        write_summary(
            dir,
            serde_json::json!({"updates": 3, "end_reason": "recorded up to 2 s"}),
        );
        if let Some(why) = peer_lost {
            let report = serde_json::to_string(&link(Some(why))).unwrap();
            std::fs::write(dir.join(LINK_REPORT), report).unwrap();
        }
        complete_summary(dir, Some("the bridge exited")).unwrap();
        assert_eq!(read_summary(dir)["end_reason"], expected);
    }
}
