//! Running the tables: many runs per strategy, in parallel, through a pluggable runner.

use crate::poses::PoseDistribution;
use crate::tables::{Strategy, TableId};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use stc_core::{Pose, RunReport, RunSpec, ScenarioError};
use thiserror::Error;

/// The in-process runner: the reference simulator of `stc-core`.
///
/// Every table builder takes its runner as a parameter (any
/// `Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync`), so that another way of running a
/// scenario — e.g. the five-process system over IPC (`--via-ipc`) — can be plugged in
/// without touching the table logic.
pub fn in_process(spec: &RunSpec) -> anyhow::Result<RunReport> {
    Ok(stc_core::simulate(spec)?)
}

/// Why a table could not be built.
#[derive(Debug, Error)]
pub enum ExperimentError {
    /// The configuration is unusable (e.g. zero runs or zero threads).
    #[error("{0}")]
    Config(String),
    /// A preset or trigger did not compile.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A run failed.
    #[error("run {run} of `{strategy}` from ({x:.3}, {y:.3}, {theta:.3}) failed: {source:#}",
        x = start.x, y = start.y, theta = start.theta)]
    Run {
        /// The strategy's label.
        strategy: String,
        /// The run index.
        run: u64,
        /// The run's initial pose.
        start: Pose,
        /// What the runner reported.
        source: anyhow::Error,
    },
    /// A fleet run failed.
    #[error("a fleet run failed: {0:#}")]
    Fleet(anyhow::Error),
}

/// How many runs, from which seed, on how many threads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonteCarloConfig {
    /// Runs per strategy (≥ 1).
    pub runs: u64,
    /// Seed of the initial poses.
    pub seed: u64,
    /// Worker threads; `None` uses all cores (rayon's global pool).
    pub jobs: Option<usize>,
    /// Overrides the outer radius of the table's initial-pose distribution (m).
    pub start_radius: Option<f64>,
}

impl MonteCarloConfig {
    /// Checks the configuration before anything runs.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        if self.runs == 0 {
            return Err(ExperimentError::Config("--runs must be at least 1".into()));
        }
        if self.jobs == Some(0) {
            return Err(ExperimentError::Config("--jobs must be at least 1".into()));
        }
        if let Some(r) = self.start_radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(ExperimentError::Config(format!(
                    "--start-radius must be a positive number of metres (got {r})"
                )));
            }
        }
        Ok(())
    }

    /// The initial poses of `table` under this configuration (`None` for Table 3): the
    /// table's distribution, with the outer radius overridden by `start_radius`.
    pub fn poses(&self, table: TableId) -> Option<PoseDistribution> {
        table.poses().map(|mut p| {
            if let Some(r) = self.start_radius {
                p.r_max = r;
                p.r_min = p.r_min.min(r);
            }
            p
        })
    }
}

/// The figures of one run that the tables use.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFigures {
    /// Updates (the one at t = 0 included).
    pub updates: u64,
    /// RMS distance over the horizon (m).
    pub d_rms_m: f64,
}

/// Mean and standard deviation of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (divisor n − 1; 0 for a single value).
    pub std: f64,
}

impl Summary {
    /// The summary of `values`, summed in order (so the result is reproducible bit for bit).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        if values.is_empty() {
            return Self {
                mean: f64::NAN,
                std: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / n;
        let std = if values.len() > 1 {
            (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Self { mean, std }
    }
}

/// One row of a Monte Carlo table: a strategy over all runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloRow {
    /// The strategy.
    pub strategy: Strategy,
    /// AVG and STD of updates.
    pub updates: Summary,
    /// AVG and STD of d_RMS (m).
    pub d_rms_m: Summary,
    /// Every run's figures, in run order.
    pub runs: Vec<RunFigures>,
}

/// A Monte Carlo table (Table 1 or 2, or a sweep).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloTable {
    /// Which table.
    pub table: TableId,
    /// Runs per strategy.
    pub runs: u64,
    /// Seed of the initial poses.
    pub seed: u64,
    /// The initial-pose distribution.
    pub poses: PoseDistribution,
    /// One row per strategy.
    pub rows: Vec<MonteCarloRow>,
}

/// One column of Table 3: one run of a strategy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentRow {
    /// The strategy.
    pub strategy: Strategy,
    /// Updates.
    pub updates: u64,
    /// d_RMS over the horizon (m).
    pub d_rms_m: f64,
    /// Switch time (s), if the supervisor switched.
    pub switch_time_s: Option<f64>,
    /// Updates while approaching.
    pub approaching_updates: u64,
    /// d_RMS while approaching (m).
    pub approaching_d_rms_m: Option<f64>,
    /// Updates while tracking.
    pub tracking_updates: u64,
    /// d_RMS while tracking (m).
    pub tracking_d_rms_m: Option<f64>,
}

impl ExperimentRow {
    fn of(strategy: Strategy, r: &RunReport) -> Self {
        Self {
            strategy,
            updates: r.updates,
            d_rms_m: r.d_rms_m,
            switch_time_s: r.switch_time_s,
            approaching_updates: r.phases.approaching.updates,
            approaching_d_rms_m: r.phases.approaching.d_rms_m,
            tracking_updates: r.phases.tracking.updates,
            tracking_d_rms_m: r.phases.tracking.d_rms_m,
        }
    }
}

/// Table 3: one run per strategy from the preset's start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentTable {
    /// One column per strategy.
    pub rows: Vec<ExperimentRow>,
}

/// A built table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TableResult {
    /// Table 1 or 2.
    MonteCarlo(MonteCarloTable),
    /// Table 3.
    Experiment(ExperimentTable),
}

/// Runs `count` jobs through `work` on `jobs` threads (all cores if `None`), returning the
/// results in job order whatever the thread count.
pub(crate) fn parallel<T: Send>(
    jobs: Option<usize>,
    count: usize,
    work: impl Fn(usize) -> Result<T, ExperimentError> + Sync + Send,
) -> Result<Vec<T>, ExperimentError> {
    let run = || {
        (0..count)
            .into_par_iter()
            .map(&work)
            .collect::<Result<Vec<T>, _>>()
    };
    match jobs {
        None => run(),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| ExperimentError::Config(format!("cannot start {n} worker threads: {e}")))?
            .install(run),
    }
}

/// Compiles each strategy on the table's preset.
fn compile(table: TableId, strategies: &[Strategy]) -> Result<Vec<RunSpec>, ExperimentError> {
    let scenario = stc_core::preset(table.preset())?;
    strategies
        .iter()
        .map(|s| Ok(scenario.clone().with_trigger(&s.trigger)?.compile()?))
        .collect()
}

/// Runs a Monte Carlo table: every strategy from the same `cfg.runs` initial poses drawn
/// from `poses`, through `runner`, calling `progress` after each run.
///
/// Results do not depend on `cfg.jobs`: the pose of run `i` depends only on `(seed, i)`,
/// results are gathered in run order and summarised sequentially.
pub fn run_monte_carlo<R>(
    table: TableId,
    poses: PoseDistribution,
    strategies: &[Strategy],
    cfg: &MonteCarloConfig,
    runner: &R,
    progress: &(dyn Fn() + Sync),
) -> Result<MonteCarloTable, ExperimentError>
where
    R: Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync,
{
    cfg.validate()?;
    let specs = compile(table, strategies)?;
    let runs = cfg.runs as usize;
    let starts: Vec<Pose> = (0..cfg.runs).map(|i| poses.draw(cfg.seed, i)).collect();
    let figures = parallel(cfg.jobs, specs.len() * runs, |job| {
        let (k, i) = (job / runs, job % runs);
        let mut spec = specs[k].clone();
        spec.start = starts[i];
        let report = runner(&spec).map_err(|source| ExperimentError::Run {
            strategy: strategies[k].label.clone(),
            run: i as u64,
            start: starts[i],
            source,
        })?;
        progress();
        Ok(RunFigures {
            updates: report.updates,
            d_rms_m: report.d_rms_m,
        })
    })?;
    let rows = strategies
        .iter()
        .zip(figures.chunks(runs))
        .map(|(s, runs)| MonteCarloRow {
            strategy: s.clone(),
            updates: Summary::of(&runs.iter().map(|r| r.updates as f64).collect::<Vec<_>>()),
            d_rms_m: Summary::of(&runs.iter().map(|r| r.d_rms_m).collect::<Vec<_>>()),
            runs: runs.to_vec(),
        })
        .collect();
    Ok(MonteCarloTable {
        table,
        runs: cfg.runs,
        seed: cfg.seed,
        poses,
        rows,
    })
}

/// Runs Table 3's strategies once each from the experiment preset's start.
pub fn run_experiment<R>(
    strategies: &[Strategy],
    jobs: Option<usize>,
    runner: &R,
    progress: &(dyn Fn() + Sync),
) -> Result<ExperimentTable, ExperimentError>
where
    R: Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync,
{
    if jobs == Some(0) {
        return Err(ExperimentError::Config("--jobs must be at least 1".into()));
    }
    let specs = compile(TableId::Experiment, strategies)?;
    let rows = parallel(jobs, specs.len(), |k| {
        let report = runner(&specs[k]).map_err(|source| ExperimentError::Run {
            strategy: strategies[k].label.clone(),
            run: 0,
            start: specs[k].start,
            source,
        })?;
        progress();
        Ok(ExperimentRow::of(strategies[k].clone(), &report))
    })?;
    Ok(ExperimentTable { rows })
}

/// How many runs [`build_table`] makes for `table` with `runs` runs per strategy.
pub fn total_runs(table: TableId, runs: u64) -> u64 {
    let per = if table.is_monte_carlo() { runs } else { 1 };
    per * table.strategies().len() as u64
}

/// Builds one of the paper's tables with its strategies and initial poses.
///
/// `runner` runs one scenario (use [`in_process`], or plug another runner in);
/// `progress` is called once per finished run (see [`total_runs`]). For Table 3 only
/// `cfg.jobs` is used: it is one run per strategy from the preset's start.
pub fn build_table<R>(
    table: TableId,
    cfg: &MonteCarloConfig,
    runner: &R,
    progress: &(dyn Fn() + Sync),
) -> Result<TableResult, ExperimentError>
where
    R: Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync,
{
    cfg.validate()?;
    let strategies = table.strategies();
    match cfg.poses(table) {
        Some(poses) => Ok(TableResult::MonteCarlo(run_monte_carlo(
            table,
            poses,
            &strategies,
            cfg,
            runner,
            progress,
        )?)),
        None => Ok(TableResult::Experiment(run_experiment(
            &strategies,
            cfg.jobs,
            runner,
            progress,
        )?)),
    }
}
