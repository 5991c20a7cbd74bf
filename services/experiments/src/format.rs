//! Renderings of the tables: readable text for the terminal, Markdown, and CSV.
//!
//! Every rendering puts the paper's published numbers beside ours, labelled as the paper's.

use crate::montecarlo::{ExperimentRow, ExperimentTable, MonteCarloTable, TableResult};
use crate::paper::PaperExperimentRow;
use crate::sweep::{Sweep, RMS_TOLERANCE};
use crate::tables::TableId;
use std::fmt::Write;

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$}")).unwrap_or_else(|| "-".into())
}

fn csv_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn monte_carlo_header(t: &MonteCarloTable) -> String {
    format!(
        "{}: preset {}, {} runs per strategy, seed {}\ninitial poses: {}",
        t.table.title(),
        t.table.preset(),
        t.runs,
        t.seed,
        t.poses.describe()
    )
}

const EXPERIMENT_METRICS: [&str; 7] = [
    "Updates",
    "d_RMS (m)",
    "Switch time (s)",
    "Updates approaching",
    "d_RMS approaching (m)",
    "Updates tracking",
    "d_RMS tracking (m)",
];

fn experiment_ours(r: &ExperimentRow) -> [String; 7] {
    [
        r.updates.to_string(),
        format!("{:.3}", r.d_rms_m),
        opt(r.switch_time_s, 3),
        r.approaching_updates.to_string(),
        opt(r.approaching_d_rms_m, 3),
        r.tracking_updates.to_string(),
        opt(r.tracking_d_rms_m, 3),
    ]
}

fn experiment_paper(p: &PaperExperimentRow) -> [String; 7] {
    [
        format!("{}", p.updates),
        format!("{}", p.d_rms_m),
        format!("{}", p.switch_time_s),
        format!("{}", p.approaching_updates),
        format!("{}", p.approaching_d_rms_m),
        format!("{}", p.tracking_updates),
        format!("{}", p.tracking_d_rms_m),
    ]
}

/// What the paper's column beside ours is, when it is not the same strategy (the paper's
/// error-rule thresholds differ from ours): e.g. `paper's: eV0 = 0.005`.
fn paper_column_note(ours: &str, paper: Option<&PaperExperimentRow>) -> String {
    match paper {
        Some(p) if p.label != ours => format!("paper's: {}", p.label.replace("STC (12) ", "")),
        Some(_) => "paper's: same".to_string(),
        None => String::new(),
    }
}

/// The paper's two halves of Table 3: the periodic columns, then the STC (12) columns, each
/// followed by STC (9) (the paper prints it in both).
fn experiment_halves(n: usize) -> [Vec<usize>; 2] {
    let last = n - 1;
    [vec![0, 1, 2, last], vec![3, 4, 5, last]]
}

/// The readable text table printed on stdout.
pub fn to_text(result: &TableResult) -> String {
    match result {
        TableResult::MonteCarlo(t) => monte_carlo_text(t),
        TableResult::Experiment(t) => experiment_text(t),
    }
}

fn monte_carlo_text(t: &MonteCarloTable) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}\n", monte_carlo_header(t));
    let _ = writeln!(
        s,
        "{:<24} {:>9} {:>9} {:>10} {:>10}  | {:<22} {:>8} {:>8} {:>9} {:>9}",
        "ours: strategy",
        "AVG Upd",
        "STD Upd",
        "AVG dRMS",
        "STD dRMS",
        "PAPER: row",
        "AVG Upd",
        "STD Upd",
        "AVG dRMS",
        "STD dRMS"
    );
    let _ = writeln!(s, "{:<24} {:>9} {:>9} {:>10} {:>10}  |", "", "", "", "(m)", "(m)");
    let paper = t.table.paper_monte_carlo();
    for (i, r) in t.rows.iter().enumerate() {
        let _ = write!(
            s,
            "{:<24} {:>9.2} {:>9.2} {:>10.3} {:>10.3}  |",
            r.strategy.label, r.updates.mean, r.updates.std, r.d_rms_m.mean, r.d_rms_m.std
        );
        if let Some(p) = paper.and_then(|p| p.get(i)) {
            let _ = write!(
                s,
                " {:<22} {:>8} {:>8} {:>9.2} {:>9.2}",
                p.label,
                opt(p.avg_updates, 2),
                opt(p.std_updates, 2),
                p.avg_d_rms_m,
                p.std_d_rms_m
            );
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "\nSTD is the sample standard deviation over runs; PAPER columns are Santos et al.'s published values."
    );
    s
}

fn experiment_text(t: &ExperimentTable) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: preset {}, one run per strategy from the preset's start\n",
        TableId::Experiment.title(),
        TableId::Experiment.preset()
    );
    let paper = TableId::Experiment.paper_experiment();
    for half in experiment_halves(t.rows.len()) {
        let _ = write!(s, "{:<24}", "");
        for &k in &half {
            let _ = write!(s, " | {:^21}", t.rows[k].strategy.label);
        }
        let _ = write!(s, "\n{:<24}", "");
        for &k in &half {
            let note = paper_column_note(&t.rows[k].strategy.label, paper.and_then(|p| p.get(k)));
            let _ = write!(s, " | {note:^21}");
        }
        let _ = write!(s, "\n{:<24}", "");
        for _ in &half {
            let _ = write!(s, " | {:>10} {:>10}", "ours", "PAPER");
        }
        s.push('\n');
        let ours: Vec<[String; 7]> = half.iter().map(|&k| experiment_ours(&t.rows[k])).collect();
        let theirs: Vec<Option<[String; 7]>> = half
            .iter()
            .map(|&k| paper.and_then(|p| p.get(k)).map(experiment_paper))
            .collect();
        for (m, metric) in EXPERIMENT_METRICS.iter().enumerate() {
            let _ = write!(s, "{metric:<24}");
            for (o, p) in ours.iter().zip(&theirs) {
                let p = p.as_ref().map(|p| p[m].clone()).unwrap_or_else(|| "-".into());
                let _ = write!(s, " | {:>10} {:>10}", o[m], p);
            }
            s.push('\n');
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "PAPER columns are Santos et al.'s published values (a real P3-DX robot, not the ideal model)."
    );
    s
}

/// The table in Markdown, ours beside the paper's.
pub fn to_markdown(result: &TableResult) -> String {
    let mut s = String::new();
    match result {
        TableResult::MonteCarlo(t) => {
            let _ = writeln!(s, "{}\n", monte_carlo_header(t).replace('\n', "  \n"));
            let _ = writeln!(
                s,
                "| Strategy | AVG Upd | STD Upd | AVG d_RMS (m) | STD d_RMS (m) | Paper's row | Paper AVG Upd | Paper STD Upd | Paper AVG d_RMS (m) | Paper STD d_RMS (m) |"
            );
            let _ = writeln!(s, "|---|---:|---:|---:|---:|---|---:|---:|---:|---:|");
            let paper = t.table.paper_monte_carlo();
            for (i, r) in t.rows.iter().enumerate() {
                let _ = write!(
                    s,
                    "| {} | {:.2} | {:.2} | {:.3} | {:.3} |",
                    r.strategy.label, r.updates.mean, r.updates.std, r.d_rms_m.mean, r.d_rms_m.std
                );
                match paper.and_then(|p| p.get(i)) {
                    Some(p) => {
                        let _ = writeln!(
                            s,
                            " {} | {} | {} | {:.2} | {:.2} |",
                            p.label,
                            opt(p.avg_updates, 2),
                            opt(p.std_updates, 2),
                            p.avg_d_rms_m,
                            p.std_d_rms_m
                        );
                    }
                    None => s.push_str(" | | | | |\n"),
                }
            }
        }
        TableResult::Experiment(t) => {
            let _ = writeln!(
                s,
                "{}: preset {}, one run per strategy; each cell is ours (paper's).\n",
                TableId::Experiment.title(),
                TableId::Experiment.preset()
            );
            let paper = TableId::Experiment.paper_experiment();
            for half in experiment_halves(t.rows.len()) {
                let _ = write!(s, "| |");
                for &k in &half {
                    let label = &t.rows[k].strategy.label;
                    let note = paper_column_note(label, paper.and_then(|p| p.get(k)));
                    let _ = write!(s, " {label}<br>({note}) |");
                }
                let _ = write!(s, "\n|---|");
                for _ in &half {
                    s.push_str("---:|");
                }
                s.push('\n');
                let ours: Vec<[String; 7]> = half.iter().map(|&k| experiment_ours(&t.rows[k])).collect();
                let theirs: Vec<Option<[String; 7]>> = half
                    .iter()
                    .map(|&k| paper.and_then(|p| p.get(k)).map(experiment_paper))
                    .collect();
                for (m, metric) in EXPERIMENT_METRICS.iter().enumerate() {
                    let _ = write!(s, "| {metric} |");
                    for (o, p) in ours.iter().zip(&theirs) {
                        let p = p.as_ref().map(|p| p[m].clone()).unwrap_or_else(|| "-".into());
                        let _ = write!(s, " {} ({}) |", o[m], p);
                    }
                    s.push('\n');
                }
                s.push('\n');
            }
        }
    }
    s
}

/// The table as CSV, one line per strategy (Tables 1–2) or per strategy and metric
/// (Table 3), with the paper's values in their own columns.
pub fn to_csv(result: &TableResult) -> String {
    let mut s = String::new();
    match result {
        TableResult::MonteCarlo(t) => {
            s.push_str(
                "table,strategy,trigger,runs,seed,avg_updates,std_updates,avg_d_rms_m,std_d_rms_m,\
                 paper_row,paper_avg_updates,paper_std_updates,paper_avg_d_rms_m,paper_std_d_rms_m\n",
            );
            let paper = t.table.paper_monte_carlo();
            for (i, r) in t.rows.iter().enumerate() {
                let p = paper.and_then(|p| p.get(i));
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    t.table.number(),
                    csv_field(&r.strategy.label),
                    csv_field(&r.strategy.trigger),
                    t.runs,
                    t.seed,
                    r.updates.mean,
                    r.updates.std,
                    r.d_rms_m.mean,
                    r.d_rms_m.std,
                    p.map(|p| csv_field(p.label)).unwrap_or_default(),
                    csv_opt(p.and_then(|p| p.avg_updates)),
                    csv_opt(p.and_then(|p| p.std_updates)),
                    csv_opt(p.map(|p| p.avg_d_rms_m)),
                    csv_opt(p.map(|p| p.std_d_rms_m)),
                );
            }
        }
        TableResult::Experiment(t) => {
            s.push_str("table,strategy,trigger,metric,ours,paper_column,paper\n");
            let paper = TableId::Experiment.paper_experiment();
            for (k, r) in t.rows.iter().enumerate() {
                let ours = [
                    Some(r.updates as f64),
                    Some(r.d_rms_m),
                    r.switch_time_s,
                    Some(r.approaching_updates as f64),
                    r.approaching_d_rms_m,
                    Some(r.tracking_updates as f64),
                    r.tracking_d_rms_m,
                ];
                let theirs = paper.and_then(|p| p.get(k)).map(|p| {
                    [
                        p.updates,
                        p.d_rms_m,
                        p.switch_time_s,
                        p.approaching_updates,
                        p.approaching_d_rms_m,
                        p.tracking_updates,
                        p.tracking_d_rms_m,
                    ]
                });
                let column = paper.and_then(|p| p.get(k)).map(|p| p.label).unwrap_or_default();
                for (m, metric) in EXPERIMENT_METRICS.iter().enumerate() {
                    let _ = writeln!(
                        s,
                        "3,{},{},{},{},{},{}",
                        csv_field(&r.strategy.label),
                        csv_field(&r.strategy.trigger),
                        csv_field(metric),
                        csv_opt(ours[m]),
                        csv_field(column),
                        csv_opt(theirs.map(|p| p[m])),
                    );
                }
            }
        }
    }
    s
}

fn sweep_rows(sw: &Sweep) -> Vec<(f64, [String; 6], bool, bool)> {
    let best = sw
        .points
        .iter()
        .map(|p| p.d_rms_m.mean)
        .fold(f64::INFINITY, f64::min);
    sw.points
        .iter()
        .map(|p| {
            let admissible = p.d_rms_m.mean <= best * (1.0 + RMS_TOLERANCE);
            let picked = sw.picked.contains(&p.threshold);
            (
                p.threshold,
                [
                    format!("{:.2}", p.updates.mean),
                    format!("{:.2}", p.updates.std),
                    format!("{:.4}", p.d_rms_m.mean),
                    format!("{:.4}", p.d_rms_m.std),
                    format!("{:.2}", p.score()),
                    String::new(),
                ],
                admissible,
                picked,
            )
        })
        .collect()
}

fn sweep_header(sw: &Sweep) -> String {
    let what = if sw.table.is_monte_carlo() {
        format!("{} runs per threshold, seed {}", sw.runs, sw.seed)
    } else {
        "one run per threshold from the preset's start".to_string()
    };
    format!(
        "Error-rule sweep on {} ({}; preset {})\n\
         rule: among thresholds with AVG d_RMS <= {:.0}% above the best, the three with the lowest AVG Upd x AVG d_RMS",
        sw.table.title(),
        what,
        sw.table.preset(),
        100.0 * RMS_TOLERANCE
    )
}

/// The sweep as readable text.
pub fn sweep_to_text(sw: &Sweep) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}\n", sweep_header(sw));
    let _ = writeln!(
        s,
        "{:>9} {:>10} {:>10} {:>10} {:>10} {:>12}  {:<10} picked",
        "e_V0", "AVG Upd", "STD Upd", "AVG dRMS", "STD dRMS", "Upd x dRMS", "within 10%"
    );
    for (threshold, c, admissible, picked) in sweep_rows(sw) {
        let _ = writeln!(
            s,
            "{:>9} {:>10} {:>10} {:>10} {:>10} {:>12}  {:<10} {}",
            threshold,
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            if admissible { "yes" } else { "no" },
            if picked { "<== picked" } else { "" }
        );
    }
    let picked: Vec<String> = sw.picked.iter().map(|t| t.to_string()).collect();
    let _ = writeln!(s, "\npicked thresholds: {}", picked.join(", "));
    let _ = writeln!(s, "{}", table_against_pick(sw));
    s
}

/// Whether the table runs the thresholds its sweep picks: a sweep on a changed preset or
/// pose distribution shows here that the table's constant must follow.
fn table_against_pick(sw: &Sweep) -> String {
    let runs = sw.table.error_thresholds();
    let list: Vec<String> = runs.iter().map(|t| t.to_string()).collect();
    let verdict = if sw.picked == runs {
        "the sweep's pick"
    } else {
        "NOT the sweep's pick: update its constant in services/experiments/src/tables.rs"
    };
    format!("Table {} runs {}: {verdict}", sw.table.number(), list.join(", "))
}

/// The sweep in Markdown.
pub fn sweep_to_markdown(sw: &Sweep) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}\n", sweep_header(sw).replace('\n', "  \n"));
    let _ = writeln!(
        s,
        "| e_V0 | AVG Upd | STD Upd | AVG d_RMS (m) | STD d_RMS (m) | Upd × d_RMS | within 10 % | picked |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|---:|:---:|:---:|");
    for (threshold, c, admissible, picked) in sweep_rows(sw) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            threshold,
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            if admissible { "yes" } else { "no" },
            if picked { "**yes**" } else { "" }
        );
    }
    let _ = writeln!(s, "\n{}", table_against_pick(sw));
    s
}

/// The sweep as CSV.
pub fn sweep_to_csv(sw: &Sweep) -> String {
    let mut s = String::from(
        "table,threshold,runs,seed,avg_updates,std_updates,avg_d_rms_m,std_d_rms_m,score,admissible,picked\n",
    );
    for (p, (_, _, admissible, picked)) in sw.points.iter().zip(sweep_rows(sw)) {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{}",
            sw.table.number(),
            p.threshold,
            sw.runs,
            sw.seed,
            p.updates.mean,
            p.updates.std,
            p.d_rms_m.mean,
            p.d_rms_m.std,
            p.score(),
            admissible,
            picked
        );
    }
    s
}
