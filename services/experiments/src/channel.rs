//! The channel table: the realistic P3-DX over a delayed, lossy link
//! (`scenarios/p3dx-lossy-channel.toml`), at 0, 1, 5 and 20 % independent loss each way,
//! with and without delay compensation, for periodic updating, the error rule, rule (9) and
//! the rules built on it, each over many seeded runs; and the analyses of why rule (9) loses
//! the path there: the realism-term ablation and the point where prediction and motion part.
//!
//! Every run goes through [`stc_core::simulate`] in process (which runs `[channel]`
//! scenarios with the same code as the services), in parallel with rayon; results are
//! gathered in run order, so the table does not depend on the number of threads.
//!
//! Why this file is long: the channel table, its rule sweep, ablation and lost-run analysis
//! share one cell/run definition and one seeded run list; splitting them would split that
//! definition.

use crate::montecarlo::{parallel, ExperimentError};
use serde::{Deserialize, Serialize};
use stc_core::channel::Loss;
use stc_core::prediction::{ModelName, PredictionConfig};
use stc_core::{Rule, RunReport, RunSpec, Scenario};
use std::fmt::Write;

/// The base scenario of the table: `scenarios/p3dx-lossy-channel.toml`.
pub const CHANNEL_SCENARIO: &str = include_str!("../../../scenarios/p3dx-lossy-channel.toml");

/// The loss rates of the table (each way).
pub const LOSSES: [f64; 4] = [0.0, 0.01, 0.05, 0.2];

/// A run has lost the path when its tracking d_RMS exceeds this (m): runs that keep the
/// path track at 0.3–0.7 m (the odometry drift, which no rule sees), runs that lost it at
/// 2–8 m.
pub const LOST_PATH_M: f64 = 1.0;

/// The model the remote centre predicts with, as the table names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// The paper's ideal unicycle (no `[prediction]` section).
    Unicycle,
    /// `[prediction] model = "p3dx"`: the robot's limits and servo, commands saturated.
    P3dx,
}

/// One row of the table: a rule (as `--trigger` takes it) and the centre's model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelStrategy {
    /// The rule.
    pub rule: Rule,
    /// The model.
    pub model: Model,
}

impl ChannelStrategy {
    /// The rule's `--trigger` argument.
    pub fn trigger(&self) -> String {
        self.rule.argument()
    }

    /// The row label: the rule's label, and `+ p3dx model` with the P3-DX model.
    pub fn label(&self) -> String {
        match self.model {
            Model::Unicycle => self.rule.label(),
            Model::P3dx => format!("{} + p3dx model", self.rule.label()),
        }
    }

    /// `lyapunov`, `error` or `periodic`.
    pub fn family(&self) -> &'static str {
        self.rule.family()
    }
}

fn rule(arg: &str) -> Rule {
    // The table's own rows: arguments known to parse.
    base_scenario()
        .and_then(|s| s.with_trigger(arg))
        .and_then(|s| s.rule())
        .unwrap_or(Rule::Continuous)
}

/// The rows of the table: periodic 100 ms, the error rule at 0.5 and rule (9) as the
/// earlier table had them (the paper's unicycle model), then the error rule and rule (9)
/// with the P3-DX model, and each new rule with the P3-DX model at the parameters
/// [`CHANNEL_RULE_GRID`] picked (see `EXPERIMENTS.md`).
pub fn channel_strategies() -> Vec<ChannelStrategy> {
    let row = |arg: &str, model| ChannelStrategy {
        rule: rule(arg),
        model,
    };
    vec![
        row("periodic:0.1", Model::Unicycle),
        row("error:0.5", Model::Unicycle),
        row("lyapunov:0.01", Model::Unicycle),
        row("error:0.5", Model::P3dx),
        row("lyapunov:0.01", Model::P3dx),
        row(CHOSEN_DECAY, Model::P3dx),
        row(CHOSEN_ISS, Model::P3dx),
        row(CHOSEN_ISS_LOW_D, Model::P3dx),
        row(CHOSEN_LEVEL, Model::P3dx),
    ]
}

/// The decay rule's row, picked by `stc montecarlo --table channel --sweep-rules`.
pub const CHOSEN_DECAY: &str = "decay:0.5:0.01";
/// The ISS rule's row, picked by the same sweep.
pub const CHOSEN_ISS: &str = "iss:0.8:0.03:0.01";
/// A second ISS row from the same sweep: among all its rows with no lost run, the lowest
/// median tracking d_RMS (0.416 m against the error rule's 0.452 m, for 94 accesses against
/// 90 for [`CHOSEN_ISS`]): the compensated cells are where the d_RMS target is tight.
pub const CHOSEN_ISS_LOW_D: &str = "iss:0.9:0.03:0.01";
/// The level rule's row, picked by the same sweep.
pub const CHOSEN_LEVEL: &str = "level:4:0.01";

/// The grid of `--sweep-rules`: rule (9) and the three new rules with the P3-DX model.
pub const CHANNEL_RULE_GRID: [&str; 23] = [
    "lyapunov:0.01",
    "lyapunov:0.05",
    "decay:0.2:0.01",
    "decay:0.5:0.01",
    "decay:0.8:0.01",
    "decay:0.5:0.05",
    "iss:0.5:0:0.01",
    "iss:0.8:0:0.01",
    "iss:0.5:0.003:0.01",
    "iss:0.8:0.003:0.01",
    "iss:0.5:0.01:0.01",
    "iss:0.8:0.01:0.01",
    "iss:0.5:0.03:0.01",
    "iss:0.8:0.03:0.01",
    "iss:0.8:0.01:0.05",
    "iss:0.9:0.01:0.01",
    "iss:0.9:0.03:0.01",
    "iss:0.8:0.05:0.01",
    "iss:0.9:0.05:0.01",
    "level:1.5:0.01",
    "level:2:0.01",
    "level:4:0.01",
    "level:2:0.05",
];

/// One cell of the table: a loss rate (each way) and delay compensation on or off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Independent loss probability of each direction.
    pub loss: f64,
    /// Delay compensation.
    pub compensation: bool,
}

/// The table's eight cells, in order.
pub fn cells() -> Vec<Cell> {
    LOSSES
        .iter()
        .flat_map(|&loss| [true, false].map(|compensation| Cell { loss, compensation }))
        .collect()
}

/// Which realism term of the plant is switched off (the ablation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Term {
    /// Nothing: the plant as in the table.
    None,
    /// The velocity limits (1.2 m/s, 300 °/s).
    VelocityLimits,
    /// The acceleration limits (0.3 m/s², 100 °/s²).
    AccelerationLimits,
    /// The first-order servo (τ = 0.1 s).
    Servo,
    /// The odometry's random walk.
    OdometryNoise,
    /// The odometry's scale error and heading drift.
    OdometryDrift,
    /// The bounded velocity disturbance.
    Disturbance,
}

impl Term {
    /// All terms, `None` first.
    pub const ALL: [Term; 7] = [
        Term::None,
        Term::VelocityLimits,
        Term::AccelerationLimits,
        Term::Servo,
        Term::OdometryNoise,
        Term::OdometryDrift,
        Term::Disturbance,
    ];

    /// A readable name.
    pub fn name(self) -> &'static str {
        match self {
            Term::None => "none (all terms on)",
            Term::VelocityLimits => "velocity limits",
            Term::AccelerationLimits => "acceleration limits",
            Term::Servo => "servo lag",
            Term::OdometryNoise => "odometry noise",
            Term::OdometryDrift => "odometry drift",
            Term::Disturbance => "disturbance",
        }
    }

    /// Switches the term off in a compiled run (a limit is "off" at 1000 times its value).
    pub fn switch_off(self, spec: &mut RunSpec) {
        let Some(r) = spec.realism.as_mut() else { return };
        match self {
            Term::None => {}
            Term::VelocityLimits => {
                if let Some(l) = r.limits.as_mut() {
                    l.v_max *= 1000.0;
                    l.w_max *= 1000.0;
                }
            }
            Term::AccelerationLimits => {
                if let Some(l) = r.limits.as_mut() {
                    l.a_max *= 1000.0;
                    l.alpha_max *= 1000.0;
                }
            }
            Term::Servo => r.servo_time_constant_s = None,
            Term::OdometryNoise => {
                if let Some(o) = r.odometry.as_mut() {
                    o.position_sigma = 0.0;
                    o.heading_sigma = 0.0;
                }
            }
            Term::OdometryDrift => {
                if let Some(o) = r.odometry.as_mut() {
                    o.scale_error = 0.0;
                    o.heading_drift = 0.0;
                }
            }
            Term::Disturbance => r.disturbance = None,
        }
    }
}

/// How many runs from which seed, on how many threads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelConfig {
    /// Runs per cell and row (≥ 1).
    pub runs: u64,
    /// Run `i` (from 0) has channel seed `seed + i` and plant seed `1000 + seed + i`.
    pub seed: u64,
    /// Worker threads; `None` uses rayon's global pool.
    pub jobs: Option<usize>,
}

impl ChannelConfig {
    fn validate(&self) -> Result<(), ExperimentError> {
        if self.runs == 0 {
            return Err(ExperimentError::Config("--runs must be at least 1".into()));
        }
        if self.jobs == Some(0) {
            return Err(ExperimentError::Config("--jobs must be at least 1".into()));
        }
        if self.seed.checked_add(1000 + self.runs).is_none() {
            return Err(ExperimentError::Config(format!(
                "--seed {} is too large for {} runs",
                self.seed, self.runs
            )));
        }
        Ok(())
    }
}

fn base_scenario() -> Result<Scenario, stc_core::ScenarioError> {
    Scenario::from_toml(CHANNEL_SCENARIO)
}

/// The compiled run `run` of a row in a cell.
pub fn run_spec(
    cell: Cell,
    strategy: &ChannelStrategy,
    seed: u64,
    run: u64,
) -> Result<RunSpec, ExperimentError> {
    let mut s = base_scenario()?;
    let channel = s
        .channel
        .as_mut()
        .ok_or_else(|| ExperimentError::Config("the channel scenario has no [channel] section".into()))?;
    channel.compensate_delay = cell.compensation;
    channel.uplink.loss = Loss::Independent { p: cell.loss };
    channel.downlink.loss = Loss::Independent { p: cell.loss };
    channel.seed = seed + run;
    if let Some(p) = s.plant.as_mut() {
        p.seed = 1000 + seed + run;
    }
    s.prediction = match strategy.model {
        Model::Unicycle => None,
        Model::P3dx => Some(PredictionConfig {
            model: ModelName::P3dx,
            ..Default::default()
        }),
    };
    s.trigger.set_rule(strategy.rule);
    let spec = s.compile()?;
    if spec.trigger.rule != strategy.rule {
        return Err(ExperimentError::Config(format!(
            "rule {} did not survive the scenario",
            strategy.label()
        )));
    }
    Ok(spec)
}

/// The figures of one run the table uses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelRun {
    /// Updates.
    pub updates: u64,
    /// Channel accesses (every transmission, retransmissions and duplicates included).
    pub accesses: u64,
    /// Retransmissions.
    pub retransmissions: u64,
    /// Tracking d_RMS on the true pose (m); 0 if the run never tracked.
    pub d_rms_tracking_m: f64,
    /// Switch time (s), if any.
    pub switch_time_s: Option<f64>,
    /// Smallest inter-update time (s), if more than one update.
    pub min_interval_s: Option<f64>,
}

impl ChannelRun {
    fn of(r: &RunReport) -> Self {
        let ch = r.channel.unwrap_or_default();
        Self {
            updates: r.updates,
            accesses: ch.accesses(),
            retransmissions: ch.retransmissions,
            d_rms_tracking_m: r.phases.tracking.d_rms_m.unwrap_or(0.0),
            switch_time_s: r.switch_time_s,
            min_interval_s: r.inter_update_s.map(|s| s.min_s),
        }
    }

    /// True when the run lost the path.
    pub fn lost(&self) -> bool {
        self.d_rms_tracking_m > LOST_PATH_M
    }
}

/// The median (the mean of the two middle values for an even count); NaN-free input.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => 0.0,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// One row of one cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelRow {
    /// The cell.
    pub cell: Cell,
    /// The row.
    pub strategy: ChannelStrategy,
    /// Every run, in run order.
    pub runs: Vec<ChannelRun>,
}

impl ChannelRow {
    fn med(&self, f: impl Fn(&ChannelRun) -> f64) -> f64 {
        median(&self.runs.iter().map(f).collect::<Vec<_>>())
    }
    /// Median updates.
    pub fn updates_median(&self) -> f64 {
        self.med(|r| r.updates as f64)
    }
    /// Median accesses.
    pub fn accesses_median(&self) -> f64 {
        self.med(|r| r.accesses as f64)
    }
    /// Median retransmissions.
    pub fn retransmissions_median(&self) -> f64 {
        self.med(|r| r.retransmissions as f64)
    }
    /// Median tracking d_RMS (m).
    pub fn d_rms_tracking_median_m(&self) -> f64 {
        self.med(|r| r.d_rms_tracking_m)
    }
    /// Median switch time (s) over the runs that switched.
    pub fn switch_median_s(&self) -> Option<f64> {
        let v: Vec<f64> = self.runs.iter().filter_map(|r| r.switch_time_s).collect();
        (!v.is_empty()).then(|| median(&v))
    }
    /// Smallest inter-update time over all runs (s): the Zeno check.
    pub fn min_interval_s(&self) -> Option<f64> {
        self.runs
            .iter()
            .filter_map(|r| r.min_interval_s)
            .min_by(f64::total_cmp)
    }
    /// Runs that lost the path.
    pub fn lost_runs(&self) -> u64 {
        self.runs.iter().filter(|r| r.lost()).count() as u64
    }
}

/// The whole table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelTable {
    /// Runs per row.
    pub runs: u64,
    /// The first seed.
    pub seed: u64,
    /// Cell by cell, row by row.
    pub rows: Vec<ChannelRow>,
}

/// Runs `strategies` in `cells` with the plant terms `term` off, `cfg.runs` runs each.
pub fn run_grid(
    cells: &[Cell],
    strategies: &[ChannelStrategy],
    term: Term,
    cfg: &ChannelConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<ChannelRow>, ExperimentError> {
    cfg.validate()?;
    let runs = cfg.runs as usize;
    let per_cell = strategies.len() * runs;
    let results = parallel(cfg.jobs, cells.len() * per_cell, |job| {
        let (c, rest) = (job / per_cell, job % per_cell);
        let (k, i) = (rest / runs, rest % runs);
        let mut spec = run_spec(cells[c], &strategies[k], cfg.seed, i as u64)?;
        term.switch_off(&mut spec);
        let report = stc_core::simulate(&spec).map_err(|e| ExperimentError::Run {
            strategy: strategies[k].label(),
            run: i as u64,
            start: spec.start,
            source: e.into(),
        })?;
        progress();
        Ok(ChannelRun::of(&report))
    })?;
    let mut rows = Vec::new();
    for (c, cell_runs) in results.chunks(per_cell).enumerate() {
        for (k, runs) in cell_runs.chunks(runs).enumerate() {
            rows.push(ChannelRow {
                cell: cells[c],
                strategy: strategies[k].clone(),
                runs: runs.to_vec(),
            });
        }
    }
    Ok(rows)
}

/// How many runs [`channel_table`] makes.
pub fn channel_table_runs(runs: u64) -> u64 {
    runs * (cells().len() * channel_strategies().len()) as u64
}

/// The channel table: every row of [`channel_strategies`] in every cell.
pub fn channel_table(
    cfg: &ChannelConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<ChannelTable, ExperimentError> {
    let rows = run_grid(&cells(), &channel_strategies(), Term::None, cfg, progress)?;
    Ok(ChannelTable {
        runs: cfg.runs,
        seed: cfg.seed,
        rows,
    })
}

/// The CSV of the table: `loss, compensation, trigger, family, runs, updates_median,
/// accesses_median, d_rms_tracking_median_m, lost_runs`; `trigger` is the row label (the
/// rule, and the model when it is the P3-DX's).
pub fn channel_to_csv(t: &ChannelTable) -> String {
    let mut s = String::from(
        "loss,compensation,trigger,family,runs,updates_median,accesses_median,d_rms_tracking_median_m,lost_runs\n",
    );
    for r in &t.rows {
        let _ = writeln!(
            s,
            "{},{},\"{}\",{},{},{},{},{:.4},{}",
            r.cell.loss,
            if r.cell.compensation { "yes" } else { "no" },
            r.strategy.label(),
            r.strategy.family(),
            r.runs.len(),
            r.updates_median(),
            r.accesses_median(),
            r.d_rms_tracking_median_m(),
            r.lost_runs()
        );
    }
    s
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "-".into())
}

/// The three targets for a Lyapunov-family row `b` against the error row `e` of
/// its cell: no lost run, a median tracking d_RMS no worse, fewer median accesses.
pub fn targets(b: &ChannelRow, e: &ChannelRow) -> [bool; 3] {
    [
        b.lost_runs() == 0,
        b.d_rms_tracking_median_m() <= e.d_rms_tracking_median_m(),
        b.accesses_median() < e.accesses_median(),
    ]
}

/// The error rule at 0.5 on the unicycle model in `cell` (the earlier table's reference).
fn error_row(t: &ChannelTable, cell: Cell) -> Option<&ChannelRow> {
    t.rows
        .iter()
        .find(|r| r.cell == cell && r.strategy.family() == "error" && r.strategy.model == Model::Unicycle)
}

/// For each cell, the best row of the Lyapunov family against the error rule at 0.5 on the
/// unicycle model, with the three targets: most targets met, then fewest lost runs,
/// then fewest median accesses.
pub fn best_per_cell(t: &ChannelTable) -> Vec<(Cell, &ChannelRow, &ChannelRow)> {
    let mut out = Vec::new();
    for cell in cells() {
        let Some(e) = error_row(t, cell) else { continue };
        let key = |r: &ChannelRow| {
            let met = targets(r, e).iter().filter(|m| **m).count();
            (std::cmp::Reverse(met), r.lost_runs(), r.accesses_median())
        };
        let best = t
            .rows
            .iter()
            .filter(|r| r.cell == cell && r.strategy.family() == "lyapunov")
            .min_by(|a, b| key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal));
        if let Some(b) = best {
            out.push((cell, b, e));
        }
    }
    out
}

/// For each Lyapunov-family row of the table (in row order), the cells where it meets all
/// three targets.
pub fn cells_meeting_targets(t: &ChannelTable) -> Vec<(&ChannelStrategy, Vec<Cell>)> {
    let mut out: Vec<(&ChannelStrategy, Vec<Cell>)> = Vec::new();
    for r in t.rows.iter().filter(|r| r.strategy.family() == "lyapunov") {
        let met = error_row(t, r.cell).is_some_and(|e| targets(r, e).iter().all(|m| *m));
        let i = match out.iter().position(|(s, _)| **s == r.strategy) {
            Some(i) => i,
            None => {
                out.push((&r.strategy, Vec::new()));
                out.len() - 1
            }
        };
        if met {
            out[i].1.push(r.cell);
        }
    }
    out
}

fn cell_name(c: Cell) -> (String, &'static str) {
    (
        format!("{}%", c.loss * 100.0),
        if c.compensation { "yes" } else { "no" },
    )
}

/// The table in Markdown: every row with its medians, lost runs and smallest inter-update
/// time, then the best Lyapunov-family row per cell against the error rule.
pub fn channel_to_markdown(t: &ChannelTable) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} runs per cell (channel seeds {}..{}, plant seeds {}..{}); medians; a run lost the path when its tracking d_RMS exceeds {LOST_PATH_M} m\n",
        t.runs,
        t.seed,
        t.seed + t.runs - 1,
        1000 + t.seed,
        1000 + t.seed + t.runs - 1
    );
    let _ = writeln!(
        s,
        "| loss | compensation | rule | family | updates | accesses | retransmissions | d_RMS tracking (m) | lost the path | switch (s) | min inter-update (s) |"
    );
    let _ = writeln!(s, "|---:|:---:|---|---|---:|---:|---:|---:|---:|---:|---:|");
    for r in &t.rows {
        let (loss, comp) = cell_name(r.cell);
        let _ = writeln!(
            s,
            "| {loss} | {comp} | {} | {} | {:.0} | {:.0} | {:.0} | {:.3} | {}/{} | {} | {} |",
            r.strategy.label(),
            r.strategy.family(),
            r.updates_median(),
            r.accesses_median(),
            r.retransmissions_median(),
            r.d_rms_tracking_median_m(),
            r.lost_runs(),
            r.runs.len(),
            opt(r.switch_median_s(), 2),
            opt(r.min_interval_s(), 4),
        );
    }
    let _ = writeln!(
        s,
        "\nBest Lyapunov-family row per cell (most targets met, then fewest lost runs, then fewest accesses) against the error rule at e_V0 = 0.5 (unicycle model):\n"
    );
    let _ = writeln!(
        s,
        "| loss | compensation | best Lyapunov-family rule | lost | error rule lost | d_RMS tracking (m) | error rule d_RMS (m) | accesses | error rule accesses | 0 lost | d_RMS no worse | fewer accesses |"
    );
    let _ = writeln!(
        s,
        "|---:|:---:|---|---:|---:|---:|---:|---:|---:|:---:|:---:|:---:|"
    );
    let yes = |b: bool| if b { "yes" } else { "**no**" };
    for (cell, b, e) in best_per_cell(t) {
        let (loss, comp) = cell_name(cell);
        let _ = writeln!(
            s,
            "| {loss} | {comp} | {} | {}/{} | {}/{} | {:.3} | {:.3} | {:.0} | {:.0} | {} | {} | {} |",
            b.strategy.label(),
            b.lost_runs(),
            b.runs.len(),
            e.lost_runs(),
            e.runs.len(),
            b.d_rms_tracking_median_m(),
            e.d_rms_tracking_median_m(),
            b.accesses_median(),
            e.accesses_median(),
            yes(targets(b, e)[0]),
            yes(targets(b, e)[1]),
            yes(targets(b, e)[2]),
        );
    }
    let _ = writeln!(
        s,
        "\nCells (of {}) where each Lyapunov-family row meets all three targets:\n",
        cells().len()
    );
    let _ = writeln!(s, "| rule | cells | which |");
    let _ = writeln!(s, "|---|---:|---|");
    for (strategy, met) in cells_meeting_targets(t) {
        let which: Vec<String> = met
            .iter()
            .map(|c| {
                let (loss, comp) = cell_name(*c);
                format!("{loss} {comp}")
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            strategy.label(),
            met.len(),
            which.join(", ")
        );
    }
    s
}

/// The readable text of the table (the Markdown tables, for the terminal).
pub fn channel_to_text(t: &ChannelTable) -> String {
    channel_to_markdown(t)
}

/// The rule sweep (`--sweep-rules`): every rule of [`CHANNEL_RULE_GRID`] with the P3-DX
/// model, plus the error rule at 0.5 on the unicycle model for reference, in one cell.
pub fn rule_sweep(
    cell: Cell,
    cfg: &ChannelConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<ChannelRow>, ExperimentError> {
    let mut strategies = vec![ChannelStrategy {
        rule: rule("error:0.5"),
        model: Model::Unicycle,
    }];
    strategies.extend(CHANNEL_RULE_GRID.iter().map(|a| ChannelStrategy {
        rule: rule(a),
        model: Model::P3dx,
    }));
    run_grid(&[cell], &strategies, Term::None, cfg, progress)
}

/// How many runs [`rule_sweep`] makes.
pub fn rule_sweep_runs(runs: u64) -> u64 {
    runs * (CHANNEL_RULE_GRID.len() as u64 + 1)
}

/// The rule's kind, from its `--trigger` argument: `lyapunov`, `decay`, `iss`, `level`, …
fn kind(r: &ChannelRow) -> String {
    r.strategy
        .trigger()
        .split(':')
        .next()
        .unwrap_or_default()
        .to_string()
}

/// The sweep's pick for each kind of Lyapunov-family rule: among its rows with no lost run
/// and a median tracking d_RMS no worse than the error rule's (the sweep's first row), the
/// one with the fewest median accesses; if none qualifies, the one with the fewest lost runs,
/// then the fewest accesses. Returns indices into `rows`.
pub fn rule_sweep_picks(rows: &[ChannelRow]) -> Vec<usize> {
    let Some(error) = rows.first() else {
        return Vec::new();
    };
    let mut kinds: Vec<String> = rows[1..].iter().map(kind).collect();
    kinds.dedup();
    kinds
        .iter()
        .filter_map(|k| {
            let of_kind = || (1..rows.len()).filter(|&i| kind(&rows[i]) == *k);
            let ok = |i: &usize| {
                rows[*i].lost_runs() == 0
                    && rows[*i].d_rms_tracking_median_m() <= error.d_rms_tracking_median_m()
            };
            let key = |i: &usize| (rows[*i].lost_runs(), rows[*i].accesses_median());
            let by = |a: &usize, b: &usize| key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal);
            of_kind().filter(ok).min_by(by).or_else(|| of_kind().min_by(by))
        })
        .collect()
}

/// The rule sweep as Markdown.
pub fn rule_sweep_to_markdown(rows: &[ChannelRow], cfg: &ChannelConfig) -> String {
    let mut s = String::new();
    if let Some(r) = rows.first() {
        let (loss, comp) = cell_name(r.cell);
        let _ = writeln!(
            s,
            "Rule sweep: loss {loss}, compensation {comp}, {} runs (channel seeds {}..{}); medians\n",
            cfg.runs,
            cfg.seed,
            cfg.seed + cfg.runs - 1
        );
    }
    let _ = writeln!(
        s,
        "| rule | lost the path | updates | accesses | d_RMS tracking (m) | min inter-update (s) | picked |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|:---:|");
    let picks = rule_sweep_picks(rows);
    for (i, r) in rows.iter().enumerate() {
        let _ = writeln!(
            s,
            "| {} | {}/{} | {:.0} | {:.0} | {:.3} | {} | {} |",
            r.strategy.label(),
            r.lost_runs(),
            r.runs.len(),
            r.updates_median(),
            r.accesses_median(),
            r.d_rms_tracking_median_m(),
            opt(r.min_interval_s(), 4),
            if picks.contains(&i) { "**yes**" } else { "" }
        );
    }
    let _ = writeln!(
        s,
        "\nPicked, per kind of rule: among its rows with no lost run and a median tracking d_RMS no worse than the error rule's, the fewest median accesses (else the fewest lost runs, then accesses)."
    );
    s
}

/// The ablation: rule (9) on the unicycle model, the error rule, and rule (9) and the ISS
/// rule on the P3-DX model, at 0 % loss with compensation, with each realism term off in
/// turn: the share of runs that lose the path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ablation {
    /// Runs per row.
    pub runs: u64,
    /// The first seed.
    pub seed: u64,
    /// `(term switched off, rows)`.
    pub terms: Vec<(Term, Vec<ChannelRow>)>,
}

/// The rows of the ablation.
pub fn ablation_strategies() -> Vec<ChannelStrategy> {
    vec![
        ChannelStrategy {
            rule: rule("lyapunov:0.01"),
            model: Model::Unicycle,
        },
        ChannelStrategy {
            rule: rule("error:0.5"),
            model: Model::Unicycle,
        },
        ChannelStrategy {
            rule: rule("lyapunov:0.01"),
            model: Model::P3dx,
        },
        ChannelStrategy {
            rule: rule(CHOSEN_ISS),
            model: Model::P3dx,
        },
    ]
}

/// How many runs [`ablation`] makes.
pub fn ablation_runs(runs: u64) -> u64 {
    runs * (Term::ALL.len() * ablation_strategies().len()) as u64
}

/// Runs the ablation.
pub fn ablation(cfg: &ChannelConfig, progress: &(dyn Fn() + Sync)) -> Result<Ablation, ExperimentError> {
    let cell = Cell {
        loss: 0.0,
        compensation: true,
    };
    let strategies = ablation_strategies();
    let terms = Term::ALL
        .iter()
        .map(|&term| Ok((term, run_grid(&[cell], &strategies, term, cfg, progress)?)))
        .collect::<Result<Vec<_>, ExperimentError>>()?;
    Ok(Ablation {
        runs: cfg.runs,
        seed: cfg.seed,
        terms,
    })
}

/// The ablation as Markdown: share of lost runs per row with each term off.
pub fn ablation_to_markdown(a: &Ablation) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Ablation: loss 0 %, compensation on, {} runs per row (channel seeds {}..{}, plant seeds {}..{}); share of runs that lost the path (tracking d_RMS > {LOST_PATH_M} m), median updates in brackets\n",
        a.runs,
        a.seed,
        a.seed + a.runs - 1,
        1000 + a.seed,
        1000 + a.seed + a.runs - 1
    );
    let strategies = ablation_strategies();
    let _ = write!(s, "| term switched off |");
    for st in &strategies {
        let _ = write!(s, " {} |", st.label());
    }
    let _ = write!(s, "\n|---|");
    for _ in &strategies {
        let _ = write!(s, "---:|");
    }
    s.push('\n');
    for (term, rows) in &a.terms {
        let _ = write!(s, "| {} |", term.name());
        for r in rows {
            let _ = write!(
                s,
                " {:.0} % ({:.0}) |",
                100.0 * r.lost_runs() as f64 / r.runs.len().max(1) as f64,
                r.updates_median()
            );
        }
        s.push('\n');
    }
    s
}

/// The ablation as CSV: `term, trigger, family, runs, lost_runs, updates_median`.
pub fn ablation_to_csv(a: &Ablation) -> String {
    let mut s = String::from("term,trigger,family,runs,lost_runs,updates_median\n");
    for (term, rows) in &a.terms {
        for r in rows {
            let _ = writeln!(
                s,
                "{},\"{}\",{},{},{},{}",
                term.name(),
                r.strategy.label(),
                r.strategy.family(),
                r.runs.len(),
                r.lost_runs(),
                r.updates_median()
            );
        }
    }
    s
}

/// Where a run that lost the path parted from its prediction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LostRun {
    /// The run (from 0).
    pub run: u64,
    /// Its tracking d_RMS (m).
    pub d_rms_tracking_m: f64,
    /// Updates in the run.
    pub updates: u64,
    /// Approach updates.
    pub approach_updates: u64,
    /// The first interval whose predicted end pose is more than [`PARTING_M`] from the pose
    /// measured at its end, or `None`.
    pub parting: Option<Parting>,
    /// The first such interval while tracking.
    pub tracking_parting: Option<Parting>,
    /// The robot's true speed when the supervisor switched to tracking (m/s).
    pub switch_speed: Option<f64>,
    /// The terms with which, switched off alone, the same run keeps the path.
    pub saved_by: Vec<Term>,
}

/// The interval where prediction and motion part.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parting {
    /// Its update instant (s).
    pub t_k_s: f64,
    /// The next update instant (s).
    pub t_next_s: f64,
    /// The phase of the update.
    pub tracking: bool,
    /// The commanded linear speed (m/s).
    pub commanded_v: f64,
    /// The robot's true mean speed over the interval (m/s).
    pub actual_v: f64,
    /// The distance between predicted and measured pose at `t_{k+1}` (m).
    pub gap_m: f64,
    /// V predicted at `t_{k+1}` and V at the next update.
    pub v_predicted: f64,
    /// V measured at the next update.
    pub v_measured: f64,
}

/// A prediction that ends this far from the measured pose has parted from the motion (m).
pub const PARTING_M: f64 = 0.25;

/// The runs of rule (9) (unicycle model) at 0 % loss with compensation that lose the path:
/// where their prediction parts from the motion (the unicycle arc from the measured pose at
/// each update under its command, against the pose measured at the next update; the few
/// milliseconds of the delay compensation are neglected), and which plant term, switched off
/// alone, saves them.
pub fn lost_runs(cfg: &ChannelConfig, progress: &(dyn Fn() + Sync)) -> Result<LostRuns, ExperimentError> {
    cfg.validate()?;
    let cell = Cell {
        loss: 0.0,
        compensation: true,
    };
    let rule9 = ChannelStrategy {
        rule: rule("lyapunov:0.01"),
        model: Model::Unicycle,
    };
    let traced = parallel(cfg.jobs, cfg.runs as usize, |i| {
        let spec = run_spec(cell, &rule9, cfg.seed, i as u64)?;
        let (report, trace) = stc_core::simulate_traced(&spec).map_err(|e| ExperimentError::Run {
            strategy: rule9.label(),
            run: i as u64,
            start: spec.start,
            source: e.into(),
        })?;
        progress();
        let lost = ChannelRun::of(&report).lost();
        Ok((lost, i as u64, spec, report, trace))
    })?;
    let (lost, kept): (Vec<_>, Vec<_>) = traced.into_iter().partition(|(lost, ..)| *lost);
    let kept_speeds: Vec<f64> = kept
        .iter()
        .filter_map(|(_, _, _, report, trace)| switch_speed(report, trace))
        .collect();
    let lost: Vec<_> = lost
        .into_iter()
        .map(|(_, i, spec, r, t)| (i, spec, r, t))
        .collect();
    // Each lost run again with each term off alone.
    let terms = &Term::ALL[1..];
    let saved = parallel(cfg.jobs, lost.len() * terms.len(), |job| {
        let (l, t) = (job / terms.len(), job % terms.len());
        let mut spec = lost[l].1.clone();
        terms[t].switch_off(&mut spec);
        let report = stc_core::simulate(&spec).map_err(|e| ExperimentError::Run {
            strategy: rule9.label(),
            run: lost[l].0,
            start: spec.start,
            source: e.into(),
        })?;
        Ok(!ChannelRun::of(&report).lost())
    })?;
    let runs = lost
        .iter()
        .enumerate()
        .map(|(l, (run, spec, report, trace))| LostRun {
            run: *run,
            d_rms_tracking_m: report.phases.tracking.d_rms_m.unwrap_or(0.0),
            updates: report.updates,
            approach_updates: report.phases.approaching.updates,
            parting: parting(spec, trace, false),
            tracking_parting: parting(spec, trace, true),
            switch_speed: switch_speed(report, trace),
            saved_by: terms
                .iter()
                .zip(&saved[l * terms.len()..(l + 1) * terms.len()])
                .filter(|(_, s)| **s)
                .map(|(t, _)| *t)
                .collect(),
        })
        .collect();
    Ok(LostRuns {
        runs,
        kept_switch_speed_median: (!kept_speeds.is_empty()).then(|| median(&kept_speeds)),
    })
}

/// The lost runs, and for comparison the kept runs' median speed at the switch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LostRuns {
    /// The runs that lost the path.
    pub runs: Vec<LostRun>,
    /// The median true speed at the switch of the runs that kept it (m/s).
    pub kept_switch_speed_median: Option<f64>,
}

/// The robot's true speed at the switch: over the 0.1 s after it.
fn switch_speed(report: &RunReport, trace: &stc_core::RunTrace) -> Option<f64> {
    let t = stc_core::time::from_seconds(report.switch_time_s?)?;
    let at = |t| trace.samples.iter().find(|s| s.t >= t).map(|s| s.pose);
    Some(stc_core::kinematics::distance(at(t)?, at(t + 100_000_000)?) / 0.1)
}

fn parting(spec: &RunSpec, trace: &stc_core::RunTrace, tracking_only: bool) -> Option<Parting> {
    use stc_core::time::to_seconds;
    trace.updates.windows(2).find_map(|w| {
        let (a, b) = (&w[0], &w[1]);
        if tracking_only && a.record.phase != stc_core::Phase::Tracking {
            return None;
        }
        let tau = to_seconds(b.record.t - a.record.t);
        let predicted = stc_core::kinematics::arc(a.measured, a.record.u, tau);
        let gap = stc_core::kinematics::distance(predicted, b.measured);
        if gap <= PARTING_M {
            return None;
        }
        let ctx = stc_core::PhaseContext {
            phase: a.record.phase,
            reference_epoch: a.record.switch_time.unwrap_or(0),
        };
        let (v_predicted, _) = stc_core::supervisor::lyapunov_and_rate(
            &spec.controller,
            &spec.plan,
            ctx,
            b.record.t,
            predicted,
            a.record.u,
        );
        let truth = |t| trace.samples.iter().find(|s| s.t >= t).map(|s| s.pose);
        let actual_v = match (truth(a.record.t), truth(b.record.t)) {
            // The mean speed along the chord: a lower bound of the path speed.
            (Some(p), Some(q)) => stc_core::kinematics::distance(p, q) / tau,
            _ => 0.0,
        };
        Some(Parting {
            t_k_s: to_seconds(a.record.t),
            t_next_s: to_seconds(b.record.t),
            tracking: a.record.phase == stc_core::Phase::Tracking,
            commanded_v: a.record.u.v,
            actual_v,
            gap_m: gap,
            v_predicted,
            v_measured: b.record.lyapunov,
        })
    })
}

/// The lost runs as Markdown.
pub fn lost_runs_to_markdown(lost: &LostRuns, cfg: &ChannelConfig) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Rule (9), unicycle model, loss 0 %, compensation on: {} of {} runs lost the path (channel seeds {}..{}). Per run: the first interval whose predicted end pose (the unicycle arc under the held command) is more than {PARTING_M} m from the pose measured at its end, overall and while tracking; the robot's true speed at the switch (the runs that kept the path: median {}); and the plant terms that, switched off alone, keep the run on the path\n",
        lost.runs.len(),
        cfg.runs,
        cfg.seed,
        cfg.seed + cfg.runs - 1,
        lost.kept_switch_speed_median
            .map(|v| format!("{v:.2} m/s"))
            .unwrap_or_else(|| "-".into())
    );
    let _ = writeln!(
        s,
        "| channel seed | tracking d_RMS (m) | updates (approach) | first parting (s): commanded / true speed (m/s), gap (m) | speed at the switch (m/s) | first parting while tracking (s): gap (m), V predicted / measured | kept the path with this term off |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---|---:|---|---|");
    for l in &lost.runs {
        let first = l
            .parting
            .map(|p| {
                format!(
                    "{:.2}–{:.2}: {:.2} / {:.2}, {:.2}",
                    p.t_k_s, p.t_next_s, p.commanded_v, p.actual_v, p.gap_m
                )
            })
            .unwrap_or_else(|| "-".into());
        let tracking = l
            .tracking_parting
            .map(|p| {
                format!(
                    "{:.2}–{:.2}: {:.2}, {:.3} / {:.3}",
                    p.t_k_s, p.t_next_s, p.gap_m, p.v_predicted, p.v_measured
                )
            })
            .unwrap_or_else(|| "-".into());
        let saved: Vec<&str> = l.saved_by.iter().map(|t| t.name()).collect();
        let _ = writeln!(
            s,
            "| {} | {:.2} | {} ({}) | {first} | {} | {tracking} | {} |",
            cfg.seed + l.run,
            l.d_rms_tracking_m,
            l.updates,
            l.approach_updates,
            opt(l.switch_speed, 2),
            if saved.is_empty() {
                "none alone".to_string()
            } else {
                saved.join(", ")
            }
        );
    }
    s
}

/// The ablation as a bar chart (PNG, 1200×700) at `path`: per term switched off, the share
/// of each row's runs that lost the path.
pub fn ablation_figure(a: &Ablation, path: &std::path::Path) -> anyhow::Result<()> {
    let categories: Vec<String> = a
        .terms
        .iter()
        .map(|(t, _)| t.name().replace(" (all terms on)", ""))
        .collect();
    let Some((_, first)) = a.terms.first() else {
        anyhow::bail!("an empty ablation");
    };
    let series: Vec<(String, Vec<f64>)> = (0..first.len())
        .map(|k| {
            let shares = a
                .terms
                .iter()
                .map(|(_, rows)| {
                    let r = &rows[k];
                    100.0 * r.lost_runs() as f64 / r.runs.len().max(1) as f64
                })
                .collect();
            (first[k].strategy.label(), shares)
        })
        .collect();
    let title = format!(
        "Lost the path with one realism term off - loss 0 %, compensation on, {} runs",
        a.runs
    );
    crate::plot::write_bar_chart(path, &title, &categories, &series, (1200, 700))
}

/// The figures (PNG, 1024×768) of run `run` at 0 % loss with compensation, under rule (9)
/// with the unicycle model and under the ISS rule with the P3-DX model, into `dir`; returns
/// the files written.
pub fn lost_run_figures(
    cfg: &ChannelConfig,
    run: u64,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    use crate::plot::{traced_plot_data, write_figures, FigureOptions};
    let cell = Cell {
        loss: 0.0,
        compensation: true,
    };
    let opts = FigureOptions {
        width: 1024,
        height: 768,
        png: true,
        svg: false,
    };
    let mut files = Vec::new();
    for (strategy, name) in [
        (
            ChannelStrategy {
                rule: rule("lyapunov:0.01"),
                model: Model::Unicycle,
            },
            "lyapunov-unicycle",
        ),
        (
            ChannelStrategy {
                rule: rule(CHOSEN_ISS),
                model: Model::P3dx,
            },
            "iss-p3dx",
        ),
    ] {
        let spec = run_spec(cell, &strategy, cfg.seed, run)?;
        let data = traced_plot_data(&spec)?;
        let stem = format!("channel-seed{}-{name}", cfg.seed + run);
        files.extend(write_figures(dir, &stem, &data, None, &opts)?);
    }
    Ok(files)
}
