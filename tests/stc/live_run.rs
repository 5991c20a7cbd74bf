//! `stc run --live`: a run watched as it happens, checked by the same real clients as the
//! replay (`live_viewer`): the independent Python client of the Foxglove protocol and
//! Debian's headless Chromium. The run's summary must not change for being watched.

use crate::live_viewer::{
    accesses, chromium, experiment, foxglove_client, last_json, page_check, python, root, run_checked,
    updates,
};
use crate::{read_json, stc};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// A `stc run --live 127.0.0.1:0 …` in progress.
struct LiveRun {
    _dir: tempfile::TempDir,
    out: PathBuf,
    child: Child,
    addr: String,
    stderr: Receiver<String>,
}

impl LiveRun {
    fn start(args: &[&str]) -> LiveRun {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let mut child = stc()
            .arg("run")
            .args(args)
            .args(["--live", "127.0.0.1:0", "--out"])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("stc run starts");
        let stdout = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                eprintln!("[run stdout] {line}");
            }
        });
        let stderr = child.stderr.take().unwrap();
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("[run] {line}");
                if let Some(rest) = line.strip_prefix("stc run: live viewer on http://") {
                    let _ = addr_tx.send(rest.split('/').next().unwrap_or_default().to_string());
                }
                let _ = tx.send(line);
            }
        });
        let addr = addr_rx
            .recv_timeout(Duration::from_secs(60))
            .expect("stc run --live says where it serves");
        LiveRun {
            _dir: dir,
            out,
            child,
            addr,
            stderr: rx,
        }
    }

    /// paper-experiment's first 36 s on the wall clock at `speed`×, waiting for a client; the
    /// folder of its scenario file is kept with it.
    fn wall_36s(speed: &str) -> (tempfile::TempDir, LiveRun) {
        let dir = tempfile::tempdir().unwrap();
        let scenario = crate::fleet::scenario(dir.path(), "paper-experiment", 36.0, "");
        let scenario = scenario.to_string_lossy();
        let wall = ["--clock", "wall", "--speed", speed];
        let run = LiveRun::start(&[&["--scenario", &scenario, "--wait-for-client"][..], &wall].concat());
        (dir, run)
    }

    /// Waits for the run to end (at most 3 minutes) and checks that it succeeded and that its
    /// viewer stayed to the end.
    fn finish(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(180);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "stc run --live did not end");
            std::thread::sleep(Duration::from_millis(50));
        };
        // The reader thread ends with the pipe.
        let mut lines = Vec::new();
        while let Ok(l) = self.stderr.recv_timeout(Duration::from_secs(5)) {
            lines.push(l);
        }
        assert!(status.success(), "{status}: {lines:#?}");
        // No line says the viewer ended early or was late.
        for l in &lines {
            assert!(
                !l.contains("the live viewer") || l.starts_with("stc run: live viewer on"),
                "{l}"
            );
        }
    }

    fn summary(&self) -> Value {
        read_json(&self.out.join("summary.json"))
    }
}

impl Drop for LiveRun {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Pose messages of a run of `horizon_s`: one per 20 ms of run time, and the last sample.
const fn poses(horizon_s: u64) -> u64 {
    horizon_s * 50 + 1
}

/// Pose messages of paper-experiment (72 s).
const POSES: u64 = poses(72);

#[test]
fn live_run_with_a_foxglove_client_counts_like_the_summary_and_changes_nothing() {
    let reference = experiment();
    let mut run = LiveRun::start(&["--preset", "paper-experiment", "--wait-for-client"]);
    // A sim run is over in a fraction of a second: what a client cannot keep up with is
    // dropped (the client's backlog holds a whole run, but the view topic may drop frames for
    // a viewer starved of CPU), so the messages are at most the run's; the counters are
    // cumulative and exact.
    let o = run_checked(
        foxglove_client("stream", &run.addr)
            .args(["--lossy"])
            .args(["--updates", &updates(reference).to_string()])
            .args(["--accesses", &accesses(reference).to_string()])
            .args(["--poses", &POSES.to_string()]),
        "python client",
    );
    run.finish();
    // Watched by a client, a sim run's summary is the unwatched run's, bit for bit.
    let summary = run.summary();
    assert_eq!(summary, reference.summary, "the summary changed under --live");
    let seen = last_json(&o);
    let counters = &seen["counters"];
    assert_eq!(counters["total"]["updates"], summary["updates"]);
    assert_eq!(counters["total"]["accesses"], summary["wireless_accesses"]);
    assert_eq!(counters["robots"][0]["accesses"], summary["wireless_accesses"]);
    // The robot's d_RMS is the core's own accumulator, sent as is: equal to the summary's.
    assert_eq!(
        counters["robots"][0]["d_rms"].as_f64(),
        summary["d_rms_m"].as_f64(),
        "{counters}"
    );
    let total = counters["total"]["d_rms"].as_f64().unwrap();
    let expected = summary["d_rms_m"].as_f64().unwrap();
    assert!(
        (total - expected).abs() <= 1e-12 * expected,
        "{total} against {expected}"
    );
    let counts = &seen["counts"];
    assert!(counts["/robot0/pose"].as_u64().unwrap() >= 1, "{counts}");
}

#[test]
fn live_run_on_the_wall_clock_shows_a_foxglove_client_every_update_and_pose() {
    // paper-experiment's first 36 s of run time in 4.5 s: a client keeps up, and sees
    // everything, exactly.
    let (_dir, mut run) = LiveRun::wall_36s("8");
    // On the wall clock the counts are the run's own, known at its end: the client reads
    // them from the run's summary.json once it is written.
    let o = run_checked(
        foxglove_client("stream", &run.addr)
            .args(["--summary"])
            .arg(run.out.join("summary.json"))
            .args(["--poses", &poses(36).to_string()]),
        "python client",
    );
    run.finish();
    let summary = run.summary();
    assert_eq!(summary["clock"], "wall");
    let seen = last_json(&o);
    let counts = &seen["counts"];
    assert_eq!(counts["/robot0/update"], summary["updates"]);
    assert_eq!(counts["/robot0/pose"].as_u64(), Some(poses(36)));
    assert_eq!(counts["/robot0/reference"].as_u64(), Some(poses(36)));
    assert_eq!(
        seen["counters"]["total"]["accesses"],
        summary["wireless_accesses"]
    );
    assert_eq!(
        seen["counters"]["robots"][0]["d_rms"].as_f64(),
        summary["d_rms_m"].as_f64()
    );
}

#[test]
fn live_run_without_a_client_is_a_run_without_live() {
    let reference = experiment();
    let mut run = LiveRun::start(&["--preset", "paper-experiment"]);
    run.finish();
    assert_eq!(run.summary(), reference.summary);
    // The record is the same too: `stc report` recomputes the same summary from the trace.
    let o = run_checked(
        stc().arg("report").arg(run.out.join("trace.mcap")).arg("--json"),
        "stc report",
    );
    let report: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report, reference.summary);
}

#[test]
fn live_run_page_in_chromium_counts_like_the_summary_during_a_wall_clock_run() {
    let Some(chromium) = chromium() else {
        eprintln!(
            "SKIPPED: chromium is not installed (.ci/install-test-deps installs Debian's chromium); \
             the page was not tested in a browser during a run"
        );
        return;
    };
    // Watched as it happens: paper-experiment's first 36 s of run time in 3 s; the page is
    // loaded before it starts.
    let (_dir, mut run) = LiveRun::wall_36s("12");
    // On the wall clock the counts are the run's own: the page check reads them from the
    // run's summary.json once it is written, then waits for the page to show them.
    let shots = tempfile::tempdir().unwrap();
    let o = run_checked(
        page_check(&chromium, &run.addr, shots.path())
            .arg(format!("@{}", run.out.join("summary.json").display()))
            .args(["-", "1"]),
        "chromium page check",
    );
    run.finish();
    let summary = run.summary();
    let page = last_json(&o);
    eprintln!("{page:#}");
    assert_eq!(summary["clock"], "wall");
    assert_eq!(page["updates"], summary["updates"].to_string());
    assert_eq!(page["accesses"], summary["wireless_accesses"].to_string());
    assert_eq!(page["per_robot"][0]["updates"], summary["updates"].to_string());
    // Once the run is over its server goes away and the page retries to connect: the only
    // console errors allowed are those failed reconnections.
    for e in page["console_errors"].as_array().unwrap() {
        let e = e.as_str().unwrap();
        assert!(
            e.contains("WebSocket connection to") && e.contains("failed"),
            "{e}"
        );
    }
    run_checked(
        Command::new(python())
            .arg(root().join("tests/live/check_screenshot.py"))
            .arg(shots.path().join("plane.png"))
            .args(["1", "300"]),
        "screenshot check",
    );
}

#[test]
fn live_run_rejects_an_address_it_cannot_serve_with_exit_2_before_anything_starts() {
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let taken_addr = taken.local_addr().unwrap().to_string();
    let cases: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["--live", &taken_addr],
            format!("cannot listen on {taken_addr}"),
        ),
        (
            vec!["--live", "192.0.2.1:8765"],
            "cannot listen on 192.0.2.1:8765".to_string(),
        ),
        (vec!["--live", "nowhere"], "invalid value 'nowhere'".to_string()),
        (
            vec!["--live", "127.0.0.1:99999"],
            "invalid value '127.0.0.1:99999'".to_string(),
        ),
        (vec!["--wait-for-client"], "--live".to_string()),
    ];
    for (args, message) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let started = Instant::now();
        let o = stc()
            .arg("run")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(&message),
            "{args:?}: {stderr:?} does not say {message:?}"
        );
        // Nothing started: no service, no output folder, nothing served.
        assert!(!out.exists(), "{args:?} created {}", out.display());
        assert!(!stderr.contains("live viewer on"), "{args:?} served: {stderr}");
        assert!(started.elapsed() < Duration::from_secs(30));
    }
    drop(taken);
}

#[test]
fn live_run_survives_a_client_sending_garbage() {
    // Long enough on the wall clock for every kind of garbage to arrive during the run (72 s
    // of run time in 12 s; the garbage client takes ~5 s); the garbage client's first
    // connection lets the run start.
    let mut run = LiveRun::start(&[
        "--preset",
        "paper-experiment",
        "--clock",
        "wall",
        "--speed",
        "6",
        "--wait-for-client",
    ]);
    let o = run_checked(
        &mut foxglove_client("garbage", &run.addr),
        "python garbage client",
    );
    let seen = last_json(&o);
    eprintln!("{seen:#}");
    assert!(
        run.child.try_wait().unwrap().is_none(),
        "the run ended before the garbage was all sent: make it longer"
    );
    run.finish();
    // The run went on to its end, every publish accounted for (the counts of a wall-clock
    // run are its own).
    let summary = run.summary();
    assert_eq!(summary["unaccounted_publishes"], 0);
    assert!(summary["updates"].as_u64().unwrap() > 0);
    assert_eq!(summary["duration_s"], 72.0);
}

#[test]
fn a_live_fleet_is_seen_robot_by_robot_and_its_summary_does_not_change() {
    let args = ["--preset", "paper-track", "--robots", "3"];
    let dir = tempfile::tempdir().unwrap();
    let unwatched = dir.path().join("unwatched");
    run_checked(
        stc().arg("run").args(args).arg("--out").arg(&unwatched),
        "stc run (unwatched fleet)",
    );
    let reference = read_json(&unwatched.join("summary.json"));
    let runs = reference["runs"].as_array().unwrap();
    let links = reference["links"].as_array().unwrap();
    let per_robot_accesses = |i: usize| {
        links[i]["uplink_accesses"].as_u64().unwrap() + links[i]["downlink_accesses"].as_u64().unwrap()
    };
    let updates: u64 = runs.iter().map(|r| r["updates"].as_u64().unwrap()).sum();
    let accesses: u64 = (0..3).map(per_robot_accesses).sum();
    let mut run = LiveRun::start(&[&args[..], &["--wait-for-client"]].concat());
    let o = run_checked(
        foxglove_client("stream", &run.addr)
            .args(["--lossy", "--robots", "3"])
            .args(["--updates", &updates.to_string()])
            .args(["--accesses", &accesses.to_string()]),
        "python client",
    );
    run.finish();
    assert_eq!(
        run.summary(),
        reference,
        "the fleet's summary changed under --live"
    );
    let seen = last_json(&o);
    let robots = seen["counters"]["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 3);
    for (i, r) in robots.iter().enumerate() {
        assert_eq!(r["updates"], runs[i]["updates"], "robot {i}");
        assert_eq!(r["accesses"].as_u64(), Some(per_robot_accesses(i)), "robot {i}");
        assert!(seen["counts"][format!("/robot{i}/pose")].as_u64().unwrap() >= 1);
    }
}
