//! The paper's three tables: which scenario, which strategies, which initial poses.

use crate::paper::{PaperExperimentRow, PaperMonteCarloRow, PAPER_TABLE_1, PAPER_TABLE_2, PAPER_TABLE_3};
use crate::poses::{PoseDistribution, Radial};
use serde::{Deserialize, Serialize};

/// One of the paper's tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TableId {
    /// Table 1: reaching a point (Section 5.1), Monte Carlo over initial poses.
    Reach,
    /// Table 2: trajectory tracking (Section 5.2), Monte Carlo over initial poses.
    Track,
    /// Table 3: the experiment (Section 6), approach then tracking of an eight, one run each.
    Experiment,
}

/// Error-rule thresholds of Table 1, the three picked by `stc montecarlo --table 1
/// --sweep-error` with [`crate::sweep::pick_best_three`] (100 runs, seed 1; see
/// `EXPERIMENTS.md` for the sweep's numbers).
pub const TABLE_1_ERROR_THRESHOLDS: [f64; 3] = [1.0, 2.0, 5.0];
/// Error-rule thresholds of Table 2, picked by the same sweep and rule on Table 2's runs
/// (100 runs, seed 1).
pub const TABLE_2_ERROR_THRESHOLDS: [f64; 3] = [0.05, 0.1, 0.25];
/// Error-rule thresholds of Table 3, picked by the same sweep and rule on the experiment's
/// single run (tested: `table_3_runs_the_thresholds_its_sweep_picks`).
pub const TABLE_3_ERROR_THRESHOLDS: [f64; 3] = [1.0, 2.0, 5.0];

/// Initial poses of Table 1 (reaching the origin): distance uniform in `[0, 425]` m, bearing
/// and heading uniform.
///
/// The paper gives no distribution. Its Table 1 has AVG d_RMS ≈ 73 m with STD ≈ 46 m for the
/// continuous strategy (coefficient of variation 0.63), while from the Fig. 3 start 10 m away
/// the RMS over 80 s is 3.7 m: the RMS scales with the start distance (the approach law's
/// speed is `K_v1·d·cos α`), so the paper's starts were hundreds of metres away and widely
/// spread. A radius uniform in distance has a coefficient of variation of 0.58 (uniform
/// over the area: 0.35), and with 425 m our continuous row comes out at 73.3 ± 45.9 m, the
/// paper's 73.33 ± 46.16 m. `stc montecarlo --start-radius` overrides the 425 m.
pub const TABLE_1_POSES: PoseDistribution = PoseDistribution {
    center: (0.0, 0.0),
    r_min: 0.0,
    r_max: 425.0,
    radial: Radial::Distance,
};

/// Initial poses of Table 2 (tracking the circle of `paper-track`): uniform over the disc of
/// radius 2 m about the circle's start point `(0, 2)`, heading uniform.
///
/// The paper's Fig. 5 start is 1 m from the path's start; this disc's mean distance is
/// 1.33 m. The paper's Table 2 magnitudes (AVG d_RMS ≈ 4 m) would need starts ≈ 70 m away,
/// where the tracking law's `w` grows like `d²` (hundreds of rad/s) and every sampled
/// strategy, continuous (1 ms) included, leaves its discretisation-stable range
/// (`EXPERIMENTS.md` shows the numbers); we keep the starts in the regime of Fig. 5.
/// `stc montecarlo --start-radius` overrides the 2 m.
pub const TABLE_2_POSES: PoseDistribution = PoseDistribution {
    center: (0.0, 2.0),
    r_min: 0.0,
    r_max: 2.0,
    radial: Radial::Area,
};

/// A triggering strategy: one row of a table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Strategy {
    /// The row label, in the paper's wording.
    pub label: String,
    /// The rule as `--trigger` takes it, e.g. `periodic:0.1`.
    pub trigger: String,
}

impl Strategy {
    /// Updating at every plant step (1 ms).
    pub fn continuous() -> Self {
        Self {
            label: "Continuous".into(),
            trigger: "continuous".into(),
        }
    }

    /// Periodic updates every `seconds`.
    pub fn periodic(seconds: f64) -> Self {
        let label = if seconds < 1.0 {
            format!("Periodic Ts = {} ms", fmt_num(seconds * 1000.0))
        } else {
            format!("Periodic Ts = {} s", fmt_num(seconds))
        };
        Self {
            label,
            trigger: format!("periodic:{seconds}"),
        }
    }

    /// The measurement-error rule (12) at `threshold`.
    pub fn error(threshold: f64) -> Self {
        Self {
            label: format!("STC (12) eV0 = {threshold}"),
            trigger: format!("error:{threshold}"),
        }
    }

    /// The paper's Lyapunov rule (9), with the preset's `V0`.
    pub fn lyapunov() -> Self {
        Self {
            label: "Our proposal STC (9)".into(),
            trigger: "lyapunov".into(),
        }
    }
}

fn fmt_num(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    format!("{r}")
}

impl TableId {
    /// All three tables.
    pub const ALL: [TableId; 3] = [TableId::Reach, TableId::Track, TableId::Experiment];

    /// The table of the paper's number (1, 2 or 3).
    pub fn from_number(n: u32) -> Option<Self> {
        match n {
            1 => Some(TableId::Reach),
            2 => Some(TableId::Track),
            3 => Some(TableId::Experiment),
            _ => None,
        }
    }

    /// The paper's number of this table.
    pub fn number(self) -> u32 {
        match self {
            TableId::Reach => 1,
            TableId::Track => 2,
            TableId::Experiment => 3,
        }
    }

    /// The preset whose gains, reference and horizon the table uses.
    pub fn preset(self) -> &'static str {
        match self {
            TableId::Reach => "paper-reach",
            TableId::Track => "paper-track",
            TableId::Experiment => "paper-experiment",
        }
    }

    /// A title for printed tables.
    pub fn title(self) -> &'static str {
        match self {
            TableId::Reach => "Table 1 - reaching a point",
            TableId::Track => "Table 2 - trajectory tracking",
            TableId::Experiment => "Table 3 - approach and tracking of the eight (the experiment)",
        }
    }

    /// True for the Monte Carlo tables (1 and 2); Table 3 is one run per strategy from the
    /// preset's start, like the paper's single experiment.
    pub fn is_monte_carlo(self) -> bool {
        !matches!(self, TableId::Experiment)
    }

    /// Initial poses of a Monte Carlo table (`None` for Table 3).
    pub fn poses(self) -> Option<PoseDistribution> {
        match self {
            TableId::Reach => Some(TABLE_1_POSES),
            TableId::Track => Some(TABLE_2_POSES),
            TableId::Experiment => None,
        }
    }

    /// The error-rule thresholds in use for this table.
    pub fn error_thresholds(self) -> [f64; 3] {
        match self {
            TableId::Reach => TABLE_1_ERROR_THRESHOLDS,
            TableId::Track => TABLE_2_ERROR_THRESHOLDS,
            TableId::Experiment => TABLE_3_ERROR_THRESHOLDS,
        }
    }

    /// The table's strategies, in the paper's row order.
    pub fn strategies(self) -> Vec<Strategy> {
        let mut rows = match self {
            TableId::Reach | TableId::Track => vec![
                Strategy::continuous(),
                Strategy::periodic(0.1),
                Strategy::periodic(1.0),
            ],
            TableId::Experiment => vec![
                Strategy::periodic(0.001),
                Strategy::periodic(0.1),
                Strategy::periodic(1.0),
            ],
        };
        rows.extend(self.error_thresholds().map(Strategy::error));
        rows.push(Strategy::lyapunov());
        rows
    }

    /// The paper's rows of Table 1 or 2, aligned with [`TableId::strategies`].
    pub fn paper_monte_carlo(self) -> Option<&'static [PaperMonteCarloRow; 7]> {
        match self {
            TableId::Reach => Some(&PAPER_TABLE_1),
            TableId::Track => Some(&PAPER_TABLE_2),
            TableId::Experiment => None,
        }
    }

    /// The paper's columns of Table 3, aligned with [`TableId::strategies`].
    pub fn paper_experiment(self) -> Option<&'static [PaperExperimentRow; 7]> {
        match self {
            TableId::Experiment => Some(&PAPER_TABLE_3),
            _ => None,
        }
    }
}
