//! How many robots one access point carries under a triggering rule (`stc fleet-capacity`).
//!
//! A sweep over the fleet size N of one scenario and rule, each fleet simulated in process
//! ([`stc_core::fleet::simulate_fleet`]) on the shared 802.11g medium. Per N it keeps the
//! channel's load (utilisation, collision probability, access delay, drops), the access
//! point's queue, and every robot's updates and tracking d_RMS.
//!
//! **Capacity**: the largest N at which no robot's or access point's frame is lost for good
//! (no drop at the retry limit) and every robot's d_RMS is within [`CAPACITY_TOLERANCE`]
//! (10 %) of its d_RMS *alone on the channel*: the same robot (start, rule, first-sample
//! instant, all drawn from the fleet seed for its index) as the only station besides the
//! access point, on the same medium (background traffic included). A robot's copy does not
//! depend on N but for the offset of its cell, so each robot's alone figure is computed once.
//!
//! The sweep ([`Sweep::Search`]) doubles N from 1 until a fleet fails (or `max_robots` is
//! reached), then bisects between the last fleet that passed and the first that failed. That
//! assumes a fleet that fails stays failed when robots are added, which holds for load but
//! is not proven for every seed; [`Sweep::List`] evaluates exactly the sizes given, and its
//! capacity is the largest size below the first failing one.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use stc_core::fleet::{simulate_fleet, FleetReport, FleetSpec, Replication};
use stc_core::Scenario;
use std::collections::BTreeMap;
use std::fmt::Write;

use crate::montecarlo::ExperimentError;

/// How much worse than alone a robot's d_RMS may be at capacity.
pub const CAPACITY_TOLERANCE: f64 = 0.10;

/// Which fleet sizes to evaluate.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sweep {
    /// Double N from 1 up to the limit, then bisect to the capacity.
    Search {
        /// The largest N tried.
        max_robots: u32,
    },
    /// Exactly these sizes (ascending, no duplicates).
    List(Vec<u32>),
}

/// One fleet size's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CapacityPoint {
    /// Robots in the fleet.
    pub robots: u32,
    /// Share of the run the channel was busy.
    pub utilisation: f64,
    /// Collided attempts per attempt.
    pub collision_probability: f64,
    /// Every attempt on the air (robots, access point, background).
    pub accesses: u64,
    /// Access delay of delivered measurements and commands (s): median.
    pub access_delay_p50_s: Option<f64>,
    /// 99th percentile of the access delay (s).
    pub access_delay_p99_s: Option<f64>,
    /// Robots' and access point's frames dropped at the retry limit.
    pub drops: u64,
    /// Most commands queued at the access point at once.
    pub ap_queue_max: u64,
    /// Measurement's arrival → its command at the robot (s): median.
    pub ap_delay_p50_s: Option<f64>,
    /// 99th percentile of the access point's delay (s).
    pub ap_delay_p99_s: Option<f64>,
    /// Commands that arrived after the instant they scheduled, over the fleet.
    pub late_commands: u64,
    /// Updates per robot: median.
    pub updates_median: u64,
    /// Updates per robot: fewest.
    pub updates_min: u64,
    /// d_RMS per robot (m): median.
    pub d_rms_median_m: f64,
    /// d_RMS per robot (m): worst.
    pub d_rms_worst_m: f64,
    /// Worst over the robots of d_RMS / d_RMS alone.
    pub worst_ratio: f64,
    /// The robot with that ratio.
    pub worst_robot: u32,
    /// No drop and every robot within the tolerance.
    pub within: bool,
}

/// A capacity sweep's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CapacityResult {
    /// The scenario's name.
    pub scenario: String,
    /// The rule, as given (`periodic:0.01`, `lyapunov`, …).
    pub trigger: String,
    /// The fleet seed.
    pub seed: u64,
    /// The horizon (s).
    pub duration_s: f64,
    /// The largest N tried (the search's limit, or the list's largest).
    pub max_robots: u32,
    /// The evaluated sizes, ascending.
    pub points: Vec<CapacityPoint>,
    /// The largest N within the criterion (0: not even one robot).
    pub capacity: u32,
    /// The smallest N tried that failed it (`None`: every N tried passed, so the capacity is
    /// at least `max_robots`).
    pub first_failure: Option<u32>,
    /// d_RMS of robot 0 alone on the channel (m).
    pub alone_d_rms_m: f64,
}

/// The fleet of `n` robots of `scenario` with fleet seed `seed`.
pub fn fleet_of(scenario: &Scenario, n: u32, seed: u64) -> Result<FleetSpec, ExperimentError> {
    let s = scenario.replicate(Replication::new(n, seed))?;
    Ok(FleetSpec::from_scenario(&s)?)
}

fn sim(spec: &FleetSpec) -> Result<FleetReport, ExperimentError> {
    simulate_fleet(spec).map_err(|e| ExperimentError::Fleet(anyhow::Error::from(e)))
}

/// Each robot's d_RMS alone on the channel, computed on demand and kept by index.
struct Alone {
    d_rms: Vec<Option<f64>>,
}

impl Alone {
    fn ensure(&mut self, spec: &FleetSpec) -> Result<(), ExperimentError> {
        let n = spec.robots.len();
        if self.d_rms.len() < n {
            self.d_rms.resize(n, None);
        }
        let missing: Vec<usize> = (0..n).filter(|&i| self.d_rms[i].is_none()).collect();
        let computed: Vec<(usize, f64)> = missing
            .par_iter()
            .map(|&i| sim(&spec.alone(i)).map(|r| (i, r.runs[0].d_rms_m)))
            .collect::<Result<_, _>>()?;
        for (i, d) in computed {
            self.d_rms[i] = Some(d);
        }
        Ok(())
    }
}

fn median_u64(v: &mut [u64]) -> u64 {
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or(0)
}

/// The figures of one fleet's report against each robot's alone d_RMS.
pub fn point_of(report: &FleetReport, alone: &[f64]) -> CapacityPoint {
    let c = &report.channel;
    let mut updates: Vec<u64> = report.runs.iter().map(|r| r.updates).collect();
    let updates_min = updates.iter().copied().min().unwrap_or(0);
    let updates_median = median_u64(&mut updates);
    let mut d: Vec<f64> = report.runs.iter().map(|r| r.d_rms_m).collect();
    let (mut worst_ratio, mut worst_robot) = (0.0_f64, 0_u32);
    for (i, (&di, &a)) in d.iter().zip(alone).enumerate() {
        // A robot that tracks perfectly alone (d = 0) is within only if it still does.
        let ratio = if a > 0.0 {
            di / a
        } else if di > 0.0 {
            f64::MAX
        } else {
            1.0
        };
        if ratio > worst_ratio {
            (worst_ratio, worst_robot) = (ratio, i as u32);
        }
    }
    d.sort_by(f64::total_cmp);
    let d_rms_worst_m = d.last().copied().unwrap_or(0.0);
    let d_rms_median_m = d.get(d.len() / 2).copied().unwrap_or(0.0);
    let late_commands = report.links.iter().map(|l| l.late_commands).sum();
    CapacityPoint {
        robots: report.robots,
        utilisation: c.utilisation,
        collision_probability: c.collision_probability,
        accesses: c.accesses,
        access_delay_p50_s: c.access_delay_p50_s,
        access_delay_p99_s: c.access_delay_p99_s,
        drops: c.drops,
        ap_queue_max: c.access_point_queue_max,
        ap_delay_p50_s: c.access_point_delay_p50_s,
        ap_delay_p99_s: c.access_point_delay_p99_s,
        late_commands,
        updates_median,
        updates_min,
        d_rms_median_m,
        d_rms_worst_m,
        worst_ratio,
        worst_robot,
        within: c.drops == 0 && worst_ratio <= 1.0 + CAPACITY_TOLERANCE,
    }
}

/// Sweeps the fleet size of `scenario` (its rule applied already) with fleet seed `seed`;
/// `progress` is called with each fleet size as it is done.
pub fn fleet_capacity(
    scenario: &Scenario,
    trigger: &str,
    sweep: &Sweep,
    seed: u64,
    progress: &(dyn Fn(&CapacityPoint) + Sync),
) -> Result<CapacityResult, ExperimentError> {
    let max_robots = match sweep {
        Sweep::Search { max_robots } => *max_robots,
        Sweep::List(list) => list.iter().copied().max().unwrap_or(0),
    };
    if max_robots == 0 {
        return Err(ExperimentError::Config(
            "--max-robots must be at least 1 (got 0)".into(),
        ));
    }
    // Refuse a bad scenario or a limit above the fleet limit before anything runs.
    let first = fleet_of(scenario, 1, seed)?;
    scenario.replicate(Replication::new(max_robots, seed))?;
    let mut alone = Alone { d_rms: Vec::new() };
    let mut points: BTreeMap<u32, CapacityPoint> = BTreeMap::new();
    let mut eval = |n: u32, points: &mut BTreeMap<u32, CapacityPoint>| -> Result<bool, ExperimentError> {
        if let Some(p) = points.get(&n) {
            return Ok(p.within);
        }
        let spec = fleet_of(scenario, n, seed)?;
        alone.ensure(&spec)?;
        let ds: Vec<f64> = alone.d_rms[..n as usize]
            .iter()
            .map(|d| d.unwrap_or(0.0))
            .collect();
        let p = point_of(&sim(&spec)?, &ds);
        progress(&p);
        let within = p.within;
        points.insert(n, p);
        Ok(within)
    };
    let (capacity, first_failure) = match sweep {
        Sweep::Search { max_robots } => {
            let (mut pass, mut fail) = (0_u32, None);
            let mut n = 1_u32;
            loop {
                if eval(n, &mut points)? {
                    pass = n;
                    if n == *max_robots {
                        break;
                    }
                    n = n.saturating_mul(2).min(*max_robots);
                } else {
                    fail = Some(n);
                    break;
                }
            }
            if let Some(mut hi) = fail {
                let mut lo = pass;
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if eval(mid, &mut points)? {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                (lo, Some(hi))
            } else {
                (pass, None)
            }
        }
        Sweep::List(list) => {
            let mut capacity = 0;
            let mut fail = None;
            for &n in list {
                if eval(n, &mut points)? {
                    if fail.is_none() {
                        capacity = n;
                    }
                } else if fail.is_none() {
                    fail = Some(n);
                }
            }
            (capacity, fail)
        }
    };
    Ok(CapacityResult {
        scenario: first.name.clone(),
        trigger: trigger.to_string(),
        seed,
        duration_s: stc_core::time::to_seconds(first.horizon),
        max_robots,
        points: points.into_values().collect(),
        capacity,
        first_failure,
        alone_d_rms_m: alone.d_rms.first().copied().flatten().unwrap_or(0.0),
    })
}

fn ms(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |s| format!("{:.3}", s * 1e3))
}

fn csv_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

const COLUMNS: [&str; 14] = [
    "N",
    "util %",
    "p_coll",
    "delay p50 ms",
    "delay p99 ms",
    "drops",
    "AP queue max",
    "AP delay p99 ms",
    "late",
    "upd median",
    "d_RMS median m",
    "d_RMS worst m",
    "worst/alone",
    "within",
];

fn cells(p: &CapacityPoint) -> [String; 14] {
    [
        p.robots.to_string(),
        format!("{:.3}", p.utilisation * 100.0),
        format!("{:.4}", p.collision_probability),
        ms(p.access_delay_p50_s),
        ms(p.access_delay_p99_s),
        p.drops.to_string(),
        p.ap_queue_max.to_string(),
        ms(p.ap_delay_p99_s),
        p.late_commands.to_string(),
        p.updates_median.to_string(),
        format!("{:.4}", p.d_rms_median_m),
        format!("{:.4}", p.d_rms_worst_m),
        if p.worst_ratio >= 1e6 {
            "inf".to_string()
        } else {
            format!("{:.3}", p.worst_ratio)
        },
        if p.within { "yes" } else { "no" }.to_string(),
    ]
}

/// The verdict line: `capacity 12 robots (13 fails)` or `capacity ≥ 64 robots (none failed)`.
pub fn verdict(r: &CapacityResult) -> String {
    match r.first_failure {
        Some(f) => format!("capacity {} robots (first failing N: {f})", r.capacity),
        None => format!(
            "capacity >= {} robots (every N tried passed; raise --max-robots)",
            r.capacity
        ),
    }
}

fn header(r: &CapacityResult) -> String {
    format!(
        "Fleet capacity of one 802.11g access point: {} under {}, {} s, fleet seed {}\n\
         criterion: no frame dropped for good, every robot's d_RMS within {:.0} % of its d_RMS alone \
         (robot 0 alone: {:.4} m)",
        r.scenario,
        r.trigger,
        r.duration_s,
        r.seed,
        CAPACITY_TOLERANCE * 100.0,
        r.alone_d_rms_m
    )
}

/// The sweep as readable text.
pub fn capacity_to_text(r: &CapacityResult) -> String {
    let mut s = format!("{}\n\n", header(r));
    let widths: Vec<usize> = COLUMNS
        .iter()
        .enumerate()
        .map(|(i, c)| {
            r.points
                .iter()
                .map(|p| cells(p)[i].len())
                .chain([c.len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |v: &[String]| {
        v.iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let head: Vec<String> = COLUMNS.iter().map(|c| c.to_string()).collect();
    let _ = writeln!(s, "{}", line(&head));
    for p in &r.points {
        let _ = writeln!(s, "{}", line(&cells(p)));
    }
    let _ = writeln!(s, "\n{}", verdict(r));
    s
}

/// The sweep in Markdown.
pub fn capacity_to_markdown(r: &CapacityResult) -> String {
    let mut s = format!("{}\n\n", header(r).replace('\n', "  \n"));
    let _ = writeln!(s, "| {} |", COLUMNS.join(" | "));
    let _ = writeln!(s, "|{}", "---:|".repeat(COLUMNS.len()));
    for p in &r.points {
        let _ = writeln!(s, "| {} |", cells(p).join(" | "));
    }
    let _ = writeln!(s, "\n**{}**", verdict(r));
    s
}

/// The CSV header of [`capacity_to_csv`].
pub const CSV_HEADER: &str =
    "scenario,trigger,seed,duration_s,robots,utilisation,collision_probability,accesses,\
access_delay_p50_s,access_delay_p99_s,drops,ap_queue_max,ap_delay_p50_s,ap_delay_p99_s,late_commands,\
updates_median,updates_min,d_rms_median_m,d_rms_worst_m,worst_ratio,worst_robot,within,capacity";

/// The sweep as CSV, one row per fleet size (every row carries the sweep's capacity).
pub fn capacity_to_csv(r: &CapacityResult) -> String {
    let mut s = format!("{CSV_HEADER}\n");
    for p in &r.points {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.scenario,
            r.trigger,
            r.seed,
            r.duration_s,
            p.robots,
            p.utilisation,
            p.collision_probability,
            p.accesses,
            csv_opt(p.access_delay_p50_s),
            csv_opt(p.access_delay_p99_s),
            p.drops,
            p.ap_queue_max,
            csv_opt(p.ap_delay_p50_s),
            csv_opt(p.ap_delay_p99_s),
            p.late_commands,
            p.updates_median,
            p.updates_min,
            p.d_rms_median_m,
            p.d_rms_worst_m,
            p.worst_ratio,
            p.worst_robot,
            p.within,
            r.capacity
        );
    }
    s
}
