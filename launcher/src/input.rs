//! Loading the scenario a command runs: a preset or a TOML file, with a `--trigger` override.

use crate::CommandError;
use clap::Args;
use stc_core::{preset, RunSpec, Scenario};
use std::path::PathBuf;

/// The default scenario of every command that runs one.
pub const DEFAULT_PRESET: &str = "paper-experiment";

/// Which scenario to run, and with which rule.
#[derive(Args, Debug, Clone, Default)]
pub struct ScenarioArgs {
    /// A built-in scenario (see `stc presets`) [default: paper-experiment].
    #[arg(long, value_name = "NAME", conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// A scenario file in TOML (start from `stc presets --show NAME`).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Override the scenario's triggering rule:
    /// lyapunov[:V0] | periodic:SECONDS | error:THRESHOLD | continuous.
    #[arg(long, value_name = "RULE")]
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

    /// The scenario compiled to the core's units.
    pub fn load_spec(&self) -> Result<(Scenario, RunSpec), CommandError> {
        let s = self.load()?;
        let spec = s.compile()?;
        Ok((s, spec))
    }
}
