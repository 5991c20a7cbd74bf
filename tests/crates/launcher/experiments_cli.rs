//! `stc montecarlo` and `stc plot`: bad input refused before anything runs, outputs written.

use clap::{Parser, Subcommand};
use stc::experiments_cli::{run_montecarlo, run_montecarlo_with, run_plot, MontecarloArgs, PlotArgs};
use stc::CommandError;
use stc_core::{RunReport, RunSpec};
use std::path::Path;

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    command: Sub,
}

#[derive(Subcommand)]
enum Sub {
    Montecarlo(MontecarloArgs),
    Plot(PlotArgs),
}

fn parse(line: &[&str]) -> Sub {
    Cli::try_parse_from(std::iter::once("stc").chain(line.iter().copied()))
        .unwrap()
        .command
}

fn montecarlo(line: &[&str]) -> MontecarloArgs {
    match parse(line) {
        Sub::Montecarlo(a) => a,
        Sub::Plot(_) => unreachable!(),
    }
}

fn never(_: &RunSpec) -> anyhow::Result<RunReport> {
    panic!("a scenario ran despite bad input")
}

#[test]
fn bad_input_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().display().to_string();
    let cases: [(&[&str], &str); 14] = [
        (
            &["montecarlo", "--table", "4"],
            "--table must be 1, 2, 3 or channel",
        ),
        (&["montecarlo", "--table", "1", "--runs", "0"], "--runs"),
        (&["montecarlo", "--table", "1", "--jobs", "0"], "--jobs"),
        (
            &["montecarlo", "--table", "2", "--csv", "/nonexistent-dir/t.csv"],
            "--csv",
        ),
        (
            &["montecarlo", "--table", "2", "--markdown", &folder],
            "is a directory",
        ),
        (
            &["montecarlo", "--table", "3", "--start-radius", "5"],
            "--start-radius",
        ),
        (&["montecarlo", "--table", "chanel"], "--table must be"),
        (&["montecarlo", "--table", "channel", "--runs", "0"], "--runs"),
        (&["montecarlo", "--table", "channel", "--via-ipc"], "--via-ipc"),
        (
            &["montecarlo", "--table", "2", "--ablation"],
            "--table channel only",
        ),
        (&["montecarlo", "--table", "3", "--search"], "--search applies"),
        (
            &["montecarlo", "--table", "channel", "--ablation", "--sweep-rules"],
            "choose one",
        ),
        (
            &["montecarlo", "--table", "channel", "--figures", &folder],
            "--figures applies",
        ),
        (
            &["montecarlo", "--table", "1", "--figures", &folder],
            "--figures applies",
        ),
    ];
    for (line, needle) in cases {
        match run_montecarlo_with(&montecarlo(line), &never) {
            Err(CommandError::Input(msg)) => assert!(msg.contains(needle), "{line:?}: {msg}"),
            other => panic!("{line:?}: expected an input error, got {other:?}"),
        }
    }
    assert!(!Path::new("/nonexistent-dir").exists());
}

#[test]
fn a_checked_output_file_is_not_left_behind() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("t.csv");
    // The CSV path passes its check (a probe file is created and removed), then the
    // Markdown path fails it: nothing runs and no empty CSV remains.
    let line = [
        "montecarlo",
        "--table",
        "1",
        "--csv",
        csv.to_str().unwrap(),
        "--markdown",
        "/nonexistent-dir/t.md",
    ];
    assert!(matches!(
        run_montecarlo_with(&montecarlo(&line), &never),
        Err(CommandError::Input(_))
    ));
    assert!(!csv.exists());
}

#[test]
fn table_3_writes_its_csv_and_markdown() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, md) = (dir.path().join("t3.csv"), dir.path().join("t3.md"));
    let line = [
        "montecarlo",
        "--table",
        "3",
        "--csv",
        csv.to_str().unwrap(),
        "--markdown",
        md.to_str().unwrap(),
    ];
    run_montecarlo(&montecarlo(&line)).unwrap();
    let csv = std::fs::read_to_string(csv).unwrap();
    assert!(csv.starts_with("table,strategy,trigger,metric,ours,paper_column,paper\n"));
    assert_eq!(csv.lines().count(), 1 + 7 * 7);
    let md = std::fs::read_to_string(md).unwrap();
    assert!(md.contains("| Updates |") && md.contains("Our proposal STC (9)"));
    assert!(md.contains("Holds in our runs"));
}

#[test]
fn plot_refuses_missing_traces_and_bad_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    for (line, needle) in [
        (vec!["plot", "--trace", "x.mcap", "--out", out], "no such file"),
        (
            vec!["plot", "--preset", "paper-reach", "--width", "10", "--out", out],
            "--width",
        ),
        (vec!["plot", "--preset", "nope", "--out", out], "unknown preset"),
    ] {
        let Sub::Plot(args) = parse(&line) else {
            unreachable!()
        };
        match run_plot(&args) {
            Err(CommandError::Input(msg)) => assert!(msg.contains(needle), "{line:?}: {msg}"),
            other => panic!("{line:?}: expected an input error, got {other:?}"),
        }
    }
    assert!(Cli::try_parse_from([
        "stc",
        "plot",
        "--trace",
        "x",
        "--preset",
        "paper-reach",
        "--out",
        out
    ])
    .is_err());
}

#[test]
fn plot_writes_the_requested_formats() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let line = [
        "plot",
        "--preset",
        "paper-reach",
        "--trigger",
        "periodic:1",
        "--format",
        "png",
        "--out",
        out,
    ];
    let Sub::Plot(args) = parse(&line) else {
        unreachable!()
    };
    run_plot(&args).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 5, "{names:?}");
    assert!(names
        .iter()
        .all(|n| n.starts_with("paper-reach-periodic-1-") && n.ends_with(".png")));
}
