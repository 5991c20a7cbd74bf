//! Command-line interface definitions and dispatch.

use crate::input::ScenarioArgs;
use crate::CommandError;
use clap::{Parser, Subcommand};
use stc_core::{preset, simulate, PRESET_NAMES};

/// Lyapunov self-triggered control of a unicycle robot over a shared wireless channel
/// (Santos et al.): simulate, run as five processes over iceoryx2, reproduce the paper.
#[derive(Parser, Debug)]
#[command(name = "stc", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scenario in process with the reference simulator and print its report.
    Simulate {
        /// The scenario and rule.
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// List the built-in scenarios, or print one as TOML.
    Presets {
        /// Print this preset as TOML, ready to edit and pass back with --scenario.
        #[arg(long, value_name = "NAME")]
        show: Option<String>,
    },
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CommandError> {
    match cli.command {
        Command::Simulate { scenario, json } => {
            let (_, spec) = scenario.load_spec()?;
            let report = simulate(&spec).map_err(|e| CommandError::Runtime(e.into()))?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).map_err(anyhow::Error::from)?
                );
            } else {
                print!("{}", report.summary());
            }
            Ok(())
        }
        Command::Presets { show: Some(name) } => {
            print!("{}", preset(&name)?.to_toml());
            Ok(())
        }
        Command::Presets { show: None } => {
            for name in PRESET_NAMES {
                let p = preset(name)?;
                println!("{name:<18} {}", p.description);
            }
            Ok(())
        }
    }
}
