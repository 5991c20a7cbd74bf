//! summary.json: its text, and what the launcher adds to it once every service has ended.

use std::path::Path;

use anyhow::{Context as _, Result};

use crate::bridge::{LinkSummary, LINK_REPORT};

/// The text of summary.json for a summary: pretty JSON and a newline (the monitor writes it,
/// the launcher completes it; keys in order, so a field added leaves every other byte alone).
pub fn summary_text(summary: &serde_json::Value) -> Result<String> {
    Ok(serde_json::to_string_pretty(summary)? + "\n")
}

/// Completes the summary.json in `out`, once every service of the run has ended:
/// * a run split over hosts on the wall clock: the `link` section, from the report the
///   centre's bridge leaves in `out` when it ends (the file is removed: the summary holds it);
///   in simulated time the report stays beside the summary, which stays the run's own;
/// * a run stopped before its end (the monitor then wrote the summary of what was recorded,
///   with its `end_reason`): `cause` — or the peer's loss the bridge reported — goes before
///   the monitor's reason.
///
/// Returns whether `out` holds a summary. Without a link report nor a run stopped early, the
/// file is left untouched.
pub fn complete_summary(out: &Path, cause: Option<&str>) -> Result<bool> {
    let path = out.join("summary.json");
    if !path.exists() {
        return Ok(false);
    }
    let report = out.join(LINK_REPORT);
    let link: Option<LinkSummary> = if report.exists() {
        let text =
            std::fs::read_to_string(&report).with_context(|| format!("reading {}", report.display()))?;
        Some(serde_json::from_str(&text).with_context(|| format!("parsing {}", report.display()))?)
    } else {
        None
    };
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut summary: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let fields = summary
        .as_object_mut()
        .with_context(|| format!("{} is not a JSON object", path.display()))?;
    let early = fields
        .get("end_reason")
        .and_then(|r| r.as_str())
        .map(str::to_string);
    let cause = link.as_ref().and_then(|l| l.peer_lost.as_deref()).or(cause);
    // In simulated time the summary is the run's, bit for bit whichever hosts ran it: the
    // link's wall-clock figures of the real transport stay in their own file.
    let sim = fields.get("clock").and_then(|c| c.as_str()) == Some("sim");
    let link = link.as_ref().filter(|_| !sim);
    let changed = match (early, cause) {
        (Some(recorded), Some(cause)) => {
            fields.insert("end_reason".into(), format!("{cause}; {recorded}").into());
            true
        }
        _ => false,
    };
    if link.is_none() && !changed {
        return Ok(true);
    }
    if let Some(link) = &link {
        fields.insert("link".into(), serde_json::to_value(link)?);
    }
    std::fs::write(&path, summary_text(&summary)?).with_context(|| format!("writing {}", path.display()))?;
    if link.is_some() {
        std::fs::remove_file(&report).with_context(|| format!("removing {}", report.display()))?;
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::monitor::UpdateStats;

    fn folder(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("stc-summary-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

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
        let dir = folder("plain");
        let text = write_summary(&dir, serde_json::json!({"updates": 3, "d_rms_m": 0.1 + 0.2}));
        assert!(complete_summary(&dir, None).unwrap());
        assert!(complete_summary(&dir, Some("a cause")).unwrap());
        assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), text);
        let none = folder("none");
        assert!(!complete_summary(&none, None).unwrap());
        for d in [dir, none] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    #[test]
    fn the_link_report_is_folded_in_and_every_other_byte_stays() {
        let dir = folder("link");
        let fields = serde_json::json!({"updates": 3, "d_rms_m": 0.1 + 0.2, "zeta": [1.5e-300]});
        let text = write_summary(&dir, fields);
        std::fs::write(dir.join(LINK_REPORT), serde_json::to_string(&link(None)).unwrap()).unwrap();
        complete_summary(&dir, None).unwrap();
        assert!(!dir.join(LINK_REPORT).exists());
        let mut done = read_summary(&dir);
        let folded: LinkSummary = serde_json::from_value(done["link"].clone()).unwrap();
        assert_eq!(folded, link(None));
        assert!(done.get("end_reason").is_none());
        done.as_object_mut().unwrap().remove("link");
        assert_eq!(summary_text(&done).unwrap(), text);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn in_simulated_time_the_link_report_stays_beside_an_untouched_summary() {
        let dir = folder("sim-link");
        let text = write_summary(&dir, serde_json::json!({"clock": "sim", "updates": 3}));
        let report = serde_json::to_string(&link(None)).unwrap();
        std::fs::write(dir.join(LINK_REPORT), &report).unwrap();
        assert!(complete_summary(&dir, None).unwrap());
        assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), text);
        assert_eq!(std::fs::read_to_string(dir.join(LINK_REPORT)).unwrap(), report);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_run_stopped_early_says_why_before_what_was_recorded() {
        // The peer's loss the bridge reported goes before the launcher's cause.
        for (name, peer_lost, expected) in [
            (
                "early-link",
                Some("the robot host disappeared"),
                "the robot host disappeared; recorded up to 2 s",
            ),
            ("early", None, "the bridge exited; recorded up to 2 s"),
        ] {
            let dir = folder(name);
            write_summary(
                &dir,
                serde_json::json!({"updates": 3, "end_reason": "recorded up to 2 s"}),
            );
            if let Some(why) = peer_lost {
                let report = serde_json::to_string(&link(Some(why))).unwrap();
                std::fs::write(dir.join(LINK_REPORT), report).unwrap();
            }
            complete_summary(&dir, Some("the bridge exited")).unwrap();
            assert_eq!(read_summary(&dir)["end_reason"], expected);
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}
