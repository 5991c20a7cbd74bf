//! A run split over two hosts: `stc run --role centre --listen …` and `stc run --role robot
//! --connect …`, two launchers with their own run ids (so separate iceoryx2 name spaces, no
//! shared memory between them), linked by Zenoh over 127.0.0.1.
//!
//! Why this file is long: one test per property of the split run (equal to one host, each
//! kind of bad input, each host lost, the link's figures, the delay compensation, the Python
//! robot) and the helpers that start the two launchers.

use crate::system::{output_within, Drained};
use crate::{read_json, stc, stderr};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A port free on 127.0.0.1 just now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `stc args…`, its output read as it runs.
fn spawn(args: &[&str]) -> Drained {
    Drained::spawn(stc().args(args))
}

/// The trace's records, without what names the run (its id) or the wall clock (logs).
fn records(trace: &Path) -> stc_trace::Trace {
    let mut t = stc_trace::read_trace(trace).unwrap();
    if let Some(run) = t.run.as_mut() {
        run.run_id.clear();
    }
    t.logs.clear();
    t.message_counts.remove("/log");
    t
}

/// The arguments of `stc run` as the centre listening at `endpoint` (`role` "centre") or as a
/// robot host connecting to it ("robot"), writing into `out`, with `args`.
fn host_args<'a>(role: &'a str, endpoint: &'a str, out: &'a str, args: &[&'a str]) -> Vec<&'a str> {
    let flag = if role == "centre" { "--listen" } else { "--connect" };
    [&["run", "--role", role, flag, endpoint, "--out", out][..], args].concat()
}

/// The centre and the robot hosts of one run, started together (one robot host per entry of
/// `robot_hosts`, with its own extra arguments); their outputs.
fn split_run(dir: &Path, run_args: &[&str], robot_hosts: &[&[&str]]) -> (Output, Vec<Output>, PathBuf) {
    split_run_with(dir, run_args, &[], robot_hosts)
}

/// [`split_run`] with arguments for the centre alone.
fn split_run_with(
    dir: &Path,
    run_args: &[&str],
    centre_args: &[&str],
    robot_hosts: &[&[&str]],
) -> (Output, Vec<Output>, PathBuf) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("centre");
    let out_s = out.to_string_lossy().to_string();
    let centre = host_args(
        "centre",
        &endpoint,
        &out_s,
        &[&["--json"], run_args, centre_args].concat(),
    );
    let robot_outs: Vec<String> = (0..robot_hosts.len())
        .map(|i| dir.join(format!("robot{i}")).to_string_lossy().to_string())
        .collect();
    let c = spawn(&centre);
    let robots: Vec<Drained> = robot_hosts
        .iter()
        .zip(&robot_outs)
        .map(|(extra, robot_out)| {
            spawn(&host_args(
                "robot",
                &endpoint,
                robot_out,
                &[run_args, extra].concat(),
            ))
        })
        .collect();
    let r = robots
        .into_iter()
        .zip(&robot_outs)
        .enumerate()
        .map(|(i, (r, o))| output_within(r, Duration::from_secs(120), &format!("robot host {i}"), Some(o)))
        .collect();
    let c = output_within(c, Duration::from_secs(120), "the centre", Some(&out_s));
    (c, r, out)
}

/// summary.json as the monitor writes it, of a JSON value.
fn summary_bytes(v: &Value) -> Vec<u8> {
    stc_tasks::monitor::summary_text(v).unwrap().into_bytes()
}

/// The `link` section of a split run's summary, checked: every frame accepted, and each
/// delay either not measured (null) or measured for at most `measurements` updates with
/// p50 ≤ p99 ≤ max. Returns how many updates each of uplink, downlink and round trip has.
fn check_link_section(summary: &Value, measurements: u64) -> [u64; 3] {
    let link = &summary["link"];
    assert!(link.is_object(), "no link section: {summary}");
    check_link(link, measurements)
}

/// The link's figures of a split run in simulated time: the bridge's report beside the
/// summary (which stays the run's own), checked as [`check_link_section`] does.
fn check_link_report(dir: &Path, measurements: u64) -> [u64; 3] {
    check_link(&read_json(&dir.join("link.json")), measurements)
}

fn check_link(link: &Value, measurements: u64) -> [u64; 3] {
    assert_eq!(link["refused_frames"], 0, "{link}");
    assert_eq!(link["not_relayed"], 0, "{link}");
    let mut counts = [0; 3];
    for (i, key) in ["uplink_delay", "downlink_delay", "round_trip"]
        .into_iter()
        .enumerate()
    {
        let s = &link[key];
        if s.is_null() {
            continue;
        }
        let n = s["updates"].as_u64().unwrap_or_else(|| panic!("{key}: {s}"));
        assert!(
            (1..=measurements).contains(&n),
            "{key}: {n} of {measurements}: {s}"
        );
        let q = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{key}.{k}: {s}"));
        assert!(q("p50_s") <= q("p99_s") && q("p99_s") <= q("max_s"), "{key}: {s}");
        counts[i] = n;
    }
    if counts[2] > 0 {
        assert!(link["round_trip"]["p50_s"].as_f64().unwrap() > 0.0, "{link}");
    }
    // The offset's uncertainty is stated exactly when a one-way delay was measured.
    let u = &link["offset_uncertainty_s"];
    assert_eq!(u.is_null(), counts[0] + counts[1] == 0, "{link}");
    assert!(
        u.is_null() || u.as_f64().is_some_and(|u| u.is_finite() && u >= 0.0),
        "{link}"
    );
    counts
}

fn one_host(dir: &Path, run_args: &[&str]) -> PathBuf {
    let out = dir.join("one");
    let out_s = out.to_string_lossy().to_string();
    let mut args = vec!["run", "--out", &out_s, "--json"];
    args.extend(run_args);
    let o = stc().args(&args).output().unwrap();
    assert!(o.status.success(), "one host: {}", stderr(&o));
    out
}

/// The two traces hold the same records; on a difference, names the first record that
/// differs instead of printing both traces.
fn assert_same_records(a: &stc_trace::Trace, b: &stc_trace::Trace) {
    fn first_difference<T: PartialEq + std::fmt::Debug>(what: &str, a: &[T], b: &[T]) {
        if let Some(i) = (0..a.len().max(b.len())).find(|&i| a.get(i) != b.get(i)) {
            panic!(
                "{what}: {} records on one host, {} split; the first difference, record {i}:\n  one host: {:?}\n  split:    {:?}",
                a.len(),
                b.len(),
                a.get(i),
                b.get(i)
            );
        }
    }
    assert_eq!(a.run, b.run, "the run record differs");
    assert_eq!(a.robots.len(), b.robots.len(), "robots");
    for (ra, rb) in a.robots.iter().zip(&b.robots) {
        first_difference("plans", &ra.plans, &rb.plans);
        first_difference("measurements", &ra.measurements, &rb.measurements);
        first_difference("commands", &ra.commands, &rb.commands);
        first_difference("controller", &ra.controller, &rb.controller);
        first_difference("predictions", &ra.predictions, &rb.predictions);
        first_difference("ground truth", &ra.ground_truth, &rb.ground_truth);
        first_difference("robot poses", &ra.robot_poses, &rb.robot_poses);
        first_difference("reference poses", &ra.reference_poses, &rb.reference_poses);
    }
    first_difference("channel load", &a.channel_load, &b.channel_load);
    first_difference("medium log", &a.medium_log, &b.medium_log);
    assert_eq!(a.summary, b.summary, "the stored summary differs");
    assert_eq!(a.message_counts, b.message_counts, "message counts");
    assert_eq!(a, b, "the trace's records differ");
}

fn check_split_equals_one_host(run_args: &[&str]) {
    check_split_over_hosts_equals_one_host(run_args, &[&[]]);
}

/// A sim run split over the centre and `robot_hosts` equals the one-host run: summary.json
/// byte for byte, and the trace's records; the link's wall-clock delays, which only a split
/// run has, are in link.json beside it.
fn check_split_over_hosts_equals_one_host(run_args: &[&str], robot_hosts: &[&[&str]]) {
    let dir = tempfile::tempdir().unwrap();
    let one = one_host(dir.path(), run_args);
    let (c, robots, split) = split_run(dir.path(), run_args, robot_hosts);
    assert!(c.status.success(), "centre: {}", stderr(&c));
    for (i, r) in robots.iter().enumerate() {
        assert!(r.status.success(), "robot host {i}: {}", stderr(r));
        assert!(stderr(r).contains("the centre ended the run"), "{}", stderr(r));
        // A robot host keeps no record.
        assert!(!dir.path().join(format!("robot{i}/summary.json")).exists());
    }
    let summary = read_json(&split.join("summary.json"));
    // What the centre printed is its summary.json.
    let printed: Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(printed, summary);
    let (a, b) = (
        records(&one.join("trace.mcap")),
        records(&split.join("trace.mcap")),
    );
    assert!(!a.robots.is_empty() && !a.robots[0].measurements.is_empty());
    assert_same_records(&a, &b);
    // The link's figures: what the bridge measured of the real transport, each well defined,
    // in a file of their own in simulated time, so that the summary stays the run's.
    let measurements: u64 = b.robots.iter().map(|r| r.measurements.len() as u64).sum();
    check_link_report(&split, measurements);
    assert!(summary.get("link").is_none(), "{summary}");
    assert_eq!(
        std::fs::read(one.join("summary.json")).unwrap(),
        summary_bytes(&summary),
        "summary.json differs"
    );
}

#[test]
fn a_sim_run_split_over_two_hosts_equals_the_one_host_run_bit_for_bit() {
    check_split_equals_one_host(&["--preset", "paper-reach"]);
}

#[test]
fn a_periodic_run_split_over_two_hosts_equals_the_one_host_run() {
    check_split_equals_one_host(&["--preset", "paper-experiment", "--trigger", "periodic:0.1"]);
}

#[test]
fn a_fleet_split_over_two_hosts_equals_the_one_host_fleet() {
    check_split_equals_one_host(&["--preset", "paper-reach", "--robots", "2"]);
}

#[test]
fn a_wall_clock_split_run_has_the_links_delays_in_its_summary() {
    let dir = tempfile::tempdir().unwrap();
    let run_args = [
        "--preset",
        "paper-experiment",
        "--trigger",
        "periodic:0.1",
        "--clock",
        "wall",
        "--speed",
        "20",
    ];
    let (c, robots, split) = split_run(dir.path(), &run_args, &[&[]]);
    assert!(c.status.success(), "centre: {}", stderr(&c));
    assert!(robots[0].status.success(), "robot host: {}", stderr(&robots[0]));
    let summary = read_json(&split.join("summary.json"));
    assert!(summary.get("end_reason").is_none(), "{summary}");
    let printed: Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(printed, summary);
    let measurements = summary["uplink_publishes"].as_u64().unwrap();
    let [up, down, rtt] = check_link_section(&summary, measurements);
    // The clock offset is estimated before the run starts: (nearly) every update is measured.
    for (what, n) in [("uplink", up), ("downlink", down), ("round trip", rtt)] {
        assert!(
            n * 10 >= measurements * 9,
            "{what}: {n} of {measurements} updates measured"
        );
    }
    eprintln!("link: {}", summary["link"]);
}

#[test]
fn with_measured_delay_compensation_each_command_applies_from_the_instant_its_law_was_computed_for() {
    let dir = tempfile::tempdir().unwrap();
    let speed = 20.0;
    let run_args = ["--preset", "paper-experiment", "--clock", "wall", "--speed", "20"];
    let (c, robots, split) = split_run_with(
        dir.path(),
        &run_args,
        &["--compensate-delay", "measured", "--delay-margin", "0.001"],
        &[&[]],
    );
    assert!(c.status.success(), "centre: {}", stderr(&c));
    assert!(robots[0].status.success(), "robot host: {}", stderr(&robots[0]));
    let summary = read_json(&split.join("summary.json"));
    let updates = summary["updates"].as_u64().unwrap();
    let comp = &summary["link"]["compensation"];
    assert_eq!(comp["margin_s"], 0.001, "{comp}");
    let decided = comp["bound"]["updates"].as_u64().unwrap_or(0);
    assert!(
        decided >= 1 && decided <= updates,
        "{decided} of {updates}: {comp}"
    );
    let (max_bound, exceeded) = (
        comp["bound"]["max_s"].as_f64().unwrap(),
        comp["exceeded"].as_u64().unwrap(),
    );
    assert!(exceeded <= decided, "{comp}");
    assert!(
        comp["bound"]["p50_s"].as_f64().unwrap() >= 0.001,
        "the margin at least: {comp}"
    );
    // In the record: the compensated commands apply from t_k + bound (run time: the link's
    // bound × --speed), at least the margin ahead.
    let trace = stc_trace::read_trace(split.join("trace.mcap")).unwrap();
    let commands = &trace.robots[0].commands;
    assert_eq!(commands.len() as u64, updates);
    let mut compensated = 0;
    for c in commands {
        let ahead = c.apply_from_ns - c.t_k_ns;
        assert!(c.t_next_ns >= c.apply_from_ns, "{c:?}");
        if ahead > 0 {
            compensated += 1;
            let ahead_s = ahead as f64 / 1e9 / speed;
            assert!(
                (0.001 - 1e-9..=max_bound + 1e-9).contains(&ahead_s),
                "{ahead_s} s ahead, the bound at most {max_bound} s: {c:?}"
            );
        } else {
            // Decided as sampled: the first update (no ping of the link's clock exchange had
            // come back), or one whose bound would have reached past the horizon.
            let horizon_s = summary["duration_s"].as_f64().unwrap();
            assert!(
                c.update_index == 0 || c.t_k_ns as f64 / 1e9 + max_bound * speed >= horizon_s,
                "update {} decided as sampled at {} s: {comp}",
                c.update_index,
                c.t_k_ns as f64 / 1e9
            );
        }
    }
    assert_eq!(compensated, decided);
    eprintln!("compensation: {comp}, {updates} updates");
}

#[test]
fn delay_compensation_where_it_cannot_apply_exits_2() {
    let wall = "--clock wall";
    for (args, needs) in [
        ("--compensate-delay measured".to_string(), "--clock wall only"),
        (
            format!("{wall} --compensate-delay measured"),
            "needs --role centre",
        ),
        (
            format!("{wall} --role robot --connect tcp/127.0.0.1:1 --compensate-delay 0.01"),
            "the centre's",
        ),
        (
            format!("{wall} --compensate-delay 0.01 --delay-margin 0.001"),
            "measured only",
        ),
        (format!("{wall} --delay-margin 0.001"), "give that too"),
        (format!("{wall} --compensate-delay=-1"), "--compensate-delay"),
        (format!("{wall} --compensate-delay soon"), "--compensate-delay"),
        (
            format!(
                "{wall} --role centre --listen tcp/127.0.0.1:1 --compensate-delay measured --delay-margin NaN"
            ),
            "--delay-margin must be",
        ),
    ] {
        assert_refused(&args.split_whitespace().collect::<Vec<_>>(), needs);
    }
}

#[test]
fn a_fleet_with_one_robot_host_per_robot_equals_the_one_host_fleet() {
    check_split_over_hosts_equals_one_host(
        &["--preset", "paper-reach", "--robots", "2"],
        &[&["--robot-ids", "0"], &["--robot-ids", "1"]],
    );
}

/// `stc run --preset paper-reach ARGS` exits 2 before anything starts, saying `needs`.
fn assert_refused(args: &[&str], needs: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o").to_string_lossy().to_string();
    let mut all = vec!["run", "--preset", "paper-reach", "--out", &out];
    all.extend(args);
    let o = stc().args(&all).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    assert!(stderr(&o).contains(needs), "{args:?}: {}", stderr(&o));
    assert!(
        !dir.path().join("o/trace.mcap").exists(),
        "{args:?}: a run started"
    );
}

#[test]
fn robot_ids_outside_the_fleet_or_off_a_robot_host_exit_2() {
    let robot = "--role robot --connect tcp/127.0.0.1:1";
    for (args, needs) in [
        (format!("--robots 2 {robot} --robot-ids 2"), "--robot-ids 2"),
        (format!("{robot} --robot-ids 0-1"), "--robot-ids 0-1"),
        (
            "--robots 2 --role centre --listen tcp/127.0.0.1:7447 --robot-ids 0".to_string(),
            "--robot-ids",
        ),
        (format!("--robots 2 {robot} --robot-ids 1-0"), "--robot-ids"),
        (format!("--robots 2 {robot} --robot-ids x"), "--robot-ids"),
    ] {
        assert_refused(&args.split_whitespace().collect::<Vec<_>>(), needs);
    }
}

/// A fleet of `robots` split over the centre and one robot host per entry of `hosts` (its
/// `--robot-ids`), every side with `--peer-timeout 3`; their outputs, and how long it took.
fn fleet_hosts(robots: &str, hosts: &[&str]) -> (Output, Vec<Output>, Duration) {
    let dir = tempfile::tempdir().unwrap();
    let common = [
        "--preset",
        "paper-reach",
        "--robots",
        robots,
        "--peer-timeout",
        "3",
    ];
    let ids: Vec<[&str; 2]> = hosts.iter().map(|ids| ["--robot-ids", *ids]).collect();
    let extra: Vec<&[&str]> = ids.iter().map(|a| a.as_slice()).collect();
    let start = Instant::now();
    let (c, r, _) = split_run(dir.path(), &common, &extra);
    (c, r, start.elapsed())
}

#[test]
fn robot_hosts_claiming_the_same_robot_exit_2() {
    // Whichever hello comes second claims robot 1 again: it is refused, and the centre,
    // which then cannot have robot 0 or 2, ends too.
    let (c, r, _) = fleet_hosts("3", &["0-1", "1-2"]);
    assert_eq!(c.status.code(), Some(2), "centre: {}", stderr(&c));
    assert!(
        stderr(&c).contains("another host already claimed"),
        "{}",
        stderr(&c)
    );
    assert!(
        r.iter()
            .any(|o| o.status.code() == Some(2) && stderr(o).contains("the two hosts do not agree")),
        "robot hosts: {:?}",
        r.iter().map(stderr).collect::<Vec<_>>()
    );
}

#[test]
fn a_robot_no_host_serves_is_a_clear_error_within_the_peer_timeout() {
    let (c, r, took) = fleet_hosts("2", &["0"]);
    assert_eq!(c.status.code(), Some(1), "centre: {}", stderr(&c));
    assert!(stderr(&c).contains("no hello from robots [1]"), "{}", stderr(&c));
    assert_eq!(r[0].status.code(), Some(1), "robot host: {}", stderr(&r[0]));
    eprintln!("the missing robot reported, and both sides ended, after {took:?}");
}

#[test]
fn a_role_without_its_endpoint_exits_2() {
    for (args, needs) in [
        (vec!["--role", "robot"], "--role robot needs --connect"),
        (vec!["--role", "centre"], "--role centre needs --listen"),
        (
            vec!["--role", "centre", "--connect", "tcp/127.0.0.1:1"],
            "--role centre needs --listen",
        ),
        (vec!["--role", "robot", "--connect", "udp/127.0.0.1:1"], "tcp/"),
    ] {
        assert_refused(&args, needs);
    }
}

#[test]
fn mismatched_scenarios_on_the_two_hosts_exit_2_naming_the_hash() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = |n: &str| dir.path().join(n).to_string_lossy().to_string();
    let (co, ro) = (out("c"), out("r"));
    let wait = ["--peer-timeout", "20"];
    let c = spawn(&host_args(
        "centre",
        &endpoint,
        &co,
        &[&["--preset", "paper-reach"], &wait[..]].concat(),
    ));
    let r = spawn(&host_args(
        "robot",
        &endpoint,
        &ro,
        &[&["--preset", "paper-experiment"], &wait[..]].concat(),
    ));
    let r = output_within(r, Duration::from_secs(60), "the robot host", Some(&ro));
    let c = output_within(c, Duration::from_secs(60), "the centre", Some(&co));
    for (o, who) in [(&r, "robot host"), (&c, "centre")] {
        assert_eq!(o.status.code(), Some(2), "{who}: {}", stderr(o));
        assert!(stderr(o).contains("scenario"), "{who}: {}", stderr(o));
        assert!(
            stderr(o).contains("the two hosts do not agree"),
            "{who}: {}",
            stderr(o)
        );
    }
}

#[test]
fn an_unreachable_centre_is_a_clear_error_within_a_bounded_time() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let ro = dir.path().join("r").to_string_lossy().to_string();
    let start = Instant::now();
    let r = spawn(&host_args(
        "robot",
        &endpoint,
        &ro,
        &["--preset", "paper-reach", "--peer-timeout", "2"],
    ));
    let r = output_within(r, Duration::from_secs(40), "the robot host", Some(&ro));
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains(&endpoint), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("the link to the centre failed"),
        "{}",
        stderr(&r)
    );
    eprintln!("unreachable centre reported after {:?}", start.elapsed());
}

/// A wall-clock run long enough to kill one side mid-run; the other side's output, its
/// output folder and how long it took to end after the kill.
fn kill_mid_run(victim: &str) -> (Output, PathBuf, Duration) {
    let dir = tempfile::tempdir().unwrap().keep();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = |n: &str| dir.join(n).to_string_lossy().to_string();
    let (co, ro) = (out("c"), out("r"));
    let common = ["--preset", "paper-experiment", "--clock", "wall", "--speed", "4"];
    let mut c = spawn(&host_args("centre", &endpoint, &co, &common));
    let mut r = spawn(&host_args("robot", &endpoint, &ro, &common));
    // Mid-run: the centre's trace has started (the link is up, the loop about to start), and
    // 8 s of run time later the first updates have crossed it (at 0, 4.8, 6.3 and 7.7 s).
    crate::system::wait_for_trace(&dir.join("c"));
    std::thread::sleep(Duration::from_secs(2));
    let (victim_child, survivor, survivor_out) = match victim {
        "centre" => (&mut c, r, dir.join("r")),
        _ => (&mut r, c, dir.join("c")),
    };
    assert!(
        victim_child.try_wait().unwrap().is_none(),
        "the {victim} ended before the kill"
    );
    // SIGKILL of the launcher: its services die with it (they are bound to its life).
    victim_child.kill().unwrap();
    let _ = victim_child.wait();
    let start = Instant::now();
    let o = output_within(
        survivor,
        Duration::from_secs(30),
        "the surviving host",
        Some(&survivor_out.to_string_lossy()),
    );
    let took = start.elapsed();
    eprintln!("the other side ended {took:?} after the kill");
    // Nothing of the surviving host is left running.
    let left = crate::system::processes_mentioning(&survivor_out.to_string_lossy());
    assert!(left.is_empty(), "left behind: {left:?}");
    (o, survivor_out, took)
}

#[test]
fn killing_the_centre_mid_run_ends_the_robot_host_saying_so() {
    let (o, _, _) = kill_mid_run("centre");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("the centre disappeared") || err.contains("the link to the centre failed"),
        "{err}"
    );
    assert!(err.contains("the plant was stopped"), "{err}");
}

#[test]
fn killing_the_robot_host_mid_run_ends_the_centre_with_the_reason_and_keeps_the_record() {
    let (o, out, _) = kill_mid_run("robot");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("the robot host disappeared"), "{err}");
    assert!(err.contains("the trace and summary kept"), "{err}");
    let trace = stc_trace::read_trace(out.join("trace.mcap")).expect("the trace is kept");
    let measurements = trace.robots[0].measurements.len() as u64;
    assert!(measurements > 0);
    // The summary of what was recorded, with why the run ended, and the link's delays
    // until then (wall clock: measured for most updates).
    let summary = read_json(&out.join("summary.json"));
    let reason = summary["end_reason"]
        .as_str()
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(reason.contains("the robot host disappeared"), "{reason}");
    assert!(reason.contains("recorded up to run time"), "{reason}");
    assert!(summary["updates"].as_u64().unwrap() > 0, "{summary}");
    assert!(summary["link"]["peer_lost"].is_string(), "{summary}");
    // (A measurement relayed as the run stopped may not have been drained into the trace.)
    let [up, down, rtt] = check_link_section(&summary, measurements + 1);
    assert!(up > 0 && down > 0 && rtt > 0, "{}", summary["link"]);
    // The trace's own summary record says so too.
    assert!(trace
        .summary
        .as_ref()
        .is_some_and(|s| s["end_reason"].is_string()));
}

/// Removes the two network namespaces when the test ends, passed or not.
struct Namespaces {
    script: PathBuf,
    env: [(&'static str, String); 2],
}

impl Namespaces {
    fn run(&self, arg: &str) -> Output {
        Command::new("bash")
            .arg(&self.script)
            .arg(arg)
            .envs(self.env.iter().map(|(k, v)| (*k, v.as_str())))
            .output()
            .unwrap()
    }

    /// `stc ARGS` run in one namespace (`centre` or `robot`), its output read as it runs.
    fn stc_in(&self, host: &str, args: &[&str]) -> Drained {
        Drained::spawn(
            Command::new("bash")
                .arg(&self.script)
                .arg(host)
                .arg(env!("CARGO_BIN_EXE_stc"))
                .args(args)
                .envs(self.env.iter().map(|(k, v)| (*k, v.as_str()))),
        )
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        let _ = self.run("down");
    }
}

/// The two roles in two network namespaces joined by a veth pair
/// (scripts/netns-two-hosts.sh): each host has only its own loopback and the veth's address,
/// so the link is a real network interface between them.
#[test]
fn a_sim_run_split_over_two_network_namespaces_equals_the_one_host_run() {
    let tag = std::process::id() % 100_000;
    let ns = Namespaces {
        script: Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/netns-two-hosts.sh"),
        env: [
            ("STC_NETNS_CENTRE", format!("stc-c{tag}")),
            ("STC_NETNS_ROBOT", format!("stc-r{tag}")),
        ],
    };
    let up = ns.run("up");
    if !up.status.success() {
        eprintln!(
            "SKIPPED: two network namespaces joined by a veth pair are not available here \
             (scripts/netns-two-hosts.sh up needs root for `ip netns add`): {}",
            stderr(&up).trim()
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run_args = ["--preset", "paper-reach"];
    let one = one_host(dir.path(), &run_args);
    let (co, ro) = (dir.path().join("centre"), dir.path().join("robot"));
    let (co_s, ro_s) = (co.to_string_lossy().to_string(), ro.to_string_lossy().to_string());
    // The centre's address exists only inside the two namespaces.
    let endpoint = "tcp/10.231.0.1:7447";
    let c = ns.stc_in(
        "centre",
        &host_args("centre", endpoint, &co_s, &[&["--json"], &run_args[..]].concat()),
    );
    let r = ns.stc_in("robot", &host_args("robot", endpoint, &ro_s, &run_args));
    let r = output_within(r, Duration::from_secs(120), "the robot host", Some(&ro_s));
    let c = output_within(c, Duration::from_secs(120), "the centre", Some(&co_s));
    assert!(c.status.success(), "centre: {}", stderr(&c));
    assert!(r.status.success(), "robot host: {}", stderr(&r));
    assert_same_records(
        &records(&one.join("trace.mcap")),
        &records(&co.join("trace.mcap")),
    );
    let measurements = read_json(&one.join("summary.json"))["uplink_publishes"]
        .as_u64()
        .unwrap();
    check_link_report(&co, measurements);
    assert_eq!(
        std::fs::read(one.join("summary.json")).unwrap(),
        std::fs::read(co.join("summary.json")).unwrap(),
        "summary.json differs"
    );
}

/// The link venv's Python with eclipse-zenoh (.ci/install-link-deps), if installed.
fn link_python() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("STC_LINK_PYTHON").map(PathBuf::from),
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("target/link-venv/bin/python")),
    ];
    candidates.into_iter().flatten().find(|p| {
        Command::new(p)
            .args(["-c", "import zenoh"])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// A robot that is not ours: tools/python-robot/robot.py (written from docs/WIRE.md only)
/// driven through a whole run by `stc run --role centre`, against the Rust plant's run.
#[test]
fn stc_run_role_centre_drives_the_python_robot_like_the_rust_plant() {
    let Some(python) = link_python() else {
        eprintln!(
            "SKIPPED: no Python with eclipse-zenoh (run .ci/install-link-deps, or set STC_LINK_PYTHON)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run_args = ["--preset", "paper-reach"];
    let one = read_json(&one_host(dir.path(), &run_args).join("summary.json"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.path().join("centre");
    let out_s = out.to_string_lossy().to_string();
    let centre = spawn(&host_args(
        "centre",
        &endpoint,
        &out_s,
        &[&["--json"], &run_args[..]].concat(),
    ));
    // The centre writes the scenario it runs before anything starts: the robot hashes it.
    let scenario = out.join("scenario.toml");
    let deadline = Instant::now() + Duration::from_secs(20);
    while !scenario.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let robot = Command::new(&python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/python-robot/robot.py"))
        .args(["--connect", &endpoint, "--run-id", "link", "--robot-id", "0"])
        .args(["--handshake-timeout", "30", "--connect-timeout", "20"])
        .arg("--scenario")
        .arg(&scenario)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let r = output_within(robot, Duration::from_secs(120), "robot.py", None);
    let c = output_within(centre, Duration::from_secs(120), "the centre", Some(&out_s));
    assert!(c.status.success(), "centre: {}", stderr(&c));
    assert_eq!(r.status.code(), Some(0), "robot.py: {}", stderr(&r));
    let py: Value = serde_json::from_slice(&c.stdout).unwrap();
    // The same schedule, the same accounting; the poses within the integration's tolerance.
    for key in [
        "updates",
        "update_times_ns",
        "uplink_publishes",
        "downlink_publishes",
        "unaccounted_publishes",
    ] {
        assert_eq!(py[key], one[key], "{key}");
    }
    let (a, b) = (py["d_rms_m"].as_f64().unwrap(), one["d_rms_m"].as_f64().unwrap());
    assert!((a - b).abs() <= 1e-9, "d_rms {a} vs the Rust plant's {b}");
    let (a, b) = (
        py["final_distance_m"].as_f64().unwrap(),
        one["final_distance_m"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-9, "final distance {a} vs {b}");
}
