//! The sweep that picks the error rule's three thresholds, as the paper did ("different
//! threshold values are simulated and the best three are presented").
//!
//! The paper does not say what "best" means. Our rule, [`pick_best_three`]: among the
//! thresholds whose AVG d_RMS is within [`RMS_TOLERANCE`] (10 %) of the best AVG d_RMS of the
//! sweep — performance preserved — take the three with the lowest product
//! `AVG Upd × AVG d_RMS` (a balance of channel load and performance that weighs relative
//! changes of both equally). Ties go to the larger threshold (fewer updates).

use crate::montecarlo::{
    run_experiment, run_monte_carlo, ExperimentError, MonteCarloConfig, MonteCarloTable, Summary,
};
use crate::tables::{Strategy, TableId};
use serde::{Deserialize, Serialize};
use stc_core::{RunReport, RunSpec};

/// The thresholds swept: the 1-2-5 series from 0.001 to 20, with 0.25 (the paper's) in place
/// of 0.2. It contains every threshold the paper used (0.005, 0.05, 0.25, 1).
pub const SWEEP_GRID: [f64; 14] = [
    0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0,
];

/// How much worse than the sweep's best AVG d_RMS a threshold may be and still be picked.
pub const RMS_TOLERANCE: f64 = 0.10;

/// One threshold's figures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The threshold `e_V0`.
    pub threshold: f64,
    /// AVG and STD of updates.
    pub updates: Summary,
    /// AVG and STD of d_RMS (m).
    pub d_rms_m: Summary,
}

impl SweepPoint {
    /// `AVG Upd × AVG d_RMS`, the score the pick minimises.
    pub fn score(&self) -> f64 {
        self.updates.mean * self.d_rms_m.mean
    }
}

/// A sweep and its pick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// Which table's runs.
    pub table: TableId,
    /// Runs per threshold (1 for Table 3).
    pub runs: u64,
    /// Seed of the initial poses (unused for Table 3).
    pub seed: u64,
    /// One point per threshold, in grid order.
    pub points: Vec<SweepPoint>,
    /// The thresholds picked by [`pick_best_three`], ascending.
    pub picked: Vec<f64>,
}

/// The rule: the three lowest `AVG Upd × AVG d_RMS` among thresholds with AVG d_RMS at most
/// `(1 + RMS_TOLERANCE)` × the best; returned in ascending order (fewer if fewer qualify).
pub fn pick_best_three(points: &[SweepPoint]) -> Vec<f64> {
    let best = points
        .iter()
        .map(|p| p.d_rms_m.mean)
        .fold(f64::INFINITY, f64::min);
    let mut admissible: Vec<&SweepPoint> = points
        .iter()
        .filter(|p| p.d_rms_m.mean <= best * (1.0 + RMS_TOLERANCE))
        .collect();
    admissible.sort_by(|a, b| {
        a.score()
            .total_cmp(&b.score())
            .then(b.threshold.total_cmp(&a.threshold))
    });
    let mut picked: Vec<f64> = admissible.iter().take(3).map(|p| p.threshold).collect();
    picked.sort_by(f64::total_cmp);
    picked
}

/// Sweeps the error rule over `grid` on `table`'s runs (the same initial poses as the table)
/// and picks the best three.
pub fn sweep_error<R>(
    table: TableId,
    grid: &[f64],
    cfg: &MonteCarloConfig,
    runner: &R,
    progress: &(dyn Fn() + Sync),
) -> Result<Sweep, ExperimentError>
where
    R: Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync,
{
    cfg.validate()?;
    let strategies: Vec<Strategy> = grid.iter().map(|&t| Strategy::error(t)).collect();
    let points: Vec<SweepPoint> = match cfg.poses(table) {
        Some(poses) => {
            let t: MonteCarloTable = run_monte_carlo(table, poses, &strategies, cfg, runner, progress)?;
            t.rows
                .iter()
                .zip(grid)
                .map(|(r, &threshold)| SweepPoint {
                    threshold,
                    updates: r.updates,
                    d_rms_m: r.d_rms_m,
                })
                .collect()
        }
        None => run_experiment(&strategies, cfg.jobs, runner, progress)?
            .rows
            .iter()
            .zip(grid)
            .map(|(r, &threshold)| SweepPoint {
                threshold,
                updates: Summary::of(&[r.updates as f64]),
                d_rms_m: Summary::of(&[r.d_rms_m]),
            })
            .collect(),
    };
    let picked = pick_best_three(&points);
    Ok(Sweep {
        table,
        runs: if table.is_monte_carlo() { cfg.runs } else { 1 },
        seed: cfg.seed,
        points,
        picked,
    })
}

/// Runs [`sweep_error`] makes.
pub fn sweep_runs(table: TableId, grid_len: usize, runs: u64) -> u64 {
    grid_len as u64 * if table.is_monte_carlo() { runs } else { 1 }
}
