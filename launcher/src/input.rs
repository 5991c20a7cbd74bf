//! Loading the scenario a command runs: a preset or a TOML file, with a `--trigger` override.

use crate::CommandError;
use clap::Args;
use stc_core::fleet::Replication;
use stc_core::{preset, RunSpec, Scenario};
use std::path::PathBuf;

/// The default scenario of every command that runs one.
pub const DEFAULT_PRESET: &str = "paper-experiment";

/// Every rule `--trigger` takes, for the commands' `--help`.
macro_rules! rule_syntax {
    () => {
        "lyapunov[:V0] | periodic:SECONDS | error:THRESHOLD | continuous | decay:SIGMA[:V0] | \
         iss:SIGMA:GAMMA[:V0] | level:RHO[:V0] (see README.md, Commands)"
    };
}
pub(crate) use rule_syntax;

/// Which scenario to run, and with which rule.
#[derive(Args, Debug, Clone, Default)]
pub struct ScenarioArgs {
    /// A built-in scenario (see `stc presets`) [default: paper-experiment].
    #[arg(long, value_name = "NAME", conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// A scenario file in TOML (start from `stc presets --show NAME`).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    // The rule's syntax is `Scenario::with_trigger`'s.
    #[arg(long, value_name = "RULE", help = concat!("Override the scenario's triggering rule: ", rule_syntax!()))]
    pub trigger: Option<String>,
}

impl ScenarioArgs {
    /// The scenario, validated, with the trigger override applied.
    pub fn load(&self) -> Result<Scenario, CommandError> {
        let scenario = match (&self.preset, &self.scenario) {
            (_, Some(path)) => {
                let text = std::fs::read_to_string(path).map_err(|e| {
                    CommandError::Input(format!("cannot read scenario file {}: {e}", path.display()))
                })?;
                Scenario::from_toml(&text)
                    .map_err(|e| CommandError::Input(format!("{}: {e}", path.display())))?
            }
            (Some(name), None) => preset(name)?,
            (None, None) => preset(DEFAULT_PRESET)?,
        };
        match &self.trigger {
            Some(t) => Ok(scenario.with_trigger(t)?),
            None => Ok(scenario),
        }
    }

    /// The scenario, made a fleet of `fleet.robots` robots if asked.
    pub fn load_with(&self, fleet: &FleetArgs) -> Result<Scenario, CommandError> {
        let s = self.load()?;
        match fleet.robots {
            Some(n) => Ok(s.replicate(Replication::new(n, fleet.fleet_seed))?),
            None => Ok(s),
        }
    }

    /// The scenario compiled to the core's units.
    pub fn load_spec(&self) -> Result<(Scenario, RunSpec), CommandError> {
        let s = self.load()?;
        let spec = s.compile()?;
        Ok((s, spec))
    }
}

/// A fleet made from the scenario: `--robots N` copies of it on one shared 802.11g channel.
#[derive(Args, Debug, Clone, Default)]
pub struct FleetArgs {
    /// Replicate the scenario into N robots, each in a cell of its own, sharing one IEEE
    /// 802.11g channel behind one access point; starts perturbed from --fleet-seed.
    #[arg(long, value_name = "N")]
    pub robots: Option<u32>,
    /// Seed of the fleet's start perturbations.
    #[arg(long, value_name = "K", default_value_t = 1, requires = "robots")]
    pub fleet_seed: u64,
}
