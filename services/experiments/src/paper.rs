//! The paper's published numbers (Santos et al., Tables 1–3), as reference data.
//!
//! These are **the paper's values**, copied from its tables, printed beside ours; nothing
//! in this crate computes them.

/// One row of the paper's Table 1 or 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperMonteCarloRow {
    /// The row's label in the paper.
    pub label: &'static str,
    /// AVG Upd (`None` where the paper prints "-", for the continuous strategy).
    pub avg_updates: Option<f64>,
    /// STD Upd (`None` where the paper prints "-").
    pub std_updates: Option<f64>,
    /// AVG d_RMS (m).
    pub avg_d_rms_m: f64,
    /// STD d_RMS (m).
    pub std_d_rms_m: f64,
}

const fn mc(
    label: &'static str,
    avg_updates: Option<f64>,
    std_updates: Option<f64>,
    avg_d_rms_m: f64,
    std_d_rms_m: f64,
) -> PaperMonteCarloRow {
    PaperMonteCarloRow {
        label,
        avg_updates,
        std_updates,
        avg_d_rms_m,
        std_d_rms_m,
    }
}

/// The paper's Table 1 (reaching a point, 100 random initial poses), in its row order:
/// continuous, periodic 100 ms, periodic 1 s, STC (12) at three thresholds, STC (9).
pub const PAPER_TABLE_1: [PaperMonteCarloRow; 7] = [
    mc("Continuous", None, None, 73.33, 46.16),
    mc("Periodic Ts = 100 ms", Some(800.0), Some(0.0), 73.04, 45.97),
    mc("Periodic Ts = 1 s", Some(80.0), Some(0.0), 70.48, 44.35),
    mc("STC (12) eV0 = 0.005", Some(48.15), Some(11.93), 70.98, 45.12),
    mc("STC (12) eV0 = 0.25", Some(11.57), Some(1.80), 64.94, 41.76),
    mc("STC (12) eV0 = 1", Some(8.59), Some(1.3), 71.35, 43.89),
    mc("Our proposal STC (9)", Some(2.5), Some(0.52), 58.55, 40.31),
];

/// The paper's Table 2 (trajectory tracking, 100 random initial poses), same row order.
pub const PAPER_TABLE_2: [PaperMonteCarloRow; 7] = [
    mc("Continuous", None, None, 4.08, 1.65),
    mc("Periodic Ts = 100 ms", Some(800.0), Some(0.0), 4.14, 1.68),
    mc("Periodic Ts = 1 s", Some(80.0), Some(0.0), 4.91, 1.82),
    mc("STC (12) eV0 = 0.005", Some(114.52), Some(10.37), 3.99, 1.78),
    mc("STC (12) eV0 = 0.05", Some(49.63), Some(5.48), 3.94, 2.03),
    mc("STC (12) eV0 = 0.25", Some(45.03), Some(14.59), 5.98, 2.90),
    mc("Our proposal STC (9)", Some(81.64), Some(24.38), 2.81, 2.06),
];

/// One column of the paper's Table 3 (the experiment with the P3-DX robot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperExperimentRow {
    /// The column's label in the paper.
    pub label: &'static str,
    /// Updates.
    pub updates: f64,
    /// d_RMS (m).
    pub d_rms_m: f64,
    /// Switch time (s).
    pub switch_time_s: f64,
    /// Updates approaching.
    pub approaching_updates: f64,
    /// d_RMS approaching (m).
    pub approaching_d_rms_m: f64,
    /// Updates tracking.
    pub tracking_updates: f64,
    /// d_RMS tracking (m).
    pub tracking_d_rms_m: f64,
}

const fn ex(label: &'static str, v: [f64; 7]) -> PaperExperimentRow {
    PaperExperimentRow {
        label,
        updates: v[0],
        d_rms_m: v[1],
        switch_time_s: v[2],
        approaching_updates: v[3],
        approaching_d_rms_m: v[4],
        tracking_updates: v[5],
        tracking_d_rms_m: v[6],
    }
}

/// The paper's Table 3, in the order periodic 1 ms, 100 ms, 1 s, STC (12) at three
/// thresholds, STC (9) (the paper prints STC (9) in both halves of the table).
pub const PAPER_TABLE_3: [PaperExperimentRow; 7] = [
    ex(
        "Periodic Ts = 1 ms",
        [81894.0, 28.930, 18.694, 18694.0, 27.713, 63200.0, 1.217],
    ),
    ex(
        "Periodic Ts = 100 ms",
        [818.0, 28.775, 18.60, 186.0, 27.579, 632.0, 1.196],
    ),
    ex(
        "Periodic Ts = 1 s",
        [81.0, 27.602, 17.75, 17.0, 26.370, 64.0, 1.232],
    ),
    ex(
        "STC (12) eV0 = 0.005",
        [144.0, 28.352, 17.83, 21.0, 26.634, 123.0, 1.718],
    ),
    ex(
        "STC (12) eV0 = 0.25",
        [147.0, 26.112, 16.01, 7.0, 24.418, 40.0, 1.694],
    ),
    ex(
        "STC (12) eV0 = 1",
        [42.0, 23.202, 13.72, 3.0, 21.312, 39.0, 1.897],
    ),
    ex(
        "Our proposal STC (9)",
        [36.0, 18.244, 8.722, 1.0, 16.4971, 35.0, 1.746],
    ),
];
