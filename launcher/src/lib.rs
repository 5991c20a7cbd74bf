//! # stc — the user-facing command
//!
//! `stc simulate` runs a scenario in process with the reference simulator; `stc presets`
//! lists and prints the built-in scenarios. Later subcommands start the five-process system
//! (`stc run`), recompute summaries from traces (`stc report`) and reproduce the paper's
//! tables and figures.

pub mod channel_cli;
pub mod cli;
pub mod cores;
pub mod experiments_cli;
pub mod input;
pub mod replay_cli;
pub mod run;
pub mod services_cli;
pub mod supervise;
pub mod trace_plot;
pub mod via_ipc;

pub use stc_core;

/// An error that ends the command with a specific exit code.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// Bad user input (scenario, preset, trigger, output folder): exit code 2, nothing started.
    #[error("{0}")]
    Input(String),
    /// A failure while running: exit code 1.
    #[error(transparent)]
    Runtime(#[from] anyhow::Error),
}

impl CommandError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CommandError::Input(_) => 2,
            CommandError::Runtime(_) => 1,
        }
    }
}

impl From<stc_core::ScenarioError> for CommandError {
    fn from(e: stc_core::ScenarioError) -> Self {
        CommandError::Input(e.to_string())
    }
}
