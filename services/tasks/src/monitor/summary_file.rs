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
