//! The paper's claims about Tables 1–3, checked against a built table.
//!
//! Each claim quotes what Santos et al. say (or an ordering their table shows) and says
//! whether our numbers agree. `stc montecarlo` prints them under the table; the crate's
//! tests assert the ones that hold in our runs, and `EXPERIMENTS.md` lists those that don't.

use crate::montecarlo::{ExperimentRow, ExperimentTable, MonteCarloRow, MonteCarloTable, TableResult};
use crate::tables::TableId;
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// One claim and its verdict on our numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    /// A short stable identifier, e.g. `T1-fewest-updates`.
    pub id: &'static str,
    /// The claim, with where the paper makes it.
    pub text: &'static str,
    /// Whether our numbers agree.
    pub holds: bool,
    /// Our numbers behind the verdict.
    pub detail: String,
}

fn claim(id: &'static str, text: &'static str, holds: bool, detail: String) -> Claim {
    Claim {
        id,
        text,
        holds,
        detail,
    }
}

fn find<'a>(rows: &'a [MonteCarloRow], trigger: &str) -> Option<&'a MonteCarloRow> {
    rows.iter().find(|r| r.strategy.trigger == trigger)
}

fn errors(rows: &[MonteCarloRow]) -> Vec<&MonteCarloRow> {
    rows.iter()
        .filter(|r| r.strategy.trigger.starts_with("error:"))
        .collect()
}

/// The claims of `result`'s table, evaluated on it.
pub fn claims(result: &TableResult) -> Vec<Claim> {
    match result {
        TableResult::MonteCarlo(t) => match t.table {
            TableId::Reach => table_1(t),
            TableId::Track => table_2(t),
            TableId::Experiment => Vec::new(),
        },
        TableResult::Experiment(t) => table_3(t),
    }
}

fn table_1(t: &MonteCarloTable) -> Vec<Claim> {
    let rows = &t.rows;
    let (Some(cont), Some(p100), Some(p1), Some(lyap)) = (
        find(rows, "continuous"),
        find(rows, "periodic:0.1"),
        find(rows, "periodic:1"),
        find(rows, "lyapunov"),
    ) else {
        return Vec::new();
    };
    let errs = errors(rows);
    let min_other_upd = rows
        .iter()
        .filter(|r| r.strategy.trigger != "lyapunov")
        .map(|r| r.updates.mean)
        .fold(f64::INFINITY, f64::min);
    let min_other_rms = rows
        .iter()
        .filter(|r| r.strategy.trigger != "lyapunov")
        .map(|r| r.d_rms_m.mean)
        .fold(f64::INFINITY, f64::min);
    vec![
        claim(
            "T1-fewest-updates",
            "STC (9) needs the fewest updates on average (Sec. 5.1: 'the lowest update ... average values')",
            lyap.updates.mean < min_other_upd,
            format!("STC (9) {:.2}, fewest of the others {min_other_upd:.2}", lyap.updates.mean),
        ),
        claim(
            "T1-lowest-rms",
            "STC (9) has the lowest AVG d_RMS (Sec. 5.1: '... and performance average values'), \
             in particular lower than continuous",
            lyap.d_rms_m.mean < min_other_rms,
            format!(
                "STC (9) {:.3} m, lowest of the others {min_other_rms:.3} m, continuous {:.3} m",
                lyap.d_rms_m.mean, cont.d_rms_m.mean
            ),
        ),
        claim(
            "T1-lyapunov-fewer-than-periodic",
            "STC (9) needs fewer updates than periodic 1 s (Table 1: 2.5 vs 80)",
            lyap.updates.mean < p1.updates.mean,
            format!("{:.2} vs {:.2}", lyap.updates.mean, p1.updates.mean),
        ),
        claim(
            "T1-error-fewer-than-periodic",
            "Every STC (12) row needs fewer updates than periodic 1 s (Sec. 5.1: STC (12) 'achieves also \
             better results than the periodic implementation')",
            errs.iter().all(|e| e.updates.mean < p1.updates.mean),
            errs.iter().map(|e| format!("{:.2}", e.updates.mean)).collect::<Vec<_>>().join(", ")
                + &format!(" vs {:.2}", p1.updates.mean),
        ),
        claim(
            "T1-error-better-rms-than-periodic",
            "Every STC (12) row has a lower AVG d_RMS than periodic 100 ms (Table 1: 70.98, 64.94, 71.35 vs 73.04)",
            errs.iter().all(|e| e.d_rms_m.mean < p100.d_rms_m.mean),
            errs.iter().map(|e| format!("{:.3}", e.d_rms_m.mean)).collect::<Vec<_>>().join(", ")
                + &format!(" vs {:.3} m", p100.d_rms_m.mean),
        ),
        claim(
            "T1-periodic-order",
            "AVG d_RMS: periodic 1 s < periodic 100 ms < continuous (Table 1: 70.48 < 73.04 < 73.33)",
            p1.d_rms_m.mean < p100.d_rms_m.mean && p100.d_rms_m.mean < cont.d_rms_m.mean,
            format!(
                "{:.3} / {:.3} / {:.3} m",
                p1.d_rms_m.mean, p100.d_rms_m.mean, cont.d_rms_m.mean
            ),
        ),
    ]
}

fn table_2(t: &MonteCarloTable) -> Vec<Claim> {
    let rows = &t.rows;
    let (Some(cont), Some(p100), Some(p1), Some(lyap)) = (
        find(rows, "continuous"),
        find(rows, "periodic:0.1"),
        find(rows, "periodic:1"),
        find(rows, "lyapunov"),
    ) else {
        return Vec::new();
    };
    let errs = errors(rows);
    let min_other_rms = rows
        .iter()
        .filter(|r| r.strategy.trigger != "lyapunov")
        .map(|r| r.d_rms_m.mean)
        .fold(f64::INFINITY, f64::min);
    let largest_error = errs.last().copied();
    let fewest = rows
        .iter()
        .min_by(|a, b| a.updates.mean.total_cmp(&b.updates.mean))
        .map(|r| r.strategy.label.clone())
        .unwrap_or_default();
    vec![
        claim(
            "T2-lowest-rms",
            "STC (9) has the lowest AVG d_RMS (Sec. 5.2: 'our controller obtains the best average performance')",
            lyap.d_rms_m.mean < min_other_rms,
            format!("STC (9) {:.4} m, lowest of the others {min_other_rms:.4} m", lyap.d_rms_m.mean),
        ),
        claim(
            "T2-error-fewest-updates",
            "STC (12) at its largest threshold needs the fewest updates (Sec. 5.2: 'the STC with the \
             triggering condition (12) the lowest number of updates when the threshold is 0.25')",
            largest_error.is_some_and(|e| e.strategy.label == fewest),
            format!("fewest updates: {fewest}"),
        ),
        claim(
            "T2-stc-fewer-than-periodic-100ms",
            "Both STC rules need fewer updates than periodic 100 ms (Table 2: 45-115 vs 800)",
            lyap.updates.mean < p100.updates.mean && errs.iter().all(|e| e.updates.mean < p100.updates.mean),
            format!(
                "STC (9) {:.2}; STC (12) {}",
                lyap.updates.mean,
                errs.iter().map(|e| format!("{:.2}", e.updates.mean)).collect::<Vec<_>>().join(", ")
            ),
        ),
        claim(
            "T2-lyapunov-more-than-periodic-1s",
            "STC (9) needs more updates than periodic 1 s (Table 2: 81.64 vs 80)",
            lyap.updates.mean > p1.updates.mean,
            format!("{:.2} vs {:.2}", lyap.updates.mean, p1.updates.mean),
        ),
        claim(
            "T2-periodic-1s-worst-periodic",
            "AVG d_RMS: periodic 1 s is worse than periodic 100 ms and continuous (Table 2: 4.91 vs 4.14, 4.08)",
            p1.d_rms_m.mean > p100.d_rms_m.mean && p1.d_rms_m.mean > cont.d_rms_m.mean,
            format!(
                "{:.4} vs {:.4}, {:.4} m",
                p1.d_rms_m.mean, p100.d_rms_m.mean, cont.d_rms_m.mean
            ),
        ),
    ]
}

fn table_3(t: &ExperimentTable) -> Vec<Claim> {
    let rows = &t.rows;
    let by = |trigger: &str| rows.iter().find(|r| r.strategy.trigger == trigger);
    let (Some(p1ms), Some(p100), Some(p1), Some(lyap)) = (
        by("periodic:0.001"),
        by("periodic:0.1"),
        by("periodic:1"),
        by("lyapunov"),
    ) else {
        return Vec::new();
    };
    let others: Vec<&ExperimentRow> = rows.iter().filter(|r| r.strategy.trigger != "lyapunov").collect();
    let errs: Vec<&ExperimentRow> = rows
        .iter()
        .filter(|r| r.strategy.trigger.starts_with("error:"))
        .collect();
    let inf = f64::INFINITY;
    let switch = |r: &ExperimentRow| r.switch_time_s.unwrap_or(inf);
    let min_upd = others.iter().map(|r| r.updates).min().unwrap_or(u64::MAX);
    let min_rms = others.iter().map(|r| r.d_rms_m).fold(inf, f64::min);
    let min_switch = others.iter().map(|r| switch(r)).fold(inf, f64::min);
    let min_track = others
        .iter()
        .map(|r| r.tracking_updates)
        .min()
        .unwrap_or(u64::MAX);
    let periodic = [p1ms, p100, p1];
    vec![
        claim(
            "T3-fewest-updates",
            "STC (9) needs the fewest updates (Sec. 6: 'the lowest number of updates')",
            lyap.updates < min_upd,
            format!("STC (9) {}, fewest of the others {min_upd}", lyap.updates),
        ),
        claim(
            "T3-lowest-rms",
            "STC (9) has the lowest d_RMS (Sec. 6: 'our controller obtains the best average performance')",
            lyap.d_rms_m < min_rms,
            format!(
                "STC (9) {:.3} m, lowest of the others {min_rms:.3} m",
                lyap.d_rms_m
            ),
        ),
        claim(
            "T3-earliest-switch",
            "STC (9) switches to tracking first (Sec. 6: 'our controller manages to do it in less time')",
            switch(lyap) < min_switch,
            format!(
                "STC (9) {:.3} s, earliest of the others {min_switch:.3} s",
                switch(lyap)
            ),
        ),
        claim(
            "T3-single-approach-update",
            "STC (9) reaches the switch with a single approach update (Sec. 6: 'with a single sample')",
            lyap.approaching_updates == 1,
            format!("{} approach updates", lyap.approaching_updates),
        ),
        claim(
            "T3-fewer-than-periodic",
            "STC (9) needs fewer updates than every periodic strategy (Table 3: 36 vs 81 and more)",
            periodic.iter().all(|p| lyap.updates < p.updates),
            format!(
                "{} vs {}",
                lyap.updates,
                periodic
                    .iter()
                    .map(|p| p.updates.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
        claim(
            "T3-fewest-tracking-updates",
            "STC (9) needs the fewest tracking updates (Table 3: 35 vs 39 and more)",
            lyap.tracking_updates < min_track,
            format!(
                "STC (9) {}, fewest of the others {min_track}",
                lyap.tracking_updates
            ),
        ),
        claim(
            "T3-periodic-switch-order",
            "Switch time: periodic 1 ms > 100 ms > 1 s (Table 3: 18.694 > 18.60 > 17.75 s)",
            switch(p1ms) > switch(p100) && switch(p100) > switch(p1),
            format!("{:.3} / {:.3} / {:.3} s", switch(p1ms), switch(p100), switch(p1)),
        ),
        claim(
            "T3-error-threshold-order",
            "STC (12): a larger threshold switches earlier with fewer approach updates \
             (Table 3: 17.83 > 16.01 > 13.72 s; 21 > 7 > 3 updates)",
            errs.windows(2)
                .all(|w| switch(w[0]) > switch(w[1]) && w[0].approaching_updates > w[1].approaching_updates),
            errs.iter()
                .map(|e| format!("{:.3} s / {}", switch(e), e.approaching_updates))
                .collect::<Vec<_>>()
                .join(", "),
        ),
    ]
}

/// The claims as text lines (`[holds]` / `[DOES NOT HOLD]`).
pub fn claims_to_text(claims: &[Claim]) -> String {
    let mut s = String::new();
    if claims.is_empty() {
        return s;
    }
    let _ = writeln!(s, "The paper's claims on our numbers:");
    for c in claims {
        let verdict = if c.holds { "holds        " } else { "DOES NOT HOLD" };
        let _ = writeln!(
            s,
            "  [{verdict}] {}\n                  ours: {}",
            c.text, c.detail
        );
    }
    s
}

/// The claims as a Markdown list.
pub fn claims_to_markdown(claims: &[Claim]) -> String {
    let mut s = String::new();
    if claims.is_empty() {
        return s;
    }
    let _ = writeln!(s, "| Claim (the paper's) | Holds in our runs | Our numbers |");
    let _ = writeln!(s, "|---|:---:|---|");
    for c in claims {
        let _ = writeln!(
            s,
            "| {} (`{}`) | {} | {} |",
            c.text.replace('|', "/"),
            c.id,
            if c.holds { "yes" } else { "**no**" },
            c.detail.replace('|', "/")
        );
    }
    s
}
