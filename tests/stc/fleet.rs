//! A fleet on one shared 802.11g channel through `stc run --robots N`: one plant process per
//! robot, the remote centre's services serving every robot, the medium resolving every
//! transmission in global time order — against `stc simulate --robots N`, bit for bit.

use crate::{json, stc};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A preset cut to a short horizon (and with `extra` appended), as a scenario file.
pub(crate) fn scenario(dir: &Path, preset: &str, horizon_s: f64, extra: &str) -> PathBuf {
    let o = stc().args(["presets", "--show", preset]).output().unwrap();
    let mut text = String::from_utf8(o.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("horizon_s"))
        .unwrap()
        .to_string();
    text = text.replace(&line, &format!("horizon_s = {horizon_s:.1}"));
    text.push_str(extra);
    let path = dir.join(format!("{preset}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `stc run` of a fleet against `stc simulate` of the same fleet: every field equal (each
/// robot's run, each robot's link statistics, the channel's totals), nothing unaccounted,
/// nothing rejected; the trace replays to the same summary.
fn check_fleet(scenario: &Path, trigger: &str, robots: u32) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let n = robots.to_string();
    let s = scenario.to_string_lossy().to_string();
    let common = ["--scenario", &s, "--trigger", trigger, "--robots", &n, "--json"];
    let sim = json(&stc().arg("simulate").args(common).output().unwrap());
    let run = json(
        &stc()
            .arg("run")
            .args(common)
            .args(["--out", &out.to_string_lossy()])
            .output()
            .unwrap(),
    );
    for (key, value) in sim.as_object().unwrap() {
        assert_eq!(
            &run[key], value,
            "{trigger}, {robots} robots: field {key} differs"
        );
    }
    assert_eq!(run["unaccounted_publishes"], 0);
    let rejected = run["rejected"].as_object().unwrap();
    // Every process of the graph reported: a plant per robot, the centre, the medium.
    assert_eq!(rejected.len(), robots as usize + 5, "{rejected:?}");
    assert!(rejected.values().all(|v| v == 0), "{rejected:?}");
    // Every transmission attempt is an access of one robot or of the access point.
    let links = run["links"].as_array().unwrap();
    let accesses: u64 = links
        .iter()
        .map(|l| l["uplink_accesses"].as_u64().unwrap() + l["downlink_accesses"].as_u64().unwrap())
        .sum();
    assert_eq!(accesses, run["channel"]["accesses"].as_u64().unwrap());
    let report = json(
        &stc()
            .args(["report", &out.join("trace.mcap").to_string_lossy(), "--json"])
            .output()
            .unwrap(),
    );
    assert_eq!(
        report, run,
        "{trigger}: stc report differs from the run's summary"
    );
    run
}

use super::system::RULES;

/// [`check_fleet`] of `robots` on 10 s of `preset`, under every rule.
fn check_fleet_under_every_rule(preset: &str, robots: u32) {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), preset, 10.0, "");
    for rule in RULES {
        check_fleet(&s, rule, robots);
    }
}

#[test]
fn a_fleet_of_2_equals_the_simulator_under_every_rule() {
    check_fleet_under_every_rule("paper-track", 2);
}

#[test]
fn a_fleet_of_8_equals_the_simulator_under_every_rule() {
    check_fleet_under_every_rule("paper-experiment", 8);
}

#[test]
fn a_saturated_channel_loses_frames_and_ends_at_the_horizon_without_deadlock() {
    let dir = tempfile::tempdir().unwrap();
    // One attempt per frame and 8 robots at 1 kHz: collisions drop frames all the time.
    let s = scenario(dir.path(), "paper-track", 2.0, "\n[medium]\nretry_limit = 1\n");
    let run = check_fleet(&s, "periodic:0.001", 8);
    let ch = &run["channel"];
    assert!(ch["drops"].as_u64().unwrap() > 100, "{ch}");
    assert!(
        ch["collisions"].as_u64().unwrap() >= ch["drops"].as_u64().unwrap(),
        "{ch}"
    );
}

#[test]
fn bad_fleets_exit_2_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let background = scenario(
        dir.path(),
        "paper-reach",
        10.0,
        "\n[medium]\nbackground = [{ rate_hz = 1000000.0, payload_bytes = 1500 }]\n",
    );
    // A fleet file whose two robots share an id.
    let fleet = scenario(
        dir.path(),
        "paper-experiment",
        10.0,
        "\n[medium]\n\n[[fleet.robots]]\nid = 0\n\n[[fleet.robots]]\nid = 0\n",
    );
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--robots".into(), "0".into()], "robots"),
        (vec!["--robots".into(), "65".into()], "--robots 65"),
        (
            vec!["--robots".into(), "2".into(), "--clock".into(), "wall".into()],
            "simulated time only",
        ),
        (
            vec![
                "--scenario".into(),
                background.to_string_lossy().into(),
                "--robots".into(),
                "2".into(),
            ],
            "medium.background",
        ),
        (
            vec!["--scenario".into(), fleet.to_string_lossy().into()],
            "fleet.robots[1].id",
        ),
    ];
    for (extra, says) in cases {
        let o = stc()
            .args(["run", "--out", &out.to_string_lossy()])
            .args(&extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
        assert!(!out.exists(), "{extra:?}: the output folder was created");
    }
}

#[test]
fn a_fleet_trace_shows_every_robot_and_one_access_record_per_channel_access() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let s = scenario(dir.path(), "paper-experiment", 5.0, "");
    let run = json(
        &stc()
            .args([
                "run",
                "--scenario",
                &s.to_string_lossy(),
                "--trigger",
                "periodic:0.1",
            ])
            .args(["--robots", "3", "--json", "--out", &out.to_string_lossy()])
            .output()
            .unwrap(),
    );
    let trace = stc_trace::Trace::read(out.join("trace.mcap")).unwrap();
    // Foxglove's 3D panel: one pose topic per robot, every pose in the same world frame, each
    // robot in its own cell.
    assert_eq!(trace.robots.len(), 3);
    let mut firsts = Vec::new();
    for i in 0..3u32 {
        let topic = format!("/robot{i}/robot/pose");
        let poses = &trace.robot(i).robot_poses;
        assert!(!poses.is_empty(), "{topic}: no poses");
        assert_eq!(trace.message_counts.get(&topic), Some(&(poses.len() as u64)));
        assert!(poses.iter().all(|p| p.frame_id == poses[0].frame_id));
        assert!(trace
            .message_counts
            .contains_key(&format!("/robot{i}/reference/pose")));
        firsts.push((
            poses[0].frame_id.clone(),
            poses[0].pose.position.x,
            poses[0].pose.position.y,
        ));
    }
    assert!(firsts.iter().all(|f| f.0 == firsts[0].0));
    let apart = ((firsts[0].1 - firsts[1].1).powi(2) + (firsts[0].2 - firsts[1].2).powi(2)).sqrt();
    assert!(apart > 10.0, "robots 0 and 1 start {apart} m apart");
    // `/channel/access`: one record per transmission attempt, with its station, start, end,
    // collision flag and attempt number, adding up to the run's channel accounting.
    let access = ipc_types::messages::MediumStepKind::Access as u8;
    let accesses: Vec<_> = trace.medium_log.iter().filter(|m| m.kind == access).collect();
    let ch = &run["channel"];
    assert_eq!(accesses.len() as u64, ch["accesses"].as_u64().unwrap());
    assert_eq!(
        trace.message_counts.get("/channel/access"),
        Some(&(accesses.len() as u64))
    );
    assert!(accesses
        .iter()
        .all(|a| a.station <= 3 && a.t2_ns > a.t_ns && a.attempt >= 1 && a.flag <= 1));
    let collided = accesses.iter().filter(|a| a.flag == 1).count() as u64;
    assert_eq!(collided, ch["collisions"].as_u64().unwrap());
    let links = run["links"].as_array().unwrap();
    for (i, l) in links.iter().enumerate() {
        let up = accesses.iter().filter(|a| a.station == i as u32 + 1).count() as u64;
        assert_eq!(up, l["uplink_accesses"].as_u64().unwrap(), "robot {i}");
    }
    let ap = accesses.iter().filter(|a| a.station == 0).count() as u64;
    assert_eq!(ap, ch["access_point_accesses"].as_u64().unwrap());
}

#[test]
fn fleet_capacity_refuses_bad_input_with_exit_2_naming_the_argument() {
    let cases: [(&[&str], &str); 6] = [
        (&["--trigger", "lyapunov", "--max-robots", "0"], "--max-robots"),
        (
            &["--trigger", "lyapunov", "--max-robots", "100001"],
            "--max-robots",
        ),
        (
            &["--trigger", "lyapunov", "--robots-list", "0,2"],
            "--robots-list",
        ),
        (
            &["--trigger", "lyapunov", "--robots-list", "4,2"],
            "--robots-list",
        ),
        (&["--trigger", "lyapunov", "--preset", "nope"], "unknown preset"),
        (&["--trigger", "sometimes"], "--trigger sometimes"),
    ];
    for (line, says) in cases {
        let o = stc().arg("fleet-capacity").args(line).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{line:?}: {stderr}");
        assert!(stderr.contains(says), "{line:?}: {stderr}");
        assert!(o.stdout.is_empty(), "{line:?}: something ran");
    }
}
