//! The whole system through `stc run`: five processes over iceoryx2, against the in-process
//! simulator, with the monitor's accounting, the trace and the launcher's supervision.
//!
//! Why this file is long: the whole-system tests share the run/simulate/report harness at the
//! top of the file; each test is short.

use crate::{json, output, read_json, stc};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Processes whose command line mentions `needle` (the run's unique output folder).
pub(crate) fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&raw).replace('\0', " ");
        if cmdline.contains(needle) && pid != std::process::id() {
            found.push((pid, cmdline));
        }
    }
    found
}

/// One `stc run` against `stc simulate` for the same scenario and rule.
fn check_against_simulate(preset: &str, trigger: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_string_lossy().to_string();
    let sim = json(&output(&[
        "simulate",
        "--preset",
        preset,
        "--trigger",
        trigger,
        "--json",
    ]));
    let run = json(&output(&[
        "run",
        "--preset",
        preset,
        "--trigger",
        trigger,
        "--out",
        &out_s,
        "--json",
    ]));
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(run, summary, "stdout and summary.json differ");
    // Every field of the in-process report is equal, floats bit for bit (JSON prints the
    // shortest representation that round-trips, so equal text means equal bits).
    for (key, value) in sim.as_object().unwrap() {
        assert_eq!(&summary[key], value, "{preset} {trigger}: field {key} differs");
    }
    let updates = summary["updates"].as_u64().unwrap();
    assert_eq!(summary["clock"], "sim");
    assert_eq!(summary["uplink_publishes"].as_u64().unwrap(), updates);
    assert_eq!(summary["downlink_publishes"].as_u64().unwrap(), updates);
    assert_eq!(summary["wireless_accesses"].as_u64().unwrap(), 2 * updates);
    assert_eq!(summary["uplink_published_by_plant"].as_u64().unwrap(), updates);
    assert_eq!(
        summary["downlink_published_by_scheduler"].as_u64().unwrap(),
        updates
    );
    assert_eq!(summary["unaccounted_publishes"].as_u64().unwrap(), 0);
    assert!(summary["channel_utilisation"].as_f64().unwrap() > 0.0);
    // Nothing was rejected, nothing restarted; every service reported.
    let rejected = summary["rejected"].as_object().unwrap();
    assert_eq!(rejected.len(), 5, "{rejected:?}");
    assert!(rejected.values().all(|v| v.as_u64() == Some(0)), "{rejected:?}");
    assert_eq!(summary["restarts"], serde_json::json!([]));
    // The trace alone gives the same summary.
    let trace = out.join("trace.mcap");
    let report = json(&output(&["report", &trace.to_string_lossy(), "--json"]));
    assert_eq!(
        report, summary,
        "{preset} {trigger}: stc report differs from summary.json"
    );
    assert!(processes_mentioning(&out_s).is_empty(), "processes left behind");
}

/// Every kind of rule, as the system tests run them.
pub const RULES: [&str; 5] = [
    "lyapunov",
    "periodic:0.1",
    "periodic:1",
    "error:0.25",
    "continuous",
];

#[test]
fn paper_reach_under_every_rule_equals_simulate() {
    for rule in RULES {
        check_against_simulate("paper-reach", rule);
    }
}

#[test]
fn paper_track_under_every_rule_equals_simulate() {
    for rule in RULES {
        check_against_simulate("paper-track", rule);
    }
}

#[test]
fn paper_experiment_under_every_rule_equals_simulate() {
    for rule in RULES {
        check_against_simulate("paper-experiment", rule);
    }
}

/// `stc run` of a scenario file under `rule` reports every field `stc simulate` does, equal,
/// and accounts every publish.
fn run_equals_simulate(scenario: &str, rule: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run").to_string_lossy().into_owned();
    let sim = json(&output(&[
        "simulate",
        "--scenario",
        scenario,
        "--trigger",
        rule,
        "--json",
    ]));
    let run = json(&output(&[
        "run",
        "--scenario",
        scenario,
        "--trigger",
        rule,
        "--out",
        &out,
        "--json",
    ]));
    for (key, value) in sim.as_object().unwrap() {
        assert_eq!(&run[key], value, "{rule}: field {key} differs");
    }
    assert_eq!(run["unaccounted_publishes"].as_u64().unwrap(), 0);
}

#[test]
fn the_realistic_p3dx_plant_runs_identically_through_the_system() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/p3dx-experiment.toml");
    for rule in ["lyapunov", "periodic:0.1", "error:0.5"] {
        run_equals_simulate(scenario, rule);
    }
}

#[test]
fn the_p3dx_prediction_model_and_the_new_rules_run_identically_through_the_system() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/p3dx-predicted.toml");
    for rule in ["iss:0.8:0.03", "decay:0.5", "level:4", "lyapunov", "error:0.5"] {
        run_equals_simulate(scenario, rule);
    }
}

#[test]
fn the_p3dx_prediction_model_and_the_new_rules_run_identically_over_the_lossy_channel() {
    let scenario = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/p3dx-predicted-lossy-channel.toml"
    ));
    for rule in ["iss:0.8:0.03", "decay:0.5", "level:4", "lyapunov"] {
        let s = check_channel_against_simulate(scenario, rule);
        assert!(s["channel"]["retransmissions"].as_u64().unwrap() > 0, "{rule}");
    }
}

#[test]
fn a_sim_run_repeats_identically() {
    let dir = tempfile::tempdir().unwrap();
    let runs: Vec<Value> = (0..2)
        .map(|i| {
            let out = dir.path().join(format!("run{i}"));
            json(&output(&[
                "run",
                "--preset",
                "paper-experiment",
                "--out",
                &out.to_string_lossy(),
                "--json",
            ]))
        })
        .collect();
    assert_eq!(runs[0], runs[1]);
}

fn spawn_run(args: &[&str]) -> Child {
    stc()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("stc starts")
}

fn wait_for_services(needle: &str, count: usize) -> Vec<(u32, String)> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let services: Vec<_> = processes_mentioning(needle)
            .into_iter()
            .filter(|(_, c)| c.contains(" service "))
            .collect();
        if services.len() >= count || Instant::now() > deadline {
            return services;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts `stc run args… --out out` and returns once its five services run (or 20 s have
/// passed) and it has its trace ([`wait_for_trace`]): the launcher, `out` as an argument, and
/// the services found.
fn start_run(out: &Path, args: &[&str]) -> (Child, String, Vec<(u32, String)>) {
    let out_s = out.to_string_lossy().to_string();
    let launcher = spawn_run(&[&["run"], args, &["--out", &out_s]].concat());
    let services = wait_for_services(&out_s, 5);
    wait_for_trace(out);
    (launcher, out_s, services)
}

/// A wall-clock run that would last 80 s.
const WALL_RUN: [&str; 4] = ["--preset", "paper-track", "--clock", "wall"];

/// Waits (at most 20 s) until the run in `out` has its trace: the monitor is built, so the run
/// starts as soon as every service is ready. On a loaded machine the services' processes
/// exist well before that, and a test that acts on the running loop must not act earlier.
pub(crate) fn wait_for_trace(out: &Path) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !out.join("trace.mcap").exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `child`'s exit status, or `None` if it has not exited within `limit` (it is then killed).
fn wait_with_deadline(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    wait_or_describe(child, limit, None).ok()
}

/// The exit status of the launcher of the run whose output folder is `out`, within `limit`.
/// If it hangs: where each thread of the launcher and of every process of the run waits (a
/// hung run says where it hung), once they have all been killed.
fn wait_for_launcher(
    launcher: &mut Child,
    limit: Duration,
    out: &str,
) -> Result<std::process::ExitStatus, String> {
    wait_or_describe(launcher, limit, Some(out))
}

/// `child`'s exit status within `limit`; else it is killed, and with `out` (the run's output
/// folder) so is every process whose command line names it, and the error says where each
/// thread of those waited.
pub(crate) fn wait_or_describe(
    child: &mut Child,
    limit: Duration,
    out: Option<&str>,
) -> Result<std::process::ExitStatus, String> {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return Ok(status);
        }
        if Instant::now() > deadline {
            let Some(out) = out else {
                let _ = child.kill();
                return Err(format!("no exit within {limit:?}"));
            };
            // The launcher's command line names `out`, as the services' do.
            let hung = processes_mentioning(out);
            let described: Vec<String> = hung
                .iter()
                .map(|(pid, cmd)| format!("{pid} {cmd}\n    {}", stc::supervise::threads_of(*pid)))
                .collect();
            for (pid, _) in &hung {
                sigkill(*pid);
            }
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!(
                "the launcher did not exit within {limit:?}; where each thread waited:\n{}",
                described.join("\n")
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_killed_service_stops_the_run_and_the_next_run_works() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed");
    let (mut launcher, out_s, services) = start_run(&out, &WALL_RUN);
    assert_eq!(services.len(), 5, "{services:?}");
    std::thread::sleep(Duration::from_millis(300));
    let (plant, _) = services
        .iter()
        .find(|(_, c)| c.contains("service plant"))
        .expect("plant runs")
        .clone();
    let killed_at = Instant::now();
    unsafe {
        libc::kill(plant as i32, libc::SIGKILL);
    }
    let status = wait_for_launcher(&mut launcher, Duration::from_secs(10), &out_s)
        .unwrap_or_else(|hung| panic!("{hung}"));
    let took = killed_at.elapsed();
    eprintln!("launcher exited {took:?} after SIGKILL of the plant");
    assert!(!status.success());
    assert_eq!(status.code(), Some(1));
    let mut stderr = String::new();
    std::io::Read::read_to_string(launcher.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(
        stderr.contains("service plant was killed by signal 9"),
        "{stderr}"
    );
    // Generous bound against a loaded machine; the launcher checks every 50 ms and gives the
    // others 300 ms to stop (the measured figure is printed above).
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(
        processes_mentioning(&out_s).is_empty(),
        "left behind: {:?}",
        processes_mentioning(&out_s)
    );
    // What was recorded stays readable.
    assert!(out.join("trace.mcap").exists());
    // The next run right after works.
    check_against_simulate("paper-reach", "lyapunov");
}

#[test]
fn sigterm_stops_everything_cleanly_and_finalises_the_trace() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("terminated");
    let (mut launcher, out_s, services) = start_run(&out, &WALL_RUN);
    assert_eq!(services.len(), 5);
    std::thread::sleep(Duration::from_millis(500));
    unsafe {
        libc::kill(launcher.id() as i32, libc::SIGTERM);
    }
    let status = wait_for_launcher(&mut launcher, Duration::from_secs(10), &out_s)
        .unwrap_or_else(|hung| panic!("{hung}"));
    assert!(!status.success());
    assert!(processes_mentioning(&out_s).is_empty());
    // The trace was finished (not truncated): `stc report` reads it.
    let trace = out.join("trace.mcap");
    let o = output(&["report", &trace.to_string_lossy(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn invalid_input_exits_2_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    let mut text = String::from_utf8(output(&["presets", "--show", "paper-reach"]).stdout).unwrap();
    text = text.replace("k_v1 = 0.1", "k_v1 = -0.1");
    std::fs::write(&bad, text).unwrap();
    let out = dir.path().join("never");
    let cases: Vec<Vec<String>> = vec![
        vec!["--scenario".into(), bad.to_string_lossy().into()],
        vec!["--preset".into(), "no-such-preset".into()],
        vec!["--trigger".into(), "periodic:0".into()],
        vec!["--speed".into(), "-3".into()],
        vec!["--clock".into(), "wall".into(), "--timer".into(), "fast".into()],
        vec!["--timer".into(), "sleep".into()],
        vec!["--realtime".into()],
    ];
    for extra in cases {
        let mut args = vec!["run".to_string(), "--out".into(), out.to_string_lossy().into()];
        args.extend(extra.clone());
        let o = stc().args(&args).output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!out.exists(), "{extra:?}: output folder was created");
    }
    // An unwritable output folder.
    let o = output(&[
        "run",
        "--preset",
        "paper-reach",
        "--out",
        "/proc/stc-cannot-write-here",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    // An output folder that already holds a run is never overwritten.
    let done = dir.path().join("done");
    json(&output(&[
        "run",
        "--preset",
        "paper-reach",
        "--out",
        &done.to_string_lossy(),
        "--json",
    ]));
    let before = std::fs::read(done.join("trace.mcap")).unwrap();
    let o = output(&["run", "--preset", "paper-reach", "--out", &done.to_string_lossy()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read(done.join("trace.mcap")).unwrap(), before);
}

/// `stc run --clock wall --speed SPEED ARGS… --json` into a new folder `out`: its summary.
fn wall_run(out: &Path, speed: &str, args: &[&str]) -> Value {
    let out = out.to_string_lossy();
    let mut all = vec![
        "run", "--clock", "wall", "--speed", speed, "--out", &out, "--json",
    ];
    all.extend_from_slice(args);
    json(&output(&all))
}

#[test]
fn a_wall_clock_run_at_speed_20_reports_its_lateness() {
    let dir = tempfile::tempdir().unwrap();
    let out: PathBuf = dir.path().join("wall");
    let run = wall_run(&out, "20", &["--preset", "paper-experiment"]);
    assert_eq!(run["clock"], "wall");
    let lateness = &run["lateness"];
    let updates = run["updates"].as_u64().unwrap();
    assert_eq!(lateness["updates"].as_u64().unwrap(), updates - 1);
    let (p50, p99, max) = (
        lateness["p50_s"].as_f64().unwrap(),
        lateness["p99_s"].as_f64().unwrap(),
        lateness["max_s"].as_f64().unwrap(),
    );
    assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{lateness}");
    assert_eq!(run["unaccounted_publishes"].as_u64().unwrap(), 0);
    assert!(run["phases"]["tracking"]["updates"].as_u64().unwrap() > 0);
    let report = json(&output(&[
        "report",
        &out.join("trace.mcap").to_string_lossy(),
        "--json",
    ]));
    assert_eq!(report, run);
}

#[test]
fn a_periodic_wall_clock_run_keeps_its_grid_and_makes_every_update() {
    // 40 s at 10 ms in 5 s, with the default timer: however late the robot samples, update k
    // is scheduled at k × 10 ms (never 10 ms after the late sample), and waiting for it never
    // makes an update more or fewer. Under SCHED_FIFO (where permitted): on a loaded machine
    // a normal process's last sample can come after the horizon (one update fewer).
    let dir = tempfile::tempdir().unwrap();
    let out: PathBuf = dir.path().join("wall");
    let scenario = crate::fleet::scenario(dir.path(), "paper-track", 40.0, "");
    let run = wall_run(
        &out,
        "8",
        &[
            "--scenario",
            &scenario.to_string_lossy(),
            "--trigger",
            "periodic:0.01",
            "--realtime",
        ],
    );
    assert_eq!(run["updates"].as_u64().unwrap(), 4_000, "{}", run["lateness"]);
    assert_eq!(run["lateness"]["updates"].as_u64().unwrap(), 3_999);
    let times = run["update_times_ns"].as_array().unwrap();
    for (k, t) in times.iter().enumerate() {
        let t = t.as_i64().unwrap();
        assert!(
            t >= k as i64 * 10_000_000,
            "update {k} sampled at {t} ns, before its grid point"
        );
    }
}

#[test]
fn a_self_triggered_wall_clock_run_makes_about_its_simulated_updates_while_the_path_moves() {
    // paper-experiment (Lyapunov rule) at 8 times real time against the same scenario in
    // lockstep. The wall-clock run cannot be identical: each command applies when it reaches
    // the robot, tens of microseconds (times 8 in run time) after the sample it answers,
    // while the prediction assumes it applies at the sample: the runs measured made one
    // more arrival update at the 1 m switch distance. Counted while the path moves: once the eight has ended (67.6 s) and the
    // reference stands still, the rule fires every few milliseconds from some states and not
    // from others, in the simulator too (start 1 cm further away: 623 updates instead of 33;
    // BENCHMARKS.md, "Wall-clock lateness"). Under SCHED_FIFO (where permitted): on a loaded
    // machine a normal process's commands reach the robot milliseconds late, and the rule
    // then fires again and again after the switch (15 more updates beside the other tests).
    let before_end = |run: &serde_json::Value| {
        run["update_times_s"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t.as_f64().unwrap() < PATH_ENDS_S)
            .count() as i64
    };
    let sim = json(&output(&["simulate", "--preset", "paper-experiment", "--json"]));
    let dir = tempfile::tempdir().unwrap();
    let run = wall_run(
        &dir.path().join("wall"),
        "8",
        &["--preset", "paper-experiment", "--realtime"],
    );
    let (expected, got) = (before_end(&sim), before_end(&run));
    assert!(
        (got - expected).abs() <= WALL_UPDATES_TOLERANCE,
        "{got} updates before {PATH_ENDS_S} s on the wall clock, {expected} simulated; lateness {}, update times {}",
        run["lateness"],
        run["update_times_s"]
    );
}

/// How many updates a self-triggered wall-clock run at --speed 8 may make more or fewer than
/// its simulation while the path moves (measured: 0 or 1 more, from the arrival).
const WALL_UPDATES_TOLERANCE: i64 = 2;

/// A little before paper-experiment's eight ends (the switch at 4.8 s, then 62.8 s).
const PATH_ENDS_S: f64 = 67.0;

#[test]
fn two_runs_at_the_same_time_do_not_interfere() {
    let dir = tempfile::tempdir().unwrap();
    let outs: Vec<String> = (0..2)
        .map(|i| dir.path().join(format!("c{i}")).to_string_lossy().into_owned())
        .collect();
    let children: Vec<Child> = outs
        .iter()
        .map(|o| {
            spawn_run(&[
                "run",
                "--preset",
                "paper-track",
                "--trigger",
                "periodic:0.01",
                "--out",
                o,
                "--json",
            ])
        })
        .collect();
    let sim = json(&output(&[
        "simulate",
        "--preset",
        "paper-track",
        "--trigger",
        "periodic:0.01",
        "--json",
    ]));
    for child in children {
        let o = child.wait_with_output().unwrap();
        let run = json(&o);
        assert_eq!(run["updates"], sim["updates"]);
        assert_eq!(run["d_rms_m"], sim["d_rms_m"]);
    }
}

/// Width and height of a PNG, from its IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn figures_come_out_of_a_recorded_trace() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    json(&output(&[
        "run",
        "--preset",
        "paper-reach",
        "--out",
        &out.to_string_lossy(),
        "--json",
    ]));
    let figures = dir.path().join("figures");
    let o = output(&[
        "plot",
        "--trace",
        &out.join("trace.mcap").to_string_lossy(),
        "--out",
        &figures.to_string_lossy(),
        "--format",
        "png",
        "--width",
        "800",
        "--height",
        "600",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let files: Vec<String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(files.len(), 5, "{files:?}");
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        assert!(bytes.len() > 5_000, "{f} is nearly empty");
        assert_eq!(png_size(&bytes), (800, 600), "{f}");
    }
}

#[test]
fn a_silent_remote_centre_makes_the_plant_stop_the_robot() {
    let dir = tempfile::tempdir().unwrap();
    // Half the horizon (40 s, 5 s at 8×): the updates after the freeze come in its first 30 s.
    let scenario = crate::fleet::scenario(
        dir.path(),
        "paper-reach",
        40.0,
        "\n[plant]\nsafety_timeout_s = 0.3\n",
    );
    // paper-reach samples at 0, 7.24, 17.28 and 27.14 s: at 8× that is 0, 0.91, 2.16, 3.39 s.
    let scenario = scenario.to_string_lossy();
    let wall = ["--clock", "wall", "--speed", "8"];
    let args = [&["--scenario", &scenario, "--json"][..], &wall].concat();
    let (launcher, _, services) = start_run(&dir.path().join("run"), &args);
    let (scheduler, _) = services
        .iter()
        .find(|(_, c)| c.contains("service scheduler"))
        .expect("scheduler")
        .clone();
    // Freeze the remote centre after the first command, past the second sample, then resume.
    std::thread::sleep(Duration::from_millis(400));
    unsafe {
        libc::kill(scheduler as i32, libc::SIGSTOP);
    }
    std::thread::sleep(Duration::from_millis(1200));
    unsafe {
        libc::kill(scheduler as i32, libc::SIGCONT);
    }
    let o = launcher.wait_with_output().unwrap();
    let run = json(&o);
    assert_eq!(run["safety_stops"].as_u64().unwrap(), 1, "{run}");
    assert_eq!(run["unaccounted_publishes"].as_u64().unwrap(), 0);
    // The run went on after the remote centre came back.
    assert!(run["updates"].as_u64().unwrap() >= 3, "{run}");
}

/// A sim run long enough to kill a service in the middle of it once [`wait_for_progress`] has
/// seen its loop run: 7 200 updates, ~0.3 s of loop on an idle 2-core machine. Its trace (6.3
/// MB, mostly the 1 kHz ground truth) grows with simulated time, so the 256 KiB of progress
/// come ~3 s into its 72 s.
const LONG_RUN: [&str; 4] = ["--preset", "paper-experiment", "--trigger", "periodic:0.01"];

/// Returns once the run writing into `out` is in its loop: its trace has grown by 256 KiB
/// since first seen (a few hundred updates). Killing on progress rather than after a fixed
/// delay lands inside a short run on a fast machine and inside the loop on a loaded one.
fn wait_for_progress(out: &Path) {
    wait_for_trace(out);
    let trace = out.join("trace.mcap");
    let size = || std::fs::metadata(&trace).map(|m| m.len()).unwrap_or(0);
    let first = size();
    let deadline = Instant::now() + Duration::from_secs(20);
    while size() < first + 256 * 1024 {
        assert!(
            Instant::now() < deadline,
            "{}: no progress in 20 s ({} bytes)",
            trace.display(),
            size()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The uninterrupted long run's summary (run once, shared by the restart tests).
fn uninterrupted() -> &'static Value {
    static SUMMARY: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    SUMMARY.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("reference");
        let mut args = vec!["run"];
        args.extend(LONG_RUN);
        let out_s = out.to_string_lossy().to_string();
        args.extend(["--out", &out_s, "--json"]);
        json(&output(&args))
    })
}

fn pid_of(services: &[(u32, String)], service: &str) -> u32 {
    services
        .iter()
        .find(|(_, c)| c.contains(&format!("service {service} ")))
        .unwrap_or_else(|| panic!("{service} not running: {services:?}"))
        .0
}

fn sigkill(pid: u32) {
    unsafe {
        libc::kill(pid as i32, libc::SIGKILL);
    }
}

/// Starts the long run with `extra` arguments, SIGKILLs `victim` once the loop runs, and
/// returns the launcher's output, the output folder (kept in `dir`).
fn run_killing(dir: &Path, victim: &str, extra: &[&str]) -> (Output, PathBuf) {
    let out = dir.join("run");
    let (launcher, out_s, services) = start_run(&out, &[&LONG_RUN[..], &["--json"], extra].concat());
    assert_eq!(services.len(), 5, "{services:?}");
    wait_for_progress(&out);
    sigkill(pid_of(&services, victim));
    let o = wait_for_output(launcher, Duration::from_secs(60), &out_s);
    assert!(
        processes_mentioning(&out_s).is_empty(),
        "left behind: {:?}",
        processes_mentioning(&out_s)
    );
    (o, out)
}

/// The launcher's output once it exits, within `limit` ([`output_within`]).
fn wait_for_output(child: Child, limit: Duration, out: &str) -> Output {
    output_within(child, limit, "the launcher", Some(out))
}

/// A child whose stdout and stderr are read from when it is wrapped, as it runs: however much
/// it writes, it never blocks on a full pipe while the test waits on something else.
pub(crate) struct Drained {
    child: Child,
    stdout: std::thread::JoinHandle<Vec<u8>>,
    stderr: std::thread::JoinHandle<Vec<u8>>,
}

impl Drained {
    /// Starts `command` without stdin, its stdout and stderr read as it runs.
    pub(crate) fn spawn(command: &mut Command) -> Drained {
        command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
            .into()
    }
}

impl From<Child> for Drained {
    fn from(mut child: Child) -> Self {
        fn read(pipe: Option<impl std::io::Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
            std::thread::spawn(move || {
                let mut v = Vec::new();
                if let Some(mut pipe) = pipe {
                    pipe.read_to_end(&mut v).unwrap();
                }
                v
            })
        }
        let stdout = read(child.stdout.take());
        let stderr = read(child.stderr.take());
        Drained {
            child,
            stdout,
            stderr,
        }
    }
}

impl std::ops::Deref for Drained {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.child
    }
}

impl std::ops::DerefMut for Drained {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.child
    }
}

/// `child`'s output once it exits, within `limit`. If it is still running then:
/// [`wait_or_describe`] kills it (and, with `out`, every process whose command line names
/// `out`), and this panics naming `what`, where each process waited, and the child's stderr.
pub(crate) fn output_within(
    child: impl Into<Drained>,
    limit: Duration,
    what: &str,
    out: Option<&str>,
) -> Output {
    let Drained {
        mut child,
        stdout,
        stderr,
    } = child.into();
    let status = wait_or_describe(&mut child, limit, out);
    let stderr = stderr.join().unwrap();
    let status = status.unwrap_or_else(|hung| {
        panic!(
            "{what} still running after {limit:?}: {hung}\nits stderr:\n{}",
            String::from_utf8_lossy(&stderr)
        )
    });
    Output {
        status,
        stdout: stdout.join().unwrap(),
        stderr,
    }
}

/// A run whose `victim` was killed and restarted equals the uninterrupted run, field for
/// field, except for the restart it records.
fn check_restart_is_exact(victim: &str) {
    let reference = uninterrupted();
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = run_killing(
        dir.path(),
        victim,
        &["--restart", "on-failure", "--max-restarts", "2"],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    let run = json(&o);
    assert!(
        stderr.contains(&format!(
            "service {victim} was killed by signal 9 (SIGKILL) mid-run: restarting it (restart 1 of 2)"
        )),
        "{stderr}"
    );
    let restarts = run["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{run}");
    assert_eq!(restarts[0]["service"], victim);
    assert_eq!(restarts[0]["signal"], 9);
    let t = restarts[0]["t_sim_s"].as_f64().unwrap();
    assert!(t > 0.0 && t < 72.0, "the kill landed outside the loop: {t} s");
    for (key, value) in reference.as_object().unwrap() {
        if key != "restarts" {
            assert_eq!(&run[key], value, "kill of {victim}: field {key} differs");
        }
    }
    assert_eq!(read_json(&out.join("summary.json")), run);
    let report = json(&output(&[
        "report",
        &out.join("trace.mcap").to_string_lossy(),
        "--json",
    ]));
    assert_eq!(report, run, "stc report differs from summary.json");
}

#[test]
fn a_killed_controller_is_restarted_and_the_run_is_exactly_the_uninterrupted_one() {
    check_restart_is_exact("controller");
}

#[test]
fn a_killed_scheduler_is_restarted_and_the_run_is_exactly_the_uninterrupted_one() {
    check_restart_is_exact("scheduler");
}

#[test]
fn a_killed_trajectory_generator_is_restarted_and_the_run_is_exactly_the_uninterrupted_one() {
    check_restart_is_exact("trajectory");
}

#[test]
fn restart_never_and_unrestartable_services_end_the_run() {
    // `--restart never` (the default, spelled out): today's behaviour.
    let dir = tempfile::tempdir().unwrap();
    let (o, _) = run_killing(dir.path(), "controller", &["--restart", "never"]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("service controller was killed by signal 9"),
        "{stderr}"
    );
    assert!(!stderr.contains("restarting"), "{stderr}");
    // The plant is the robot: never restarted, and the message says why.
    let dir = tempfile::tempdir().unwrap();
    let (o, _) = run_killing(dir.path(), "plant", &["--restart", "on-failure"]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("service plant was killed by signal 9") && stderr.contains("the plant is the robot"),
        "{stderr}"
    );
}

#[test]
fn exceeding_max_restarts_ends_the_run_with_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let restart = ["--restart", "on-failure", "--max-restarts", "1"];
    let (launcher, out_s, services) = start_run(&out, &[&LONG_RUN[..], &restart].concat());
    wait_for_progress(&out);
    let first = pid_of(&services, "controller");
    sigkill(first);
    // Wait for its replacement, then kill that one too.
    let deadline = Instant::now() + Duration::from_secs(20);
    let second = loop {
        let now = processes_mentioning(&out_s);
        if let Some((pid, _)) = now
            .iter()
            .find(|(p, c)| *p != first && c.contains("service controller ") && c.contains("--rejoin"))
        {
            break *pid;
        }
        assert!(Instant::now() < deadline, "no restarted controller: {now:?}");
        std::thread::sleep(Duration::from_millis(5));
    };
    // Once the loop runs again (the replacement has re-joined), well before its end: a fixed
    // delay here outlasted the rest of the short run on a fast machine.
    wait_for_progress(&out);
    sigkill(second);
    let o = wait_for_output(launcher, Duration::from_secs(30), &out_s);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("service controller was killed by signal 9 (SIGKILL) after 1 restart (--max-restarts 1): giving up"),
        "{stderr}"
    );
    assert!(
        processes_mentioning(&out_s).is_empty(),
        "{:?}",
        processes_mentioning(&out_s)
    );
}

#[test]
fn a_corrupt_message_is_counted_as_rejected_in_the_summary() {
    use ipc_types::messages::{Header, Wake};
    use stc_runtime::{create_node, Counters, TopicPublisher};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (launcher, out_s, services) = start_run(&out, &[&LONG_RUN[..], &["--json"]].concat());
    let cmdline = &services[0].1;
    let run_id = cmdline
        .split_whitespace()
        .skip_while(|a| *a != "--run-id")
        .nth(1)
        .expect("--run-id")
        .to_string();
    // Once the loop runs, as the kill tests do: a wake-up published before the controller
    // subscribes would reach nobody.
    wait_for_progress(&out);
    // A wake-up with a NaN pose on the run's wake topic, from a process of our own.
    let ns = ipc_types::topic::Namespace::new(run_id.clone(), 0).unwrap();
    let node = create_node(&format!("stc-test-injector-{run_id}")).unwrap();
    let mut wakes = TopicPublisher::<Wake>::open(&node, &ns, Counters::new()).unwrap();
    wakes
        .publish(Wake {
            header: Header::at(0),
            update_index: 1,
            x: f64::NAN,
            ..Default::default()
        })
        .unwrap();
    let o = wait_for_output(launcher, Duration::from_secs(60), &out_s);
    let run = json(&o);
    assert_eq!(run["rejected"]["controller"], 1, "{run}");
    for other in ["trajectory", "plant", "scheduler", "monitor"] {
        assert_eq!(run["rejected"][other], 0, "{other}: {run}");
    }
    // The run itself is unaffected.
    assert_eq!(run["updates"], uninterrupted()["updates"]);
    let report = json(&output(&[
        "report",
        &out.join("trace.mcap").to_string_lossy(),
        "--json",
    ]));
    assert_eq!(report, run);
}

/// `stc run ARGS`, its stdout in a file (a long summary cannot fill a pipe), within `limit`:
/// `None` if it had not ended by then (it is killed).
fn run_within(args: &[&str], limit: Duration) -> Option<Output> {
    let dir = tempfile::tempdir().unwrap();
    let (out_path, err_path) = (dir.path().join("stdout"), dir.path().join("stderr"));
    let mut child = stc()
        .args(args)
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("stc starts");
    let status = wait_with_deadline(&mut child, limit)?;
    Some(Output {
        status,
        stdout: std::fs::read(&out_path).unwrap(),
        stderr: std::fs::read(&err_path).unwrap(),
    })
}

/// A scenario file: a preset with a `[channel]` section appended.
fn with_channel(dir: &Path, preset: &str, channel: &str) -> PathBuf {
    let mut text = String::from_utf8(output(&["presets", "--show", preset]).stdout).unwrap();
    assert!(!text.contains("[channel]"));
    text.push_str(channel);
    let path = dir.join(format!("{preset}-channel.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// One `stc run` of a `[channel]` scenario against `stc simulate`: every field of the report
/// equal (the channel statistics included), every transmission (retransmissions, lost ones
/// and duplicate copies included) one access the monitor saw, and the trace replays to the
/// same summary. Returns the summary.
fn check_channel_against_simulate(scenario: &Path, trigger: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_string_lossy().to_string();
    let scenario = scenario.to_string_lossy().to_string();
    let sim = json(&output(&[
        "simulate",
        "--scenario",
        &scenario,
        "--trigger",
        trigger,
        "--json",
    ]));
    let args = [
        "run",
        "--scenario",
        &scenario,
        "--trigger",
        trigger,
        "--out",
        &out_s,
        "--json",
    ];
    let o = run_within(&args, Duration::from_secs(600))
        .unwrap_or_else(|| panic!("{scenario} {trigger}: the run did not end (deadlock?)"));
    let run = json(&o);
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(run, summary, "stdout and summary.json differ");
    for (key, value) in sim.as_object().unwrap() {
        assert_eq!(&summary[key], value, "{scenario} {trigger}: field {key} differs");
    }
    let ch = &summary["channel"];
    let n = |v: &Value| v.as_u64().unwrap();
    let (up, down) = (n(&ch["uplink_transmissions"]), n(&ch["downlink_transmissions"]));
    assert_eq!(n(&summary["uplink_publishes"]), up);
    assert_eq!(n(&summary["downlink_publishes"]), down);
    assert_eq!(n(&summary["wireless_accesses"]), up + down);
    assert_eq!(n(&summary["uplink_published_by_plant"]), up);
    assert_eq!(n(&summary["downlink_published_by_scheduler"]), down);
    assert_eq!(n(&summary["unaccounted_publishes"]), 0);
    // Every update is one delivered measurement and one command; every loss but possibly the
    // last (whose timeout reaches the horizon) is followed by one retransmission.
    let updates = n(&summary["updates"]);
    let lost = n(&ch["uplink_lost"]) + n(&ch["downlink_lost"]);
    assert!(down >= updates && updates >= n(&ch["downlink_lost"]), "{ch}");
    let retransmissions = n(&ch["retransmissions"]);
    assert!(retransmissions == lost || retransmissions + 1 == lost, "{ch}");
    // Accesses: a measurement per update, per uplink loss and possibly one too late for any
    // command, a command per update, and every duplicate copy.
    let extra = (up + down).checked_sub(2 * updates + n(&ch["uplink_lost"]) + n(&ch["duplicates"]));
    assert!(matches!(extra, Some(0 | 1)), "{ch}");
    let trace = out.join("trace.mcap");
    let report = json(&output(&["report", &trace.to_string_lossy(), "--json"]));
    assert_eq!(report, summary, "{trigger}: stc report differs from summary.json");
    assert!(processes_mentioning(&out_s).is_empty(), "processes left behind");
    summary
}

#[test]
fn the_lossy_channel_scenario_runs_identically_through_the_system() {
    let scenario = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/p3dx-lossy-channel.toml"
    ));
    for rule in ["lyapunov", "error:0.5", "periodic:0.1"] {
        let s = check_channel_against_simulate(scenario, rule);
        let ch = &s["channel"];
        // 20 % loss each way: losses and retransmissions happen (and were matched above).
        assert!(ch["uplink_lost"].as_u64().unwrap() > 0, "{rule}: {ch}");
        assert!(ch["downlink_lost"].as_u64().unwrap() > 0, "{rule}: {ch}");
        assert!(ch["retransmissions"].as_u64().unwrap() > 0, "{rule}: {ch}");
    }
}

#[test]
fn a_bursty_duplicating_channel_without_compensation_runs_identically() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = with_channel(
        dir.path(),
        "paper-experiment",
        r#"
[channel]
compensate_delay = false
seed = 5

[channel.uplink]
delay_s = 0.004
jitter_s = 0.003
duplicate_p = 0.1

[channel.uplink.loss]
kind = "gilbert-elliott"
p_good_to_bad = 0.1
p_bad_to_good = 0.3
loss_good = 0.02
loss_bad = 0.7

[channel.downlink]
delay_s = 0.002
jitter_s = 0.001
duplicate_p = 0.1

[channel.downlink.loss]
kind = "independent"
p = 0.15
"#,
    );
    for rule in ["lyapunov", "error:0.25", "periodic:1"] {
        let s = check_channel_against_simulate(&scenario, rule);
        let ch = &s["channel"];
        assert!(ch["uplink_lost"].as_u64().unwrap() > 0, "{rule}: {ch}");
        assert!(ch["duplicates"].as_u64().unwrap() > 0, "{rule}: {ch}");
    }
}

#[test]
fn a_dead_link_ends_the_run_at_the_horizon_without_deadlock() {
    let dir = tempfile::tempdir().unwrap();
    let dead = |direction: &str, other: &str| {
        format!(
            "\n[channel]\nseed = 1\n\n[channel.{direction}]\ndelay_s = 0.005\n\n[channel.{direction}.loss]\nkind = \"independent\"\np = 1.0\n\n[channel.{other}]\ndelay_s = 0.005\n"
        )
    };
    // Nothing gets through the uplink: no update at all, the robot resends every timeout.
    let up = with_channel(dir.path(), "paper-reach", &dead("uplink", "downlink"));
    let s = check_channel_against_simulate(&up, "lyapunov");
    let ch = &s["channel"];
    assert_eq!(s["updates"].as_u64().unwrap(), 0);
    assert_eq!(ch["downlink_transmissions"].as_u64().unwrap(), 0);
    assert_eq!(ch["uplink_lost"], ch["uplink_transmissions"]);
    assert!(ch["uplink_transmissions"].as_u64().unwrap() > 1000, "{ch}");
    // Every command is lost: updates are made, none reaches the robot.
    let sub = tempfile::tempdir().unwrap();
    let down = with_channel(sub.path(), "paper-reach", &dead("downlink", "uplink"));
    let s = check_channel_against_simulate(&down, "periodic:1");
    let ch = &s["channel"];
    assert!(s["updates"].as_u64().unwrap() > 0);
    assert_eq!(ch["downlink_lost"], ch["downlink_transmissions"]);
}

#[test]
fn a_channel_scenario_on_the_wall_clock_exits_2_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = output(&[
        "run",
        "--scenario",
        concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/p3dx-lossy-channel.toml"),
        "--clock",
        "wall",
        "--out",
        &out.to_string_lossy(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[channel]"));
    assert!(!out.exists(), "output folder was created");
}
