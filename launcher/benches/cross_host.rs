//! `cargo bench --bench cross_host`: a run split over two hosts (`stc run --role`, Zenoh over
//! 127.0.0.1) against the same run on one host, interleaved in one bench run.
//!
//! 1. One whole sim run (`paper-reach` unless `STC_BENCH_PRESET`), split against one host:
//!    wall time per run, median and min of `STC_BENCH_RUNS` (default 5) each.
//!
//!    Then one update's round trip in lockstep, at the plant (the interval between consecutive
//!    measurement publishes, `paper-track --trigger periodic:0.01`, 8 000 updates, 3 runs
//!    each, interleaved): split over two hosts against one host, p50 and p99. Needs the
//!    plant's probe: `cargo bench --bench cross_host --features probes` (skipped without).
//! 2. Per update on the wall clock (`paper-experiment --clock wall --speed 4`, split): the
//!    link's round trip (measurement sent → its command received, robot clock), uplink and
//!    downlink delay p50 / p99 / max from the `link` section of the centre's summary.json;
//!    against the one-host run's lateness figures.
//! 3. Delay compensation with the measured bound (`--compensate-delay measured` on the
//!    centre) against none, `STC_BENCH_COMP_RUNS` (default 3) split wall-clock runs of
//!    `paper-experiment --speed 4` each, interleaved: how far each run's switch to tracking
//!    and its updates are from the simulation's, the arrival updates, the bound and how often
//!    the link exceeded it.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn stc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stc"))
}

fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("tcp/127.0.0.1:{port}")
}

fn one_host(dir: &Path, args: &[&str]) -> Duration {
    one_host_in(dir, args).0
}

fn one_host_in(dir: &Path, args: &[&str]) -> (Duration, std::path::PathBuf) {
    let out = dir.join(format!("one-{}", rand_suffix()));
    let start = Instant::now();
    let o = stc()
        .args(["run", "--out", &out.to_string_lossy(), "--json"])
        .args(args)
        .env(PROBE_ENV, "measurement")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (start.elapsed(), out)
}

/// The plant's probe (feature `probes`): the instant of each measurement publish.
const PROBE_ENV: &str = "STC_PROBE_TOPIC";
const PROBE_FILE: &str = "plant-publish-times.txt";

/// The intervals between consecutive measurement publishes the plant's probe wrote in `dir`
/// (ns), or `None` without the probe.
fn intervals(dir: &Path) -> Option<Vec<i64>> {
    let text = std::fs::read_to_string(dir.join(PROBE_FILE)).ok()?;
    let t: Vec<i64> = text.lines().filter_map(|l| l.parse().ok()).collect();
    Some(t.windows(2).map(|w| w[1] - w[0]).collect())
}

/// Section 1b: one update's round trip in lockstep, one host against split.
fn lockstep_round_trip(dir: &Path) {
    let args = ["--preset", "paper-track", "--trigger", "periodic:0.01"];
    let (mut one, mut two) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        let (_, out) = one_host_in(dir, &args);
        let (_, _, robot_out) = split_dirs(dir, &args, &[]);
        match (intervals(&out), intervals(&robot_out)) {
            (Some(a), Some(b)) => {
                one.extend(a);
                two.extend(b);
            }
            _ => {
                println!(
                    "one update in lockstep: skipped (build with `--features probes` for the plant's probe)"
                );
                return;
            }
        }
    }
    let q = |v: &mut Vec<i64>, num: usize| {
        v.sort_unstable();
        v[(num * v.len()).div_ceil(100).max(1) - 1] as f64 / 1e3
    };
    println!("one update in lockstep, at the plant (paper-track, periodic 10 ms, 3 × 8 000 updates each, interleaved):");
    let (p50_one, p99_one) = (q(&mut one, 50), q(&mut one, 99));
    let (p50_two, p99_two) = (q(&mut two, 50), q(&mut two, 99));
    println!("  one host (iceoryx2)      p50 {p50_one:>9.1} µs   p99 {p99_one:>9.1} µs");
    println!("  split (Zenoh, loopback)  p50 {p50_two:>9.1} µs   p99 {p99_two:>9.1} µs");
    println!(
        "  split / one host         p50 {:>9.2}×    p99 {:>9.2}×",
        p50_two / p50_one,
        p99_two / p99_one
    );
}

fn split(dir: &Path, args: &[&str]) -> (Duration, std::path::PathBuf) {
    split_with(dir, args, &[])
}

fn split_with(dir: &Path, args: &[&str], centre_args: &[&str]) -> (Duration, std::path::PathBuf) {
    let (took, centre, _) = split_dirs(dir, args, centre_args);
    (took, centre)
}

/// A split run: how long it took, the centre's and the robot host's output folders.
fn split_dirs(
    dir: &Path,
    args: &[&str],
    centre_args: &[&str],
) -> (Duration, std::path::PathBuf, std::path::PathBuf) {
    let ep = free_endpoint();
    let tag = rand_suffix();
    let c_out = dir.join(format!("centre-{tag}"));
    let r_out = dir.join(format!("robot-{tag}"));
    let start = Instant::now();
    let mut c = stc()
        .args([
            "run",
            "--role",
            "centre",
            "--listen",
            &ep,
            "--out",
            &c_out.to_string_lossy(),
            "--json",
        ])
        .args(args)
        .args(centre_args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let r = stc()
        .args([
            "run",
            "--role",
            "robot",
            "--connect",
            &ep,
            "--out",
            &r_out.to_string_lossy(),
        ])
        .args(args)
        .env(PROBE_ENV, "measurement")
        .stderr(Stdio::null())
        .output()
        .unwrap();
    let c_status = c.wait().unwrap();
    assert!(r.status.success() && c_status.success(), "split run failed");
    (start.elapsed(), c_out, r_out)
}

fn rand_suffix() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    format!("{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

fn median(v: &mut [Duration]) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let preset = std::env::var("STC_BENCH_PRESET").unwrap_or_else(|_| "paper-reach".into());
    let runs: usize = std::env::var("STC_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let args = ["--preset", preset.as_str()];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        a.push(one_host(dir.path(), &args));
        b.push(split(dir.path(), &args).0);
    }
    let (min_a, min_b) = (*a.iter().min().unwrap(), *b.iter().min().unwrap());
    println!("whole sim run, {preset}, {runs} runs each, interleaved (wall time incl. start-up):");
    println!(
        "  one host          median {:>8.3} s   min {:>8.3} s",
        median(&mut a).as_secs_f64(),
        min_a.as_secs_f64()
    );
    println!(
        "  split, 2 hosts    median {:>8.3} s   min {:>8.3} s",
        median(&mut b).as_secs_f64(),
        min_b.as_secs_f64()
    );

    lockstep_round_trip(dir.path());

    let wall = ["--preset", "paper-experiment", "--clock", "wall", "--speed", "4"];
    let (_, out) = split(dir.path(), &wall);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let link = &summary["link"];
    let us = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("-".to_string(), |s| format!("{:.1} µs", s * 1e6))
    };
    println!("per update over the bridge (paper-experiment, --clock wall --speed 4, split):");
    for key in ["round_trip", "uplink_delay", "downlink_delay"] {
        let s = &link[key];
        println!(
            "  {key:<15} n {:>5}   p50 {:>10}   p99 {:>10}   max {:>10}",
            s["updates"],
            us(&s["p50_s"]),
            us(&s["p99_s"]),
            us(&s["max_s"])
        );
    }
    println!("  offset uncertainty ± {}", us(&link["offset_uncertainty_s"]));
    compensation(dir.path());
}

fn read_summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Updates before 67 s, while the figure eight's reference still moves (after it stops, at
/// 67.6 s, rule (9) can fire every few ms from some states: EXPERIMENTS.md).
fn while_the_path_moves(summary: &serde_json::Value) -> usize {
    summary["update_times_s"].as_array().map_or(0, |t| {
        t.iter().filter(|t| t.as_f64().is_some_and(|t| t < 67.0)).count()
    })
}

/// Section 3: split wall-clock runs with and without the measured delay compensation.
fn compensation(dir: &Path) {
    let runs: usize = std::env::var("STC_BENCH_COMP_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    if runs == 0 {
        return;
    }
    let sim = stc()
        .args(["simulate", "--preset", "paper-experiment", "--json"])
        .output()
        .unwrap();
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let sim_switch = sim["switch_time_s"].as_f64().unwrap();
    println!(
        "delay compensation (paper-experiment, --clock wall --speed 4, split; simulated: {} updates, \
         switch at {sim_switch:.4} s, {} arrival update):",
        sim["updates"], sim["arrival_updates"]
    );
    println!(
        "  {:<9} {:>7} {:>7} {:>7} {:>13} {:>7} {:>9} {:>12} {:>12} {:>11} {:>8}",
        "bound",
        "updates",
        "< 67 s",
        "arrival",
        "switch-sim ms",
        "d_rms",
        "final m",
        "rtt p50 ms",
        "rtt max ms",
        "bound p50",
        "exceeded"
    );
    let wall = ["--preset", "paper-experiment", "--clock", "wall", "--speed", "4"];
    let mut switch_errors: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..runs {
        for (i, centre) in [&[][..], &["--compensate-delay", "measured"][..]]
            .into_iter()
            .enumerate()
        {
            let (_, out) = split_with(dir, &wall, centre);
            let s = read_summary(&out);
            let link = &s["link"];
            let ms = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{:.3}", x * 1e3));
            // No switch at all (the robot never reached the path) counts as the run's length.
            let switch_ms = (s["switch_time_s"]
                .as_f64()
                .unwrap_or(s["duration_s"].as_f64().unwrap())
                - sim_switch)
                * 1e3;
            switch_errors[i].push(switch_ms);
            println!(
                "  {:<9} {:>7} {:>7} {:>7} {:>13.1} {:>7.4} {:>9.4} {:>12} {:>12} {:>11} {:>8}",
                if i == 0 { "none" } else { "measured" },
                s["updates"],
                while_the_path_moves(&s),
                s["arrival_updates"],
                switch_ms,
                s["d_rms_m"].as_f64().unwrap(),
                s["final_distance_m"].as_f64().unwrap(),
                ms(&link["round_trip"]["p50_s"]),
                ms(&link["round_trip"]["max_s"]),
                ms(&link["compensation"]["bound"]["p50_s"]),
                link["compensation"]["exceeded"]
                    .as_u64()
                    .map_or("-".into(), |n| n.to_string()),
            );
        }
    }
    for (i, name) in ["none", "measured"].into_iter().enumerate() {
        let v = &mut switch_errors[i];
        v.sort_by(f64::total_cmp);
        println!(
            "  {name:<9} switch to tracking after the simulation's: median {:.1} ms, max {:.1} ms",
            v[v.len() / 2],
            v[v.len() - 1]
        );
    }
}
