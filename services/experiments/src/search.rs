//! The search of the setups the paper leaves open for its Monte Carlo Tables 1 and 2
//! (`stc montecarlo --table 1 --search`, `--table 2 --search`): every combination of
//!
//! - the start distribution: uniform in distance or over the area of a disc, heading uniform
//!   or facing the target (Table 2: the path's start);
//! - how often the rule is checked: our 1 ms scan refined to 1 µs, or only every 100 ms as a
//!   fixed-step loop would (no refinement);
//! - the plant's integrator and step: exact arcs, Euler at 1 ms, Euler at 100 ms (with the
//!   RMS taken at that step);
//! - the approach law's arrival tolerance (Table 1 only: 1 mm, 1 cm, 10 cm);
//! - V0 (1e-3, 1e-2, 1e-1),
//!
//! with the disc's radius fitted per distribution and integrator so that the continuous row
//! matches the paper's AVG d_RMS (the one row that depends on nothing else), run with the
//! paper's own seven rows (its error-rule thresholds, not ours), and each setup scored
//! against all seven rows at once: the relative error of each of the paper's 22 numbers
//! (AVG and STD of updates where it gives them, AVG and STD of d_RMS), summarised by their
//! root mean square. A setup *fits* when every number is within [`FIT_TOLERANCE`].
//!
//! Rows that do not depend on a dimension (the periodic rows on V0 and the check, the error
//! rule on V0) are run once and shared by the setups that differ only there.
//!
//! Why this file is long: the search over the setups the paper leaves open is one grid with its
//! scoring against all rows of Tables 1 and 2.

use crate::montecarlo::{parallel, ExperimentError, Summary};
use crate::paper::PaperMonteCarloRow;
use crate::poses::{PoseDistribution, Radial};
use crate::tables::TableId;
use serde::{Deserialize, Serialize};
use stc_core::plant::Integrator;
use stc_core::{Pose, RunSpec, Scenario};
use std::collections::BTreeMap;
use std::fmt::Write;

/// A setup fits when each of the paper's numbers is within this relative error.
pub const FIT_TOLERANCE: f64 = 0.15;

/// The paper's error-rule thresholds of Table 1.
pub const PAPER_TABLE_1_THRESHOLDS: [f64; 3] = [0.005, 0.25, 1.0];
/// The paper's error-rule thresholds of Table 2.
pub const PAPER_TABLE_2_THRESHOLDS: [f64; 3] = [0.005, 0.05, 0.25];

/// How often the rule is checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Check {
    /// Scanned every 1 ms and refined to 1 µs (the project's).
    Fine,
    /// Checked every 100 ms only, the update at the first check where the rule holds.
    Every100Ms,
}

/// The plant's integration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Stepping {
    /// Exact arcs, RMS on the 1 ms grid (the project's).
    Exact,
    /// Forward Euler at 1 ms.
    Euler1Ms,
    /// Forward Euler at 100 ms, RMS on the 100 ms grid.
    Euler100Ms,
}

impl Stepping {
    fn step_s(self) -> f64 {
        match self {
            Stepping::Exact | Stepping::Euler1Ms => 0.001,
            Stepping::Euler100Ms => 0.1,
        }
    }
    fn integrator(self) -> Integrator {
        match self {
            Stepping::Exact => Integrator::Exact,
            Stepping::Euler1Ms | Stepping::Euler100Ms => Integrator::Euler,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Stepping::Exact => "exact arcs, 1 ms",
            Stepping::Euler1Ms => "Euler 1 ms",
            Stepping::Euler100Ms => "Euler 100 ms",
        }
    }
}

/// The heading of the starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Heading {
    /// Uniform in `[−π, π)`.
    Uniform,
    /// Facing the target.
    Facing,
    /// On the line to the target, facing it or facing away (as the Fig. 3 start, which has
    /// the target straight behind): the uniform heading snapped to the nearer of the two.
    Aligned,
}

impl Heading {
    fn name(self) -> &'static str {
        match self {
            Heading::Uniform => "uniform",
            Heading::Facing => "facing the target",
            Heading::Aligned => "facing the target or away from it",
        }
    }
}

/// The distribution of the starts (the radius is fitted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Starts {
    /// Uniform in distance (`true`) or over the area.
    pub in_distance: bool,
    /// The heading.
    pub heading: Heading,
}

/// One setup of the search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// The starts.
    pub starts: Starts,
    /// The plant's integration.
    pub stepping: Stepping,
    /// How often the rules are checked.
    pub check: Check,
    /// The arrival tolerance (m).
    pub tolerance_m: f64,
    /// V0 of rule (9).
    pub v0: f64,
    /// The fitted outer radius of the starts (m).
    pub radius_m: f64,
}

impl Setup {
    /// A one-line description.
    pub fn describe(&self, table: TableId) -> String {
        let mut s = format!(
            "starts uniform {} to {:.1} m, heading {}; {}; rule checked {}",
            if self.starts.in_distance {
                "in distance"
            } else {
                "over the area"
            },
            self.radius_m,
            self.starts.heading.name(),
            self.stepping.name(),
            match self.check {
                Check::Fine => "every 1 ms (refined to 1 µs)",
                Check::Every100Ms => "every 100 ms",
            },
        );
        if table == TableId::Reach {
            let _ = write!(s, "; arrival tolerance {} m", self.tolerance_m);
        }
        let _ = write!(s, "; V0 = {}", self.v0);
        s
    }
}

/// A row's figures over the runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowFigures {
    /// Updates.
    pub updates: Summary,
    /// d_RMS (m).
    pub d_rms_m: Summary,
}

/// A scored setup.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// The setup.
    pub setup: Setup,
    /// Our seven rows, in the paper's order.
    pub rows: Vec<RowFigures>,
    /// Root mean square of the relative errors against the paper's numbers.
    pub rms_relative_error: f64,
    /// The largest relative error.
    pub max_relative_error: f64,
}

impl Scored {
    /// True when every number is within [`FIT_TOLERANCE`].
    pub fn fits(&self) -> bool {
        self.max_relative_error <= FIT_TOLERANCE
    }
}

/// The search's result: every setup, best first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    /// Table 1 or 2.
    pub table: TableId,
    /// Runs per row.
    pub runs: u64,
    /// Seed of the starts.
    pub seed: u64,
    /// Every setup, by increasing RMS relative error.
    pub scored: Vec<Scored>,
}

/// The dimensions of a table's search.
pub struct Dimensions {
    /// Start distributions.
    pub starts: Vec<Starts>,
    /// Integrations.
    pub steppings: Vec<Stepping>,
    /// Checks.
    pub checks: Vec<Check>,
    /// Arrival tolerances (m).
    pub tolerances: Vec<f64>,
    /// Levels V0.
    pub v0s: Vec<f64>,
}

impl Dimensions {
    /// The dimensions of the search of `table` (1 or 2).
    pub fn of(table: TableId) -> Self {
        let starts = [false, true]
            .iter()
            .flat_map(|&in_distance| {
                [Heading::Uniform, Heading::Facing, Heading::Aligned]
                    .map(|heading| Starts { in_distance, heading })
            })
            .collect();
        Self {
            starts,
            steppings: vec![Stepping::Exact, Stepping::Euler1Ms, Stepping::Euler100Ms],
            checks: vec![Check::Fine, Check::Every100Ms],
            // The tracking law has no arrival tolerance.
            tolerances: match table {
                TableId::Reach => vec![0.001, 0.01, 0.1],
                _ => vec![0.01],
            },
            v0s: vec![0.001, 0.01, 0.1],
        }
    }

    /// How many setups.
    pub fn setups(&self) -> usize {
        self.starts.len() * self.steppings.len() * self.checks.len() * self.tolerances.len() * self.v0s.len()
    }
}

/// The seven rows' `--trigger` arguments with the paper's thresholds and `v0`.
fn paper_rows(table: TableId, v0: f64) -> Vec<String> {
    let thresholds = match table {
        TableId::Reach => PAPER_TABLE_1_THRESHOLDS,
        _ => PAPER_TABLE_2_THRESHOLDS,
    };
    let mut rows = vec![
        "continuous".to_string(),
        "periodic:0.1".into(),
        "periodic:1".into(),
    ];
    rows.extend(thresholds.iter().map(|t| format!("error:{t}")));
    rows.push(format!("lyapunov:{v0}"));
    rows
}

/// A row to run: everything its runs depend on.
#[derive(Clone, Debug, PartialEq, PartialOrd)]
struct RowKey {
    row: usize,
    starts: Starts,
    stepping: Stepping,
    check: Option<Check>,
    tolerance_m: f64,
    v0: Option<f64>,
    radius_m: f64,
}

impl RowKey {
    fn id(&self) -> String {
        format!("{self:?}")
    }
}

fn compile(
    table: TableId,
    trigger: &str,
    stepping: Stepping,
    check: Check,
    tolerance_m: f64,
) -> Result<RunSpec, ExperimentError> {
    let mut s: Scenario = stc_core::preset(table.preset())?.with_trigger(trigger)?;
    s.integrator = stepping.integrator();
    s.plant_step_s = stepping.step_s();
    s.metric_step_s = stepping.step_s();
    s.controller.arrival_tolerance_m = tolerance_m;
    if check == Check::Every100Ms {
        s.trigger.scan_step_s = 0.1;
        s.trigger.resolution_s = 0.1;
    }
    Ok(s.compile()?)
}

/// The starts' distribution and the target the heading faces.
fn distribution(table: TableId, starts: Starts, radius_m: f64) -> (PoseDistribution, (f64, f64)) {
    let base = table.poses().unwrap_or(crate::tables::TABLE_1_POSES);
    (
        PoseDistribution {
            center: base.center,
            r_min: 0.0,
            r_max: radius_m,
            radial: if starts.in_distance {
                Radial::Distance
            } else {
                Radial::Area
            },
        },
        base.center,
    )
}

/// The start pose of run `i` of a setup's starts, within `radius_m` of the table's centre.
pub fn start(table: TableId, starts: Starts, radius_m: f64, seed: u64, i: u64) -> Pose {
    let (d, (cx, cy)) = distribution(table, starts, radius_m);
    let mut p = d.draw(seed, i);
    let bearing = (cy - p.y).atan2(cx - p.x);
    match starts.heading {
        Heading::Uniform => {}
        Heading::Facing => p.theta = bearing,
        Heading::Aligned => {
            let off = stc_core::kinematics::wrap_angle(p.theta - bearing).abs();
            p.theta = if off <= std::f64::consts::FRAC_PI_2 {
                bearing
            } else {
                stc_core::kinematics::wrap_angle(bearing + std::f64::consts::PI)
            };
        }
    }
    p
}

/// Runs rows, every run of every row through `jobs` threads; results in key order.
fn run_rows(
    table: TableId,
    keys: &[RowKey],
    runs: u64,
    seed: u64,
    jobs: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<RowFigures>, ExperimentError> {
    let specs = keys
        .iter()
        .map(|k| {
            let v0 = k.v0.unwrap_or(0.01);
            let trigger = &paper_rows(table, v0)[k.row];
            compile(
                table,
                trigger,
                k.stepping,
                k.check.unwrap_or(Check::Fine),
                k.tolerance_m,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let n = runs as usize;
    let figures = parallel(jobs, keys.len() * n, |job| {
        let (k, i) = (job / n, job % n);
        let mut spec = specs[k].clone();
        spec.start = start(table, keys[k].starts, keys[k].radius_m, seed, i as u64);
        let r = stc_core::simulate(&spec).map_err(|e| ExperimentError::Run {
            strategy: spec.trigger.rule.label(),
            run: i as u64,
            start: spec.start,
            source: e.into(),
        })?;
        progress();
        Ok((r.updates as f64, r.d_rms_m))
    })?;
    Ok(figures
        .chunks(n)
        .map(|c| RowFigures {
            updates: Summary::of(&c.iter().map(|f| f.0).collect::<Vec<_>>()),
            d_rms_m: Summary::of(&c.iter().map(|f| f.1).collect::<Vec<_>>()),
        })
        .collect())
}

/// Fits the outer radius so that the continuous row's AVG d_RMS is the paper's: bisection
/// on the logarithm of the radius over `[0.1, 10 000]` m, 24 steps, on `runs` runs.
fn fit_radius(
    table: TableId,
    starts: Starts,
    stepping: Stepping,
    target: f64,
    runs: u64,
    seed: u64,
    jobs: Option<usize>,
) -> Result<f64, ExperimentError> {
    let (mut lo, mut hi) = (0.1f64.ln(), 10_000f64.ln());
    for _ in 0..24 {
        let mid = 0.5 * (lo + hi);
        let key = RowKey {
            row: 0,
            starts,
            stepping,
            check: None,
            tolerance_m: 0.01,
            v0: None,
            radius_m: mid.exp(),
        };
        let f = run_rows(table, &[key], runs, seed, jobs, &|| {})?;
        if f[0].d_rms_m.mean < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // Rounded to 0.1 m, so that the setups print as they ran.
    Ok(((0.5 * (lo + hi)).exp() * 10.0).round() / 10.0)
}

/// The relative errors of `ours` against the paper's rows: the d_RMS AVG and STD of every
/// row, the updates' AVG and STD where the paper gives them (and they are not 0).
pub fn relative_errors(ours: &[RowFigures], paper: &[PaperMonteCarloRow; 7]) -> Vec<f64> {
    ours.iter()
        .zip(paper)
        .flat_map(|(o, p)| row_errors(o, p))
        .collect()
}

/// The relative errors of one row.
fn row_errors(o: &RowFigures, p: &PaperMonteCarloRow) -> Vec<f64> {
    let rel = |o: f64, p: f64| (o - p).abs() / p.abs();
    let mut e = vec![
        rel(o.d_rms_m.mean, p.avg_d_rms_m),
        rel(o.d_rms_m.std, p.std_d_rms_m),
    ];
    // The periodic rows' update counts (STD 0) follow from the horizon: not a figure to fit.
    if let Some(a) = p.avg_updates.filter(|_| p.std_updates.is_some_and(|s| s > 0.0)) {
        e.push(rel(o.updates.mean, a));
    }
    if let Some(s) = p.std_updates.filter(|s| *s > 0.0) {
        e.push(rel(o.updates.std, s));
    }
    e
}

/// How many runs [`search`] makes with `runs` runs per row and `fit_runs` per fitting step
/// (at most: rows shared between setups run once).
pub fn search_runs(table: TableId, runs: u64, fit_runs: u64) -> u64 {
    let d = Dimensions::of(table);
    let bases = (d.starts.len() * d.steppings.len()) as u64;
    let periodic = bases * d.tolerances.len() as u64 * 3;
    let error = bases * (d.tolerances.len() * d.checks.len()) as u64 * 3;
    let lyapunov = d.setups() as u64;
    bases * 24 * fit_runs + (periodic + error + lyapunov) * runs
}

/// Runs the search of `table` (1 or 2) over its [`Dimensions`].
pub fn search(
    table: TableId,
    runs: u64,
    fit_runs: u64,
    seed: u64,
    jobs: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<SearchResult, ExperimentError> {
    search_over(
        table,
        &Dimensions::of(table),
        runs,
        fit_runs,
        seed,
        jobs,
        progress,
    )
}

/// Runs the search of `table` over the given dimensions.
pub fn search_over(
    table: TableId,
    d: &Dimensions,
    runs: u64,
    fit_runs: u64,
    seed: u64,
    jobs: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<SearchResult, ExperimentError> {
    let paper = table
        .paper_monte_carlo()
        .ok_or_else(|| ExperimentError::Config("--search applies to Tables 1 and 2".into()))?;
    if runs < 2 || fit_runs < 2 {
        return Err(ExperimentError::Config(
            "the search needs at least 2 runs per row (a standard deviation)".into(),
        ));
    }
    // The radius of each start distribution and integration.
    let mut radius: BTreeMap<(Starts, Stepping), f64> = BTreeMap::new();
    for &starts in &d.starts {
        for &stepping in &d.steppings {
            let r = fit_radius(
                table,
                starts,
                stepping,
                paper[0].avg_d_rms_m,
                fit_runs,
                seed,
                jobs,
            )?;
            for _ in 0..24 * fit_runs {
                progress();
            }
            radius.insert((starts, stepping), r);
        }
    }
    // Every setup and the rows it needs; each distinct row once.
    let mut setups = Vec::new();
    let mut keys: Vec<RowKey> = Vec::new();
    let mut index: BTreeMap<String, usize> = BTreeMap::new();
    let mut setup_rows: Vec<[usize; 7]> = Vec::new();
    for &starts in &d.starts {
        for &stepping in &d.steppings {
            let radius_m = radius[&(starts, stepping)];
            for &check in &d.checks {
                for &tolerance_m in &d.tolerances {
                    for &v0 in &d.v0s {
                        let mut rows = [0; 7];
                        for (row, slot) in rows.iter_mut().enumerate() {
                            let key = RowKey {
                                row,
                                starts,
                                stepping,
                                check: (row >= 3).then_some(check),
                                tolerance_m,
                                v0: (row == 6).then_some(v0),
                                radius_m,
                            };
                            let next = keys.len();
                            *slot = *index.entry(key.id()).or_insert_with(|| {
                                keys.push(key);
                                next
                            });
                        }
                        setups.push(Setup {
                            starts,
                            stepping,
                            check,
                            tolerance_m,
                            v0,
                            radius_m,
                        });
                        setup_rows.push(rows);
                    }
                }
            }
        }
    }
    let figures = run_rows(table, &keys, runs, seed, jobs, progress)?;
    let mut scored: Vec<Scored> = setups
        .into_iter()
        .zip(setup_rows)
        .map(|(setup, rows)| {
            let rows: Vec<RowFigures> = rows.iter().map(|&k| figures[k]).collect();
            let e = relative_errors(&rows, paper);
            let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
            let max = e.iter().cloned().fold(0.0, f64::max);
            Scored {
                setup,
                rows,
                rms_relative_error: rms,
                max_relative_error: max,
            }
        })
        .collect();
    scored.sort_by(|a, b| a.rms_relative_error.total_cmp(&b.rms_relative_error));
    Ok(SearchResult {
        table,
        runs,
        seed,
        scored,
    })
}

/// The search as Markdown: the best setup's rows beside the paper's, then the best setups,
/// then the best of each value of each dimension.
pub fn search_to_markdown(r: &SearchResult) -> String {
    let mut s = String::new();
    let paper = r
        .table
        .paper_monte_carlo()
        .unwrap_or(&crate::paper::PAPER_TABLE_1);
    let fitting = r.scored.iter().filter(|x| x.fits()).count();
    let _ = writeln!(
        s,
        "{} setup search: {} setups, {} runs per row, seed {}; score = RMS of the relative errors of the paper's 22 numbers; a setup fits when every number is within {:.0} %: {} of {} fit\n",
        r.table.title(),
        r.scored.len(),
        r.runs,
        r.seed,
        100.0 * FIT_TOLERANCE,
        fitting,
        r.scored.len()
    );
    if let Some(best) = r.scored.first() {
        let _ = writeln!(
            s,
            "Best setup: {} (RMS relative error {:.2}, largest {:.2})\n",
            best.setup.describe(r.table),
            best.rms_relative_error,
            best.max_relative_error
        );
        let _ = writeln!(
            s,
            "| row (paper's thresholds) | AVG Upd | STD Upd | AVG d_RMS (m) | STD d_RMS (m) | paper AVG Upd | paper STD Upd | paper AVG d_RMS (m) | paper STD d_RMS (m) |"
        );
        let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        let o = |v: Option<f64>| v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into());
        for (row, p) in best.rows.iter().zip(paper) {
            let _ = writeln!(
                s,
                "| {} | {:.2} | {:.2} | {:.3} | {:.3} | {} | {} | {:.2} | {:.2} |",
                p.label,
                row.updates.mean,
                row.updates.std,
                row.d_rms_m.mean,
                row.d_rms_m.std,
                o(p.avg_updates),
                o(p.std_updates),
                p.avg_d_rms_m,
                p.std_d_rms_m
            );
        }
    }
    let _ = writeln!(s, "\nThe ten best setups:\n");
    let _ = writeln!(
        s,
        "| rank | setup | RMS rel. error | largest | STC (9) AVG Upd | STC (9) AVG d_RMS (m) | STC (12) 0.005 AVG Upd |"
    );
    let _ = writeln!(s, "|---:|---|---:|---:|---:|---:|---:|");
    for (i, x) in r.scored.iter().take(10).enumerate() {
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            i + 1,
            x.setup.describe(r.table),
            x.rms_relative_error,
            x.max_relative_error,
            x.rows[6].updates.mean,
            x.rows[6].d_rms_m.mean,
            x.rows[3].updates.mean
        );
    }
    // The closest any setup comes to the STC (9) row alone.
    let stc9 = |x: &Scored| {
        let e = row_errors(&x.rows[6], &paper[6]);
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    };
    if let Some(x) = r.scored.iter().min_by(|a, b| stc9(a).total_cmp(&stc9(b))) {
        let _ = writeln!(
            s,
            "\nClosest to the paper's STC (9) row alone ({} updates, {} m; RMS relative error of its 4 numbers {:.2}): {} — {:.2} ± {:.2} updates, {:.2} ± {:.2} m\n",
            paper[6].avg_updates.unwrap_or(0.0),
            paper[6].avg_d_rms_m,
            stc9(x),
            x.setup.describe(r.table),
            x.rows[6].updates.mean,
            x.rows[6].updates.std,
            x.rows[6].d_rms_m.mean,
            x.rows[6].d_rms_m.std
        );
    }
    s
}

/// The search as CSV: one line per setup.
pub fn search_to_csv(r: &SearchResult) -> String {
    let mut s = String::from(
        "rank,radial,heading,stepping,check,tolerance_m,v0,radius_m,rms_relative_error,max_relative_error,fits",
    );
    for name in [
        "continuous",
        "periodic_0.1",
        "periodic_1",
        "error_1",
        "error_2",
        "error_3",
        "lyapunov",
    ] {
        let _ = write!(
            s,
            ",{name}_avg_upd,{name}_std_upd,{name}_avg_d_rms_m,{name}_std_d_rms_m"
        );
    }
    s.push('\n');
    for (i, x) in r.scored.iter().enumerate() {
        let st = x.setup;
        let _ = write!(
            s,
            "{},{},{},{:?},{:?},{},{},{},{:.4},{:.4},{}",
            i + 1,
            if st.starts.in_distance { "distance" } else { "area" },
            format!("{:?}", st.starts.heading).to_lowercase(),
            st.stepping,
            st.check,
            st.tolerance_m,
            st.v0,
            st.radius_m,
            x.rms_relative_error,
            x.max_relative_error,
            x.fits()
        );
        for row in &x.rows {
            let _ = write!(
                s,
                ",{:.4},{:.4},{:.4},{:.4}",
                row.updates.mean, row.updates.std, row.d_rms_m.mean, row.d_rms_m.std
            );
        }
        s.push('\n');
    }
    s
}
