//! A robot that is not ours: `tools/python-robot/robot.py` (written from docs/WIRE.md alone,
//! on the `eclipse-zenoh` Python package) driven through whole runs by a small test centre,
//! a Zenoh peer in this process that computes every command with stc-core's laws and
//! predictions, and checks each measurement and ground-truth sample against stc-core's exact
//! arcs (tolerance 1e-9 m, 1e-9 rad) and the run's report against `stc_core::simulate`.
//!
//! Skipped, with a message, only when no Python with the `zenoh` package is found
//! (`.ci/install-link-deps` makes one in target/link-venv).

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use ipc_types::messages::{Command, Header, RunCommand, RunControl, ServiceId, ServiceState};
use ipc_types::TopicId;
use stc_core::kinematics::{wrap_angle, Pose, Velocity};
use stc_core::plant::{IdealPlant, PoseSample};
use stc_core::{predict_next, RunRecorder, RunSpec, Supervisor, UpdateRecord};
use stc_link::handshake::{new_incarnation, CentreRun};
use stc_link::wire::{ClockKind, Kind, Message};
use stc_link::{scenario_hash, CentreHandshake, Endpoint, Keys, LinkConfig, StreamReceiver, ZenohLink};

const TOLERANCE_M: f64 = 1e-9;
const TOLERANCE_RAD: f64 = 1e-9;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Python interpreter with the `zenoh` package: `STC_LINK_PYTHON`, then the venv of
/// `.ci/install-link-deps`, then `python3`.
fn python() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("STC_LINK_PYTHON").map(PathBuf::from),
        Some(repo_root().join("target/link-venv/bin/python")),
        Some(PathBuf::from("python3")),
    ];
    candidates.into_iter().flatten().find(|p| {
        Process::new(p)
            .args(["-c", "import zenoh"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

macro_rules! require_python {
    () => {
        match python() {
            Some(p) => p,
            None => {
                eprintln!(
                    "SKIPPED: no Python with the eclipse-zenoh package (run .ci/install-link-deps, \
                     or set STC_LINK_PYTHON)"
                );
                return;
            }
        }
    };
}

/// The Python robot's process, killed if the test ends before it does.
struct Robot(Child);

impl Drop for Robot {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct Centre {
    link: ZenohLink,
    keys: Keys,
    robot: Robot,
    _dir: tempfile::TempDir,
}

fn spec_of(preset: &str, trigger: &str) -> (RunSpec, String) {
    let scenario = stc_core::preset(preset).unwrap().with_trigger(trigger).unwrap();
    (scenario.compile().unwrap(), scenario.to_toml())
}

/// Opens the centre, starts the Python robot, and completes the handshake.
fn start(
    python: &Path,
    run_id: &str,
    spec: &RunSpec,
    toml: &str,
    robot_toml: &str,
) -> (Centre, stc_link::HandshakeServer) {
    let dir = tempfile::tempdir().unwrap();
    let scenario_file = dir.path().join("scenario.toml");
    std::fs::write(&scenario_file, robot_toml).unwrap();
    let keys = Keys::new(run_id).unwrap();
    let mut opened = None;
    for _ in 0..5 {
        let addr = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        if let Ok(link) = ZenohLink::open(&LinkConfig::new(Endpoint::listen_on(addr)), None) {
            opened = Some((link, addr));
            break;
        }
    }
    let (link, addr) = opened.expect("a free port for the centre");
    let run = CentreRun {
        scenario_hash: scenario_hash(toml),
        clock: ClockKind::Sim,
        horizon_ns: spec.trigger.horizon,
        metric_step_ns: spec.metric_step,
        robots: [(0, (spec.start.x, spec.start.y, spec.start.theta))]
            .into_iter()
            .collect(),
        incarnation: new_incarnation(),
    };
    let server = link.serve_handshake(&keys, CentreHandshake::new(run)).unwrap();
    let robot = Process::new(python)
        .arg(repo_root().join("tools/python-robot/robot.py"))
        .args([
            "--connect",
            &format!("tcp/{addr}"),
            "--run-id",
            run_id,
            "--robot-id",
            "0",
        ])
        .arg("--scenario")
        .arg(&scenario_file)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    (
        Centre {
            link,
            keys,
            robot: Robot(robot),
            _dir: dir,
        },
        server,
    )
}

fn wait_exit(child: &mut Child, timeout: Duration) -> Option<i32> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

fn close(a: Pose, b: Pose) -> bool {
    (a.x - b.x).abs() <= TOLERANCE_M
        && (a.y - b.y).abs() <= TOLERANCE_M
        && wrap_angle(a.theta - b.theta).abs() <= TOLERANCE_RAD
}

/// Drives one whole run and compares it with the in-process reference simulation.
fn drive(preset: &str, trigger: &str) {
    let python = require_python!();
    let (spec, toml) = spec_of(preset, trigger);
    let run_id = format!("py-{preset}-{}", std::process::id());
    let (mut centre, server) = start(&python, &run_id, &spec, &toml, &toml);
    let keys = centre.keys.clone();
    let link = &centre.link;
    let uplink = link.subscribe(&keys.uplink(0)).unwrap();
    let ground_truth = link.subscribe(&keys.ground_truth(0)).unwrap();
    let status = link.subscribe(&keys.status(0)).unwrap();
    let receipts = link.subscribe(&keys.receipt(0)).unwrap();
    let downlink = link.publisher(&keys.downlink(0), 0).unwrap();
    let control = link.publisher(&keys.control(), stc_link::wire::NO_ROBOT).unwrap();
    let _alive = link.declare_alive(&keys.alive_centre()).unwrap();
    let clock = link
        .clock_exchange(
            0,
            &keys.clock_from_centre(0),
            &keys.clock_from_robot(0),
            Some(Duration::from_millis(50)),
        )
        .unwrap();
    server.wait_complete(Duration::from_secs(20)).unwrap();

    let recv = |sub: &stc_link::Subscription, rx: &mut StreamReceiver, what: &str| {
        let incoming = sub
            .recv_timeout(Duration::from_secs(20))
            .unwrap_or_else(|| panic!("no {what} from the Python robot"));
        (
            rx.accept(&incoming.bytes)
                .unwrap_or_else(|e| panic!("{what} refused: {e}")),
            incoming.recv_ns,
        )
    };
    let mut status_rx = StreamReceiver::new(0, &[Kind::Status]);
    let (ready, _) = recv(&status, &mut status_rx, "ready status");
    let Message::Status(ready) = ready.message else {
        panic!()
    };
    assert_eq!(ready.service_id(), Some(ServiceId::Plant));
    assert_eq!(ready.service_state(), Some(ServiceState::Ready));

    control
        .send(&Message::RunControl(RunControl::command(RunCommand::Start)))
        .unwrap();

    let mut uplink_rx = StreamReceiver::new(0, &[Kind::Measurement]);
    let mut gt_rx = StreamReceiver::new(0, &[Kind::GroundTruth]);
    let mut receipt_rx = StreamReceiver::new(0, &[Kind::Receipt]);
    let mut reference = IdealPlant::new(spec.start);
    let mut supervisor = Supervisor::new(spec.controller);
    let mut recorder = RunRecorder::new(&spec.name, spec.trigger.rule.label(), spec.trigger.horizon);
    let mut ref_samples = Vec::new();
    let mut worst = 0.0f64;
    let mut sent_at = Vec::new();
    for k in 0u64.. {
        let (frame, _) = recv(&uplink, &mut uplink_rx, "measurement");
        let Message::Measurement(m) = frame.message else {
            panic!()
        };
        assert_eq!(m.update_index, k);
        assert_eq!(m.sample_time_ns, reference.time());
        let measured = m.pose();
        let expected = reference.pose();
        assert!(
            close(measured, expected),
            "update {k}: robot at {measured:?}, exact arc gives {expected:?}"
        );
        worst = worst
            .max((measured.x - expected.x).abs())
            .max((measured.y - expected.y).abs());
        let t = m.sample_time_ns;
        let decision = supervisor.decide(t, measured, &spec.plan);
        let prediction = predict_next(
            &spec.trigger,
            &spec.controller,
            &spec.plan,
            decision.context,
            t,
            measured,
            decision.u,
        );
        recorder.record_update(UpdateRecord::of(t, &decision, &prediction));
        let cmd = Command {
            header: Header::at(t),
            update_index: k,
            v: decision.u.v,
            w: decision.u.w,
            t_k_ns: t,
            t_next_ns: prediction.next,
            apply_from_ns: t,
            ..Default::default()
        };
        let (seq, sent) = downlink.send_with(0, |_| Message::Command(cmd)).unwrap();
        sent_at.push((seq, sent));
        // The robot's ground truth of the interval, against the exact arcs.
        ref_samples.clear();
        reference.hold(
            Velocity::new(cmd.v, cmd.w),
            cmd.t_next_ns,
            spec.metric_step,
            &mut ref_samples,
        );
        let (frame, _) = recv(&ground_truth, &mut gt_rx, "ground truth");
        let Message::GroundTruth(h, samples) = frame.message else {
            panic!()
        };
        assert_eq!(
            (h.interval_index, h.interval_start_ns, h.interval_end_ns),
            (k, t, cmd.t_next_ns)
        );
        assert_eq!(samples.len(), ref_samples.len(), "interval {k}: sample count");
        let robot_samples: Vec<PoseSample> = samples
            .iter()
            .map(|s| PoseSample {
                t: s.t_ns,
                pose: Pose::new(s.x, s.y, s.theta),
            })
            .collect();
        for (a, b) in robot_samples.iter().zip(&ref_samples) {
            assert_eq!(a.t, b.t);
            assert!(
                close(a.pose, b.pose),
                "interval {k} at {} ns: {:?} vs exact {:?}",
                a.t,
                a.pose,
                b.pose
            );
            worst = worst
                .max((a.pose.x - b.pose.x).abs())
                .max((a.pose.y - b.pose.y).abs());
        }
        recorder.record_ground_truth(&spec.plan, decision.context, &robot_samples);
        if cmd.t_next_ns >= spec.trigger.horizon {
            assert_eq!(h.is_final, 1);
            break;
        }
    }
    // The robot reports Done by itself at the end, and again on Finish, with its counts.
    let (done, _) = recv(&status, &mut status_rx, "done status");
    let Message::Status(done) = done.message else {
        panic!()
    };
    assert_eq!(done.service_state(), Some(ServiceState::Done));
    control
        .send(&Message::RunControl(RunControl::command(RunCommand::Finish)))
        .unwrap();
    let (done, _) = recv(&status, &mut status_rx, "final status");
    let Message::Status(done) = done.message else {
        panic!()
    };
    let updates = uplink_rx.stats().seq.accepted;
    assert_eq!(done.published[TopicId::Measurement.index()], updates);
    assert_eq!(done.received[TopicId::Command.index()], updates);
    assert_eq!(
        done.published[TopicId::GroundTruth.index()],
        gt_rx.stats().seq.accepted
    );
    assert_eq!(done.received[TopicId::RunControl.index()], 2);
    assert_eq!(done.events[1], 0, "the robot refused commands");

    // Receipts: one per command; with the clock estimate, downlink delays are non-negative
    // within the uncertainty.
    let estimate = clock.estimate().expect("a clock estimate over the link");
    let mut receipts_seen = 0;
    while let Some(incoming) = receipts.recv_timeout(Duration::from_millis(500)) {
        let frame = receipt_rx.accept(&incoming.bytes).unwrap();
        let Message::Receipt(r) = frame.message else {
            panic!()
        };
        let sent = sent_at
            .iter()
            .find(|(s, _)| *s == r.seq)
            .expect("a receipt of a sent command")
            .1;
        let d = estimate.one_way_delay_to_peer(sent, r.recv_ns);
        assert!(d.delay_ns >= -d.uncertainty_ns, "negative downlink delay {d:?}");
        receipts_seen += 1;
        if receipts_seen == sent_at.len() {
            break;
        }
    }
    assert_eq!(receipts_seen, sent_at.len());

    control
        .send(&Message::RunControl(RunControl::command(RunCommand::Stop)))
        .unwrap();
    assert_eq!(
        wait_exit(&mut centre.robot.0, Duration::from_secs(10)),
        Some(0),
        "robot.py exit code"
    );

    // The whole run equals the in-process reference within the tolerance.
    let report = recorder.finish();
    let reference = stc_core::simulate(&spec).unwrap();
    assert_eq!(report.updates, reference.updates);
    assert_eq!(report.update_times_ns, reference.update_times_ns);
    assert!(
        (report.d_rms_m - reference.d_rms_m).abs() <= TOLERANCE_M,
        "{} vs {}",
        report.d_rms_m,
        reference.d_rms_m
    );
    eprintln!(
        "{preset} {trigger}: {} updates, d_rms {:.6} m (reference {:.6} m), worst pose error {worst:.3e} m, \
         clock offset uncertainty {} ns",
        report.updates, report.d_rms_m, reference.d_rms_m, estimate.uncertainty_ns
    );
}

#[test]
fn python_robot_drives_paper_reach_like_the_rust_plant() {
    drive("paper-reach", "lyapunov");
}

#[test]
fn python_robot_drives_paper_experiment_like_the_rust_plant() {
    drive("paper-experiment", "lyapunov");
}

#[test]
fn python_robot_drives_a_periodic_run_like_the_rust_plant() {
    drive("paper-track", "periodic:0.1");
}

#[test]
fn python_robot_with_another_scenario_exits_2() {
    let python = require_python!();
    let (spec, toml) = spec_of("paper-reach", "lyapunov");
    let run_id = format!("py-mismatch-{}", std::process::id());
    let other = toml.replace("paper-reach", "paper-reach-edited");
    assert_ne!(other, toml);
    let (mut centre, server) = start(&python, &run_id, &spec, &toml, &other);
    let err = server.wait_complete(Duration::from_secs(20)).unwrap_err();
    assert!(
        matches!(err, stc_link::HandshakeError::ScenarioMismatch { .. }),
        "{err}"
    );
    assert_eq!(wait_exit(&mut centre.robot.0, Duration::from_secs(20)), Some(2));
}

#[test]
fn python_robot_stops_when_the_centre_disappears() {
    let python = require_python!();
    let (spec, toml) = spec_of("paper-reach", "lyapunov");
    let run_id = format!("py-gone-{}", std::process::id());
    let (centre, server) = start(&python, &run_id, &spec, &toml, &toml);
    let Centre {
        link,
        keys,
        mut robot,
        ..
    } = centre;
    let alive = link.declare_alive(&keys.alive_centre()).unwrap();
    server.wait_complete(Duration::from_secs(20)).unwrap();
    let watch = link.watch_peer(&keys.alive_robot(0)).unwrap();
    assert!(matches!(
        watch.recv_timeout(Duration::from_secs(10)),
        Some(stc_link::PeerEvent::Alive(_))
    ));
    // The centre goes away (after the handshake, before Start): the robot ends with a link
    // failure (exit code 1) instead of waiting for ever.
    drop((alive, server, watch));
    link.close().unwrap();
    assert_eq!(wait_exit(&mut robot.0, Duration::from_secs(20)), Some(1));
}
