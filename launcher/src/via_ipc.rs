//! `stc montecarlo --via-ipc`: every case of a table through the five-process system.

use crate::input::ScenarioArgs;
use crate::run::RunArgs;
use anyhow::{anyhow, bail, Context, Result};
use stc_core::{preset, RunReport, RunSpec, Scenario};
use stc_runtime::ClockMode;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// The scenario file that compiles to `spec`: its preset with the spec's start pose and rule.
/// Refuses a spec that such a scenario does not reproduce exactly.
pub fn scenario_of(spec: &RunSpec) -> Result<Scenario> {
    let mut s = preset(&spec.name).with_context(|| format!("{} is not a preset", spec.name))?;
    s.robot.start = spec.start;
    s.trigger.set_rule(spec.trigger.rule);
    if s.compile()? != *spec {
        bail!(
            "case of {} cannot be written as a scenario file exactly",
            spec.name
        );
    }
    Ok(s)
}

/// Runs cases through `stc run` (sim clock), each in its own folder under `root`.
pub struct IpcRunner {
    root: PathBuf,
    next: AtomicU64,
}

impl IpcRunner {
    /// A runner writing its runs under `root` (created if missing).
    pub fn new(root: PathBuf) -> Result<Self> {
        std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
        Ok(Self {
            root,
            next: AtomicU64::new(0),
        })
    }

    /// Runs one case and returns its report.
    pub fn run(&self, spec: &RunSpec) -> Result<RunReport> {
        let i = self.next.fetch_add(1, Ordering::Relaxed);
        let dir = self.root.join(format!("case-{i:05}"));
        std::fs::create_dir_all(&dir)?;
        let file = dir.join("case.toml");
        std::fs::write(&file, scenario_of(spec)?.to_toml())?;
        let args = RunArgs {
            scenario: ScenarioArgs {
                preset: None,
                scenario: Some(file),
                trigger: None,
            },
            clock: ClockMode::Sim,
            speed: 1.0,
            timer: None,
            realtime: false,
            out: Some(dir.join("run")),
            json: false,
            // Cases run in parallel (one per core): pinning each to the default core would
            // put them all on the same one.
            cpu: None,
            no_pin: true,
            restart: crate::run::RestartPolicy::Never,
            fleet: Default::default(),
            max_restarts: 0,
            live: None,
            wait_for_client: false,
            role: None,
            connect: None,
            listen: None,
            peer_timeout: 30.0,
            robot_ids: None,
            compensate_delay: None,
            delay_margin: None,
        };
        let (summary, _) = crate::run::run(&args).map_err(|e| anyhow!("case {i}: {e}"))?;
        let summary = summary.one().ok_or_else(|| anyhow!("case {i} ran as a fleet"))?;
        Ok(summary.report)
    }
}
