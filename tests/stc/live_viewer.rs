//! The live viewer through `stc replay`, checked by real clients that are none of our code:
//! a Python client of the Foxglove protocol (`websockets`, `protobuf`, `jsonschema`), and
//! Debian's headless Chromium loading the page (driven by playwright-core).
//!
//! `.ci/install-test-deps` installs them (target/test-venv, target/test-node, chromium). The
//! browser test skips, saying so, only where chromium is not installed; the Python tests fail
//! without their venv.

use crate::stc;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub(crate) fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python of the test venv (STC_TEST_VENV, else target/test-venv).
pub(crate) fn python() -> PathBuf {
    let venv = std::env::var_os("STC_TEST_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/test-venv"));
    let python = venv.join("bin/python");
    assert!(
        python.is_file(),
        "no Python venv at {}: run .ci/install-test-deps (or set STC_TEST_VENV)",
        venv.display()
    );
    python
}

/// A recorded run: its trace, summary and ground-truth sample count.
pub(crate) struct Recorded {
    _dir: tempfile::TempDir,
    pub(crate) trace: PathBuf,
    pub(crate) summary: Value,
}

fn record(preset: &str, trigger: &str) -> Recorded {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = stc()
        .args(["run", "--preset", preset, "--trigger", trigger, "--out"])
        .arg(&out)
        .output()
        .expect("stc runs");
    assert!(
        o.status.success(),
        "stc run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    Recorded {
        _dir: dir,
        trace: out.join("trace.mcap"),
        summary,
    }
}

pub(crate) fn experiment() -> &'static Recorded {
    static RUN: OnceLock<Recorded> = OnceLock::new();
    RUN.get_or_init(|| record("paper-experiment", "lyapunov"))
}

fn experiment_periodic() -> &'static Recorded {
    static RUN: OnceLock<Recorded> = OnceLock::new();
    RUN.get_or_init(|| record("paper-experiment", "periodic:0.5"))
}

pub(crate) fn updates(r: &Recorded) -> u64 {
    r.summary["updates"].as_u64().expect("summary.updates")
}

pub(crate) fn accesses(r: &Recorded) -> u64 {
    r.summary["wireless_accesses"]
        .as_u64()
        .expect("summary.wireless_accesses")
}

/// Ground-truth samples of a trace, from `stc report`-independent reading: the trace crate.
fn samples(r: &Recorded) -> usize {
    stc_trace::read_trace(&r.trace)
        .unwrap()
        .robot(0)
        .ground_truth
        .len()
}

/// A replay serving on a free loopback port; killed on drop.
struct Replay {
    child: Child,
    addr: String,
    stdout: std::sync::mpsc::Receiver<String>,
}

impl Replay {
    /// The `replayed …` line, printed when the stream has ended.
    fn replayed(&self) -> String {
        loop {
            let line = self
                .stdout
                .recv_timeout(Duration::from_secs(120))
                .expect("stc replay prints what it replayed");
            if line.starts_with("replayed") {
                return line;
            }
        }
    }
}

/// The number before `word` in `line` ("… 3601 poses, …").
fn number_before(line: &str, word: &str) -> u64 {
    let words: Vec<&str> = line.split([' ', ',']).filter(|w| !w.is_empty()).collect();
    let i = words
        .iter()
        .position(|w| *w == word)
        .unwrap_or_else(|| panic!("no {word} in {line}"));
    words[i - 1].parse().unwrap_or_else(|e| panic!("{e}: {line}"))
}

impl Drop for Replay {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn replay(traces: &[&Path], extra: &[&str]) -> Replay {
    let mut child = stc()
        .arg("replay")
        .args(traces)
        .args(["--live", "127.0.0.1:0"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("stc replay starts");
    let stdout = child.stdout.take().unwrap();
    let (out_tx, out_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            eprintln!("[replay stdout] {line}");
            let _ = out_tx.send(line);
        }
    });
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            eprintln!("[replay] {line}");
            if let Some(rest) = line.strip_prefix("stc replay: serving http://") {
                let addr = rest.split('/').next().unwrap_or_default().to_string();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("stc replay says where it serves");
    Replay {
        child,
        addr,
        stdout: out_rx,
    }
}

/// The Foxglove-protocol test client (tests/live/foxglove_client.py) in `mode` against the
/// viewer at `addr`.
pub(crate) fn foxglove_client(mode: &str, addr: &str) -> Command {
    let mut client = Command::new(python());
    client
        .arg(root().join("tests/live/foxglove_client.py"))
        .args([mode, addr]);
    client
}

pub(crate) fn run_checked(cmd: &mut Command, what: &str) -> Output {
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what} does not start: {e}"));
    eprintln!("[{what}] {}", String::from_utf8_lossy(&o.stderr));
    assert!(
        o.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

pub(crate) fn last_json(o: &Output) -> Value {
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().last().expect("a JSON line");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

#[test]
fn a_foxglove_protocol_client_sees_the_replayed_run() {
    let run = experiment();
    let server = replay(
        &[&run.trace],
        &["--speed", "24", "--wait-for-client", "--hold", "60"],
    );
    let o = run_checked(
        foxglove_client("stream", &server.addr)
            .args(["--updates", &updates(run).to_string()])
            .args(["--accesses", &accesses(run).to_string()]),
        "python client",
    );
    let seen = last_json(&o);
    // Every pose streamed was received: the replay thins the trace's ground truth to 50 Hz.
    let replayed = server.replayed();
    let poses = number_before(&replayed, "poses");
    assert_eq!(seen["counts"]["/robot0/pose"].as_u64(), Some(poses), "{replayed}");
    let horizon_s = 72;
    assert!(
        poses <= samples(run) as u64 && poses >= horizon_s * 50,
        "{poses} poses of {} samples",
        samples(run)
    );
    assert_eq!(number_before(&replayed, "dropped"), 0, "{replayed}");
    assert_eq!(seen["counters"]["total"]["updates"], run.summary["updates"]);
    assert_eq!(
        seen["counters"]["total"]["accesses"],
        run.summary["wireless_accesses"]
    );
    let d_rms = seen["counters"]["total"]["d_rms"].as_f64().unwrap();
    let expected = run.summary["d_rms_m"].as_f64().unwrap();
    assert!(
        (d_rms - expected).abs() <= 1e-9 * expected.max(1.0),
        "d_rms {d_rms} against the summary's {expected}"
    );
}

#[test]
fn a_fleet_replay_is_seen_robot_by_robot() {
    let (a, b) = (experiment(), experiment_periodic());
    let server = replay(
        &[&a.trace, &b.trace],
        &["--speed", "36", "--wait-for-client", "--hold", "60"],
    );
    let o = run_checked(
        foxglove_client("stream", &server.addr)
            .args(["--robots", "2"])
            .args(["--updates", &(updates(a) + updates(b)).to_string()])
            .args(["--accesses", &(accesses(a) + accesses(b)).to_string()]),
        "python client",
    );
    let seen = last_json(&o);
    let robots = seen["counters"]["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 2);
    assert_eq!(robots[0]["updates"], a.summary["updates"]);
    assert_eq!(robots[1]["updates"], b.summary["updates"]);
    assert_eq!(robots[1]["accesses"], b.summary["wireless_accesses"]);
}

#[test]
fn garbage_from_clients_is_answered_or_dropped_and_the_viewer_goes_on() {
    let run = experiment();
    let mut server = replay(&[&run.trace], &["--speed", "4", "--hold", "60"]);
    let o = run_checked(
        &mut foxglove_client("garbage", &server.addr),
        "python garbage client",
    );
    let seen = last_json(&o);
    eprintln!("{seen:#}");
    assert!(seen["answers"]["subscribe to an unknown channel"]
        .as_str()
        .unwrap()
        .starts_with("status"));
    assert!(
        server.child.try_wait().unwrap().is_none(),
        "the viewer died after garbage"
    );
}

pub(crate) fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("STC_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
}

pub(crate) fn node_modules() -> PathBuf {
    let dir = std::env::var_os("STC_TEST_NODE_MODULES")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/test-node/node_modules"));
    assert!(
        dir.join("playwright-core").is_dir(),
        "no playwright-core in {}: run .ci/install-test-deps (or set STC_TEST_NODE_MODULES)",
        dir.display()
    );
    dir
}

/// tests/live/page_check.mjs: the page the viewer at `addr` serves, checked in headless
/// `chromium`, its screenshots written into `shots`.
pub(crate) fn page_check(chromium: &Path, addr: &str, shots: &Path) -> Command {
    let mut node = Command::new("node");
    node.env("STC_CHROMIUM", chromium)
        .env("STC_TEST_NODE_MODULES", node_modules())
        .arg(root().join("tests/live/page_check.mjs"))
        .arg(format!("http://{addr}/"))
        .arg(shots);
    node
}

/// The page in headless Chromium during a replay: counters equal to the summaries at the end,
/// and each robot's path drawn in its colour on a screenshot.
fn page_test(runs: &[&Recorded], speed: &str) {
    let Some(chromium) = chromium() else {
        eprintln!(
            "SKIPPED: chromium is not installed (.ci/install-test-deps installs Debian's chromium); \
             the page was not tested in a browser"
        );
        return;
    };
    let traces: Vec<&Path> = runs.iter().map(|r| r.trace.as_path()).collect();
    let server = replay(&traces, &["--speed", speed, "--wait-for-client", "--hold", "60"]);
    let out = tempfile::tempdir().unwrap();
    let total_updates: u64 = runs.iter().map(|r| updates(r)).sum();
    let total_accesses: u64 = runs.iter().map(|r| accesses(r)).sum();
    let o = run_checked(
        page_check(&chromium, &server.addr, out.path()).args([
            total_updates.to_string(),
            total_accesses.to_string(),
            runs.len().to_string(),
        ]),
        "chromium page check",
    );
    let page = last_json(&o);
    eprintln!("{page:#}");
    assert_eq!(page["updates"], total_updates.to_string());
    assert_eq!(page["accesses"], total_accesses.to_string());
    for (i, r) in runs.iter().enumerate() {
        assert_eq!(page["per_robot"][i]["updates"], updates(r).to_string());
        assert_eq!(page["per_robot"][i]["accesses"], accesses(r).to_string());
    }
    assert_eq!(
        page["console_errors"],
        Value::Array(vec![]),
        "errors in the page's console"
    );
    let png = out.path().join("plane.png");
    run_checked(
        Command::new(python())
            .arg(root().join("tests/live/check_screenshot.py"))
            .arg(&png)
            .arg(runs.len().to_string())
            // On a fleet of the same scenario the robots' paths overlap: each robot's colour
            // must still be there (its updates are drawn over every path).
            .arg(if runs.len() == 1 { "300" } else { "100" }),
        "screenshot check",
    );
    if let Some(keep) = std::env::var_os("STC_KEEP_SCREENSHOTS") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        for name in ["page.png", "plane.png"] {
            std::fs::copy(out.path().join(name), keep.join(format!("{}-{name}", runs.len()))).unwrap();
        }
    }
}

#[test]
fn the_page_in_chromium_draws_the_path_and_counts_like_the_summary() {
    page_test(&[experiment()], "24");
}

#[test]
fn the_page_in_chromium_shows_a_fleet() {
    page_test(&[experiment(), experiment_periodic()], "36");
}

#[test]
fn replay_rejects_bad_input_with_exit_2_before_serving() {
    let run = experiment();
    let dir = tempfile::tempdir().unwrap();
    let not_trace = dir.path().join("not-a-trace.mcap");
    std::fs::write(&not_trace, b"this is not an MCAP file").unwrap();
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let taken_addr = taken.local_addr().unwrap().to_string();
    let trace = run.trace.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["/no/such/trace.mcap"],
            "no trace file at /no/such/trace.mcap",
        ),
        (vec![not_trace.to_str().unwrap()], "is not a readable trace"),
        (vec![trace, "--speed", "0"], "--speed 0 is not a speed"),
        (vec![trace, "--speed=-3"], "--speed -3 is not a speed"),
        (vec![trace, "--speed", "NaN"], "--speed NaN is not a speed"),
        (vec![trace, "--speed", "fast"], "invalid value 'fast'"),
        (vec![trace, "--live", "nowhere"], "invalid value 'nowhere'"),
        (vec![trace, "--live", &taken_addr], &taken_addr),
        (
            vec![trace, "--live", "192.0.2.1:8765"],
            "cannot listen on 192.0.2.1:8765",
        ),
    ];
    for (args, message) in cases {
        let started = Instant::now();
        let o = stc().arg("replay").args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(message),
            "{args:?}: {stderr:?} does not say {message:?}"
        );
        assert!(!stderr.contains("serving"), "{args:?} served: {stderr}");
        assert!(started.elapsed() < Duration::from_secs(30));
    }
    drop(taken);
}
