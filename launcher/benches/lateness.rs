//! `cargo bench --bench lateness [-- SECTION…]`: how late a wall-clock run's updates are taken
//! against their scheduled instants (the summary's `lateness`), for each way of waiting for a
//! deadline (`stc run --timer`), with and without `--realtime` (SCHED_FIFO), and pinned.
//!
//! Sections (all by default):
//! * `track`: `paper-track --trigger periodic:0.01 --speed 4` (8 000 updates in 20 s), every
//!   timer, without and with `--realtime`, interleaved; then the best two pinned (`--cpu`).
//! * `real`: `paper-experiment --speed 1` (real time, 80 s a run), `waitset` against the
//!   default timer, with `--realtime`.
//! * `split`: `paper-experiment --speed 4` split over two hosts (`--role`, Zenoh over
//!   127.0.0.1), the default timer with `--realtime`: the robot host's plant waits.
//!
//! `STC_BENCH_RUNS` (default 2) repetitions of each configuration. Lateness is run time, so
//! at `--speed 4` a wall-clock delay counts four times. Every row prints the load average
//! (1 min) read just before the run: the figures are only comparable under similar load.

use std::path::Path;
use std::process::{Command, Stdio};

use serde_json::Value;

const TIMERS: [&str; 5] = ["waitset", "sleep", "sleep-spin", "timerfd", "timerfd-spin"];

fn stc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stc"))
}

fn load() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

fn tag() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    format!("{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

/// One run's figures.
#[derive(Clone, Copy)]
struct Figures {
    updates: u64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    load: f64,
}

fn figures(summary: &Value, load: f64) -> Figures {
    let l = &summary["lateness"];
    let us = |k: &str| l[k].as_f64().expect("lateness figures") * 1e6;
    Figures {
        updates: summary["updates"].as_u64().expect("updates"),
        p50_us: us("p50_s"),
        p99_us: us("p99_s"),
        max_us: us("max_s"),
        load,
    }
}

fn one_host(dir: &Path, args: &[&str]) -> Figures {
    let out = dir.join(format!("run-{}", tag()));
    let load = load();
    let o = stc()
        .args([
            "run",
            "--clock",
            "wall",
            "--json",
            "--out",
            &out.to_string_lossy(),
        ])
        .args(args)
        .stderr(Stdio::inherit())
        .output()
        .expect("stc runs");
    assert!(o.status.success(), "stc run {args:?} failed");
    figures(&serde_json::from_slice(&o.stdout).expect("JSON summary"), load)
}

fn two_hosts(dir: &Path, args: &[&str]) -> Figures {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let t = tag();
    let (c_out, r_out) = (dir.join(format!("centre-{t}")), dir.join(format!("robot-{t}")));
    let load = load();
    let centre = stc()
        .args([
            "run", "--clock", "wall", "--json", "--role", "centre", "--listen", &ep,
        ])
        .args(["--out", &c_out.to_string_lossy()])
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let robot = stc()
        .args(["run", "--clock", "wall", "--role", "robot", "--connect", &ep])
        .args(["--out", &r_out.to_string_lossy()])
        .args(args)
        .status()
        .unwrap();
    let o = centre.wait_with_output().unwrap();
    assert!(robot.success() && o.status.success(), "split run {args:?} failed");
    figures(&serde_json::from_slice(&o.stdout).expect("JSON summary"), load)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs every configuration `runs` times, interleaved, printing each run and then the
/// medians (p50, p99) and the largest max of each configuration.
fn measure(title: &str, configs: &[(String, Vec<String>)], runs: usize, run: impl Fn(&[&str]) -> Figures) {
    println!("{title}");
    println!(
        "  {:<34} {:>3} {:>7} {:>10} {:>10} {:>10} {:>6}",
        "configuration", "rep", "updates", "p50 µs", "p99 µs", "max µs", "load"
    );
    let mut all: Vec<Vec<Figures>> = vec![Vec::new(); configs.len()];
    for rep in 0..runs {
        for (i, (name, args)) in configs.iter().enumerate() {
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let f = run(&args);
            println!(
                "  {name:<34} {rep:>3} {:>7} {:>10.1} {:>10.1} {:>10.1} {:>6.2}",
                f.updates, f.p50_us, f.p99_us, f.max_us, f.load
            );
            all[i].push(f);
        }
    }
    println!(
        "  {:<34} {:>7} {:>12} {:>12} {:>12} {:>11}",
        "median of the runs", "updates", "p50 µs", "p99 µs", "max µs (max)", "load range"
    );
    for ((name, _), runs) in configs.iter().zip(&all) {
        let pick = |f: fn(&Figures) -> f64| median(runs.iter().map(f).collect());
        let max = runs.iter().map(|f| f.max_us).fold(0.0, f64::max);
        let (lo, hi) = runs
            .iter()
            .fold((f64::MAX, 0.0f64), |(lo, hi), f| (lo.min(f.load), hi.max(f.load)));
        println!(
            "  {name:<34} {:>7} {:>12.1} {:>12.1} {:>12.1} {:>5.2}–{:<5.2}",
            pick(|f| f.updates as f64),
            pick(|f| f.p50_us),
            pick(|f| f.p99_us),
            max,
            lo,
            hi
        );
    }
}

/// `base` with each `--timer` and, where asked, `--realtime`.
fn timers(base: &[&str], which: &[(&str, bool)]) -> Vec<(String, Vec<String>)> {
    which
        .iter()
        .map(|&(timer, realtime)| {
            let mut args: Vec<&str> = base.to_vec();
            args.extend(["--timer", timer]);
            if realtime {
                args.push("--realtime");
            }
            config(
                &format!("{timer}{}", if realtime { " --realtime" } else { "" }),
                &args,
            )
        })
        .collect()
}

fn config(name: &str, args: &[&str]) -> (String, Vec<String>) {
    (name.to_string(), args.iter().map(|s| s.to_string()).collect())
}

fn main() {
    let sections: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let on = |s: &str| sections.is_empty() || sections.iter().any(|a| a == s);
    let runs: usize = std::env::var("STC_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let dir = tempfile::tempdir().unwrap();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("lateness against the scheduled instants; {cpus} cores, {runs} runs of each, interleaved");

    if on("track") {
        let base = [
            "--preset",
            "paper-track",
            "--trigger",
            "periodic:0.01",
            "--speed",
            "4",
        ];
        let which: Vec<(&str, bool)> = [false, true]
            .into_iter()
            .flat_map(|realtime| TIMERS.map(|timer| (timer, realtime)))
            .collect();
        let mut configs = timers(&base, &which);
        let last = (cpus - 1).to_string();
        for timer in ["timerfd-spin", "sleep-spin"] {
            let mut args: Vec<&str> = base.to_vec();
            args.extend(["--timer", timer, "--realtime", "--cpu", &last]);
            configs.push(config(&format!("{timer} --realtime --cpu {last}"), &args));
        }
        measure(
            "paper-track, periodic:0.01, --clock wall --speed 4 (lateness in run time: 4 × wall)",
            &configs,
            runs,
            |a| one_host(dir.path(), a),
        );
    }
    if on("real") {
        let base = ["--preset", "paper-experiment", "--speed", "1"];
        let configs = timers(
            &base,
            &[
                ("waitset", false),
                ("timerfd-spin", false),
                ("timerfd-spin", true),
            ],
        );
        measure(
            "paper-experiment, --clock wall --speed 1 (real time)",
            &configs,
            runs,
            |a| one_host(dir.path(), a),
        );
    }
    if on("split") {
        let base = ["--preset", "paper-experiment", "--speed", "4"];
        let configs = timers(&base, &[("waitset", false), ("timerfd-spin", true)]);
        measure(
            "paper-experiment, --clock wall --speed 4, split over two hosts (Zenoh, 127.0.0.1)",
            &configs,
            runs,
            |a| two_hosts(dir.path(), a),
        );
        measure("the same on one host", &configs, runs, |a| {
            one_host(dir.path(), a)
        });
    }
}
