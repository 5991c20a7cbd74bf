//! `cargo bench --bench cross_host`: a run split over two hosts (`stc run --role`, Zenoh over
//! 127.0.0.1) against the same run on one host, interleaved in one bench run.
//!
//! 1. One whole sim run (`paper-reach` unless `STC_BENCH_PRESET`), split against one host:
//!    wall time per run, median and min of `STC_BENCH_RUNS` (default 5) each.
//! 2. Per update on the wall clock (`paper-experiment --clock wall --speed 4`, split): the
//!    link's round trip (measurement sent → its command received, robot clock), uplink and
//!    downlink delay p50 / p99 / max from the `link` section of the centre's summary.json;
//!    against the one-host run's lateness figures.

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
    let out = dir.join(format!("one-{}", rand_suffix()));
    let start = Instant::now();
    let o = stc()
        .args(["run", "--out", &out.to_string_lossy(), "--json"])
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    start.elapsed()
}

fn split(dir: &Path, args: &[&str]) -> (Duration, std::path::PathBuf) {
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
        .stderr(Stdio::null())
        .output()
        .unwrap();
    let c_status = c.wait().unwrap();
    assert!(r.status.success() && c_status.success(), "split run failed");
    (start.elapsed(), c_out)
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
}
