//! `stc montecarlo` (the paper's Tables 1–3 and the error-threshold sweep) and `stc plot`
//! (the paper's figures), on top of the `stc-experiments` crate.
//!
//! Every run goes through a runner `Fn(&RunSpec) -> anyhow::Result<RunReport>`:
//! [`run_montecarlo`] uses the in-process simulator; [`run_montecarlo_with`] is the hook for
//! another runner (e.g. the five-process system over IPC for `--via-ipc`).
//!
//! Why this file is long: the command lines of every experiment (montecarlo tables, channel
//! table, fleet capacity, plot) share the input checks, progress bars and output writers kept
//! here.

use crate::input::ScenarioArgs;
use crate::CommandError;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use stc_core::{RunReport, RunSpec};
use stc_experiments::claims::{claims, claims_to_markdown, claims_to_text};
use stc_experiments::format::{sweep_to_csv, sweep_to_markdown, sweep_to_text, to_csv, to_markdown, to_text};
use stc_experiments::plot::{rule_slug, traced_plot_data, write_figures, FigureOptions};
use stc_experiments::sweep::{sweep_error, sweep_runs, SWEEP_GRID};
use stc_experiments::{build_table, total_runs, ExperimentError, MonteCarloConfig, TableId};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `stc montecarlo`.
#[derive(Args, Debug, Clone)]
pub struct MontecarloArgs {
    /// Which table: the paper's 1 (reaching a point), 2 (trajectory tracking) or 3 (the
    /// experiment: approach, then the eight), or `channel` (the realistic P3-DX over a
    /// delayed, lossy link, every rule, many seeded runs per cell).
    #[arg(long, value_name = "N|channel")]
    pub table: String,
    /// Runs per strategy (random initial poses; Tables 1 and 2) or per cell and rule
    /// (channel) [default: 100, channel: 20].
    #[arg(long, value_name = "N")]
    pub runs: Option<u64>,
    /// Seed of the initial poses: the same seed gives the same table on any machine.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// Worker threads [default: all cores]; results do not depend on it.
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Also write the table as CSV to this file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Also write the table as Markdown to this file.
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Instead of the table, sweep the error rule (12) over a grid of thresholds on the
    /// table's runs and show which three the documented rule picks.
    #[arg(long)]
    pub sweep_error: bool,
    /// Override the largest start distance of the table's initial poses (m; Tables 1, 2).
    #[arg(long, value_name = "METRES")]
    pub start_radius: Option<f64>,
    /// Run every case through the five-process system (`stc run`, sim clock) instead of the
    /// in-process simulator; the table must come out identical.
    #[arg(long)]
    pub via_ipc: bool,
    /// Channel table: instead of the table, sweep the Lyapunov-family rules (P3-DX model) at
    /// 0 % loss with compensation, the sweep that picked the table's parameters.
    #[arg(long)]
    pub sweep_rules: bool,
    /// Channel table: instead of the table, switch each realism term of the plant off in
    /// turn and count the runs that lose the path.
    #[arg(long)]
    pub ablation: bool,
    /// Channel table: instead of the table, find the runs where rule (9) loses the path
    /// (0 % loss, compensation on), where their prediction parts from the motion, and which
    /// plant term saves them.
    #[arg(long)]
    pub analyse: bool,
    /// Tables 1 and 2: instead of the table, search the setups the paper leaves open (start
    /// distribution, heading, how often the rule is checked, integrator and step, arrival
    /// tolerance, V0) and score each against all seven of the paper's rows.
    #[arg(long)]
    pub search: bool,
    /// With --search: runs per step of the fit of the start radius [default: 20].
    #[arg(long, value_name = "N", requires = "search")]
    pub fit_runs: Option<u64>,
    /// With --analyse: write the figures of the first lost run, under rule (9) and under the
    /// ISS rule with the P3-DX model, into this folder (PNG). With --ablation: write the
    /// ablation's bar chart there (`channel-ablation.png`).
    #[arg(long, value_name = "DIR")]
    pub figures: Option<PathBuf>,
}

/// Which table a command line asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TableArg {
    Paper(TableId),
    Channel,
}

/// Arguments of `stc fleet-capacity`.
#[derive(Args, Debug, Clone)]
pub struct FleetCapacityArgs {
    /// A built-in scenario (see `stc presets`) [default: paper-experiment].
    #[arg(long, value_name = "NAME", conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// A single-robot scenario file in TOML (its [medium] is the shared channel).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    #[arg(long, value_name = "RULE", required = true, help = concat!(
        "The rule to sweep: ", crate::input::rule_syntax!(), ". Repeat it to sweep several rules \
         one after the other (one table each, one line each in the --plot figures)"
    ))]
    pub trigger: Vec<String>,
    /// The largest fleet the search tries: N doubles from 1 until the criterion fails or
    /// this is reached, then bisects to the capacity.
    #[arg(long, default_value_t = 256, value_name = "N", conflicts_with = "robots_list")]
    pub max_robots: u32,
    /// Evaluate exactly these fleet sizes instead of searching (comma-separated).
    #[arg(long, value_name = "N,N,…", value_delimiter = ',')]
    pub robots_list: Option<Vec<u32>>,
    /// Seed of the fleet's start perturbations.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub seed: u64,
    /// Print one JSON array (one object per rule) instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Also write every rule's rows as CSV to this file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Also write the tables as Markdown to this file.
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Also draw utilisation and worst d_RMS against N, one line per rule, as
    /// `<DIR>/<scenario>-fleet-utilisation.png` and `-fleet-worst-d-rms.png`.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// Image formats of `stc plot`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureFormat {
    /// PNG only.
    Png,
    /// SVG only.
    Svg,
    /// PNG and SVG.
    Both,
}

/// Arguments of `stc plot`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// A recorded trace (MCAP) to plot instead of simulating.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["preset", "scenario", "trigger"])]
    pub trace: Option<PathBuf>,
    /// The scenario to simulate in process and plot.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Folder for the figures (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Figure width (px).
    #[arg(long, default_value_t = 1024)]
    pub width: u32,
    /// Figure height (px).
    #[arg(long, default_value_t = 768)]
    pub height: u32,
    /// Which image formats to write.
    #[arg(long, value_enum, default_value_t = FigureFormat::Both)]
    pub format: FigureFormat,
}

fn input(msg: impl Into<String>) -> CommandError {
    CommandError::Input(msg.into())
}

fn experiment_error(e: ExperimentError) -> CommandError {
    match e {
        ExperimentError::Config(msg) => CommandError::Input(msg),
        ExperimentError::Scenario(e) => CommandError::Input(e.to_string()),
        other => CommandError::Runtime(other.into()),
    }
}

/// Checks that `path` can be written, without leaving a file behind if it did not exist.
fn check_writable(path: &Path, flag: &str) -> Result<(), CommandError> {
    let existed = path.exists();
    if path.is_dir() {
        return Err(input(format!("{flag} {}: is a directory", path.display())));
    }
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| input(format!("{flag} {}: cannot write there: {e}", path.display())))?;
    if !existed {
        let _ = std::fs::remove_file(path);
    }
    Ok(())
}

fn write_file(path: &Path, text: &str) -> Result<(), CommandError> {
    std::fs::write(path, text)
        .map_err(|e| CommandError::Runtime(anyhow::anyhow!("cannot write {}: {e}", path.display())))
}

/// A progress bar on stderr when it is a terminal, hidden otherwise.
fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total), target);
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs  {elapsed_precise} (eta {eta})")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// The validated configuration of a `stc montecarlo` command line.
struct Plan {
    table: TableArg,
    cfg: MonteCarloConfig,
}

fn validate(args: &MontecarloArgs) -> Result<Plan, CommandError> {
    let table = match args.table.trim() {
        "channel" => TableArg::Channel,
        n => n
            .parse::<u32>()
            .ok()
            .and_then(TableId::from_number)
            .map(TableArg::Paper)
            .ok_or_else(|| input(format!("--table must be 1, 2, 3 or channel (got {})", args.table)))?,
    };
    let default_runs = if table == TableArg::Channel { 20 } else { 100 };
    let cfg = MonteCarloConfig {
        runs: args.runs.unwrap_or(default_runs),
        seed: args.seed,
        jobs: args.jobs,
        start_radius: args.start_radius,
    };
    cfg.validate().map_err(experiment_error)?;
    if args.figures.is_some() && !(table == TableArg::Channel && (args.analyse || args.ablation)) {
        return Err(input(
            "--figures applies to --table channel with --analyse or --ablation only",
        ));
    }
    match table {
        TableArg::Paper(t) => {
            if args.start_radius.is_some() && !t.is_monte_carlo() {
                return Err(input(
                    "--start-radius applies to the Monte Carlo tables 1 and 2 only",
                ));
            }
            if args.search
                && (!t.is_monte_carlo() || args.sweep_error || args.via_ipc || args.start_radius.is_some())
            {
                return Err(input(
                    "--search applies to Tables 1 and 2, without --sweep-error, --via-ipc or --start-radius",
                ));
            }
            if args.sweep_rules || args.ablation || args.analyse {
                return Err(input(
                    "--sweep-rules, --ablation and --analyse apply to --table channel only",
                ));
            }
        }
        TableArg::Channel => {
            for (set, flag) in [
                (args.start_radius.is_some(), "--start-radius"),
                (args.sweep_error, "--sweep-error"),
                (args.via_ipc, "--via-ipc"),
                (args.search, "--search"),
            ] {
                if set {
                    return Err(input(format!("{flag} does not apply to --table channel")));
                }
            }
            if [args.sweep_rules, args.ablation, args.analyse]
                .iter()
                .filter(|b| **b)
                .count()
                > 1
            {
                return Err(input("--sweep-rules, --ablation and --analyse: choose one"));
            }
            if let Some(dir) = &args.figures {
                std::fs::create_dir_all(dir).map_err(|e| {
                    input(format!(
                        "--figures {}: cannot create the folder: {e}",
                        dir.display()
                    ))
                })?;
            }
        }
    }
    if let Some(p) = &args.csv {
        check_writable(p, "--csv")?;
    }
    if let Some(p) = &args.markdown {
        check_writable(p, "--markdown")?;
    }
    Ok(Plan { table, cfg })
}

/// `stc montecarlo` with the in-process simulator.
pub fn run_montecarlo(args: &MontecarloArgs) -> Result<(), CommandError> {
    if args.via_ipc {
        let root = std::env::temp_dir().join(format!("stc-montecarlo-{}", std::process::id()));
        let runner = crate::via_ipc::IpcRunner::new(root.clone())?;
        let result = run_montecarlo_with(args, &|spec: &stc_core::RunSpec| runner.run(spec));
        let _ = std::fs::remove_dir_all(&root);
        return result;
    }
    run_montecarlo_with(args, &stc_experiments::in_process)
}

/// `stc montecarlo` with any runner of one scenario: the hook for running the tables
/// through something else than the in-process simulator (e.g. `--via-ipc`).
///
/// Input is validated (table number, runs, jobs, output files) before anything runs.
pub fn run_montecarlo_with<R>(args: &MontecarloArgs, runner: &R) -> Result<(), CommandError>
where
    R: Fn(&RunSpec) -> anyhow::Result<RunReport> + Sync,
{
    let Plan { table, cfg } = validate(args)?;
    let table = match table {
        TableArg::Paper(t) => t,
        TableArg::Channel => return run_channel(args, &cfg),
    };
    let started = Instant::now();
    let (text, csv, markdown, count) = if args.search {
        use stc_experiments::search::{search, search_runs, search_to_csv, search_to_markdown};
        let fit_runs = args.fit_runs.unwrap_or(20);
        let count = search_runs(table, cfg.runs, fit_runs);
        let bar = progress_bar(count, &format!("table {} search", table.number()));
        let r = search(table, cfg.runs, fit_runs, cfg.seed, cfg.jobs, &|| bar.inc(1))
            .map_err(experiment_error)?;
        bar.finish_and_clear();
        let md = search_to_markdown(&r);
        (md.clone(), search_to_csv(&r), md, count)
    } else if args.sweep_error {
        let count = sweep_runs(table, SWEEP_GRID.len(), cfg.runs);
        let bar = progress_bar(count, &format!("sweep table {}", table.number()));
        let sweep =
            sweep_error(table, &SWEEP_GRID, &cfg, runner, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        (
            sweep_to_text(&sweep),
            sweep_to_csv(&sweep),
            sweep_to_markdown(&sweep),
            count,
        )
    } else {
        let count = total_runs(table, cfg.runs);
        let bar = progress_bar(count, &format!("table {}", table.number()));
        let result = build_table(table, &cfg, runner, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        let claims = claims(&result);
        (
            format!("{}\n{}", to_text(&result), claims_to_text(&claims)),
            to_csv(&result),
            format!("{}\n{}", to_markdown(&result), claims_to_markdown(&claims)),
            count,
        )
    };
    let elapsed = started.elapsed().as_secs_f64();
    print!("{text}");
    if let Some(p) = &args.csv {
        write_file(p, &csv)?;
    }
    if let Some(p) = &args.markdown {
        write_file(p, &markdown)?;
    }
    let threads = cfg
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!("{count} runs in {elapsed:.2} s on {threads} thread(s)");
    Ok(())
}

/// `stc montecarlo --table channel [--sweep-rules | --ablation]`, always in process.
fn run_channel(args: &MontecarloArgs, mc: &MonteCarloConfig) -> Result<(), CommandError> {
    use stc_experiments::channel::{
        ablation, ablation_runs, ablation_to_csv, ablation_to_markdown, channel_table, channel_table_runs,
        channel_to_csv, channel_to_markdown, rule_sweep, rule_sweep_runs, rule_sweep_to_markdown, Cell,
        ChannelConfig,
    };
    let cfg = ChannelConfig {
        runs: mc.runs,
        seed: mc.seed,
        jobs: mc.jobs,
    };
    let started = Instant::now();
    let (markdown, csv, count) = if args.sweep_rules {
        let count = rule_sweep_runs(cfg.runs);
        let bar = progress_bar(count, "channel rule sweep");
        let cell = Cell {
            loss: 0.0,
            compensation: true,
        };
        let rows = rule_sweep(cell, &cfg, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        let table = stc_experiments::channel::ChannelTable {
            runs: cfg.runs,
            seed: cfg.seed,
            rows,
        };
        (
            rule_sweep_to_markdown(&table.rows, &cfg),
            channel_to_csv(&table),
            count,
        )
    } else if args.analyse {
        let bar = progress_bar(cfg.runs, "channel analysis");
        let lost = stc_experiments::channel::lost_runs(&cfg, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        if let (Some(dir), Some(first)) = (&args.figures, lost.runs.first()) {
            for files in stc_experiments::channel::lost_run_figures(&cfg, first.run, dir)
                .map_err(CommandError::Runtime)?
            {
                eprintln!("{}", files.display());
            }
        }
        let md = stc_experiments::channel::lost_runs_to_markdown(&lost, &cfg);
        (md, String::new(), cfg.runs)
    } else if args.ablation {
        let count = ablation_runs(cfg.runs);
        let bar = progress_bar(count, "channel ablation");
        let a = ablation(&cfg, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        if let Some(dir) = &args.figures {
            let file = dir.join("channel-ablation.png");
            stc_experiments::channel::ablation_figure(&a, &file).map_err(CommandError::Runtime)?;
            eprintln!("{}", file.display());
        }
        (ablation_to_markdown(&a), ablation_to_csv(&a), count)
    } else {
        let count = channel_table_runs(cfg.runs);
        let bar = progress_bar(count, "channel table");
        let t = channel_table(&cfg, &|| bar.inc(1)).map_err(experiment_error)?;
        bar.finish_and_clear();
        (channel_to_markdown(&t), channel_to_csv(&t), count)
    };
    let elapsed = started.elapsed().as_secs_f64();
    print!("{markdown}");
    if let Some(p) = &args.csv {
        if csv.is_empty() {
            return Err(input("--csv: --analyse writes no CSV"));
        }
        write_file(p, &csv)?;
    }
    if let Some(p) = &args.markdown {
        write_file(p, &markdown)?;
    }
    let threads = cfg
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!("{count} runs in {elapsed:.2} s on {threads} thread(s)");
    Ok(())
}

/// `stc fleet-capacity`: sweeps the fleet size for each rule (see
/// [`stc_experiments::capacity`]). Every input is checked before any fleet runs.
pub fn run_fleet_capacity(args: &FleetCapacityArgs) -> Result<(), CommandError> {
    use stc_experiments::capacity::{
        capacity_to_csv, capacity_to_markdown, capacity_to_text, fleet_capacity, verdict, Sweep, CSV_HEADER,
    };
    use stc_experiments::plot::{write_lines_png, LineData};
    let sweep = match &args.robots_list {
        Some(list) => {
            if list.is_empty() || list.contains(&0) {
                return Err(input(format!(
                    "--robots-list: every size must be at least 1 (got {list:?})"
                )));
            }
            if list.windows(2).any(|w| w[0] >= w[1]) {
                return Err(input(format!(
                    "--robots-list must be ascending without repeats (got {list:?})"
                )));
            }
            Sweep::List(list.clone())
        }
        None => {
            if args.max_robots == 0 {
                return Err(input("--max-robots must be at least 1 (got 0)"));
            }
            Sweep::Search {
                max_robots: args.max_robots,
            }
        }
    };
    let limit = match &sweep {
        Sweep::List(l) => l.last().copied().unwrap_or(1),
        Sweep::Search { max_robots } => *max_robots,
    };
    if limit > stc_core::fleet::MAX_FLEET_ROBOTS {
        return Err(input(format!(
            "--max-robots / --robots-list: at most {} robots (got {limit})",
            stc_core::fleet::MAX_FLEET_ROBOTS
        )));
    }
    let mut scenarios = Vec::with_capacity(args.trigger.len());
    for t in &args.trigger {
        let s = ScenarioArgs {
            preset: args.preset.clone(),
            scenario: args.scenario.clone(),
            trigger: Some(t.clone()),
        }
        .load()
        .map_err(|e| input(format!("--trigger {t}: {e}")))?;
        if s.is_fleet() && s.fleet.is_some() {
            return Err(input(
                "--scenario: a fleet scenario already; fleet-capacity replicates a single-robot scenario",
            ));
        }
        scenarios.push((t.clone(), s));
    }
    if let Some(p) = &args.csv {
        check_writable(p, "--csv")?;
    }
    if let Some(p) = &args.markdown {
        check_writable(p, "--markdown")?;
    }
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir)
            .map_err(|e| input(format!("--plot {}: cannot create the folder: {e}", dir.display())))?;
    }
    let started = Instant::now();
    let mut results = Vec::new();
    for (t, s) in &scenarios {
        let bar = progress_bar(u64::from(limit), &format!("fleet capacity {t}"));
        let r = fleet_capacity(s, t, &sweep, args.seed, &|p| {
            bar.set_position(u64::from(p.robots));
            tracing::info!(rule = %t, robots = p.robots, within = p.within, "fleet size done");
        })
        .map_err(experiment_error)?;
        bar.finish_and_clear();
        eprintln!("{t}: {}", verdict(&r));
        results.push(r);
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&results).map_err(anyhow::Error::from)?
        );
    } else {
        for r in &results {
            println!("{}", capacity_to_text(r));
        }
    }
    if let Some(p) = &args.csv {
        let mut csv = format!("{CSV_HEADER}\n");
        for r in &results {
            csv.extend(capacity_to_csv(r).lines().skip(1).map(|l| format!("{l}\n")));
        }
        write_file(p, &csv)?;
    }
    if let Some(p) = &args.markdown {
        let md: Vec<String> = results.iter().map(capacity_to_markdown).collect();
        write_file(p, &md.join("\n"))?;
    }
    if let Some(dir) = &args.plot {
        let name = results
            .first()
            .map_or("fleet".to_string(), |r| r.scenario.clone());
        let series = |f: &dyn Fn(&stc_experiments::capacity::CapacityPoint) -> f64| -> Vec<LineData> {
            results
                .iter()
                .map(|r| LineData {
                    label: r.trigger.clone(),
                    points: r.points.iter().map(|p| (f64::from(p.robots), f(p))).collect(),
                })
                .collect()
        };
        for (file, caption, y, s) in [
            (
                format!("{name}-fleet-utilisation.png"),
                format!("Channel utilisation against fleet size - {name}"),
                "utilisation (share of time busy)",
                series(&|p| p.utilisation),
            ),
            (
                format!("{name}-fleet-worst-d-rms.png"),
                format!("Worst robot's d_RMS against fleet size - {name}"),
                "worst d_RMS (m)",
                series(&|p| p.d_rms_worst_m),
            ),
        ] {
            let path = dir.join(file);
            write_lines_png(&path, (1024, 768), &caption, "robots N", y, &s)
                .map_err(CommandError::Runtime)?;
            eprintln!("{}", path.display());
        }
    }
    eprintln!(
        "{} rule(s) swept in {:.2} s",
        results.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `stc plot`: the paper's figures of one run, as PNG and/or SVG in `--out`.
pub fn run_plot(args: &PlotArgs) -> Result<(), CommandError> {
    if !(200..=8000).contains(&args.width) || !(200..=8000).contains(&args.height) {
        return Err(input(format!(
            "--width and --height must be between 200 and 8000 px (got {}x{})",
            args.width, args.height
        )));
    }
    if let Some(trace) = &args.trace {
        if !trace.is_file() {
            return Err(input(format!("--trace {}: no such file", trace.display())));
        }
    }
    // Bad input is refused before anything is read or simulated.
    let loaded = match &args.trace {
        Some(_) => None,
        None => Some(args.scenario.load_spec()?),
    };
    std::fs::create_dir_all(&args.out).map_err(|e| {
        input(format!(
            "--out {}: cannot create the folder: {e}",
            args.out.display()
        ))
    })?;
    let probe = args.out.join(".stc-plot-write-test");
    std::fs::write(&probe, b"")
        .map_err(|e| input(format!("--out {}: cannot write there: {e}", args.out.display())))?;
    let _ = std::fs::remove_file(&probe);

    let (scenario, spec, data) = match (&args.trace, loaded) {
        (Some(trace), _) => {
            let (scenario, data) =
                crate::trace_plot::plot_data_from_trace(trace).map_err(CommandError::Runtime)?;
            let spec = scenario.compile()?;
            (scenario, spec, data)
        }
        (None, Some((scenario, spec))) => {
            let data = traced_plot_data(&spec).map_err(CommandError::Runtime)?;
            (scenario, spec, data)
        }
        (None, None) => unreachable!("a scenario is loaded whenever there is no trace"),
    };
    let baseline = if matches!(spec.trigger.rule, stc_core::Rule::Continuous) {
        None
    } else {
        let continuous = scenario.clone().with_trigger("continuous")?.compile()?;
        Some(traced_plot_data(&continuous).map_err(CommandError::Runtime)?)
    };
    let opts = FigureOptions {
        width: args.width,
        height: args.height,
        png: args.format != FigureFormat::Svg,
        svg: args.format != FigureFormat::Png,
    };
    let stem = format!("{}-{}", spec.name, rule_slug(&spec.trigger.rule));
    let files =
        write_figures(&args.out, &stem, &data, baseline.as_ref(), &opts).map_err(CommandError::Runtime)?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}
