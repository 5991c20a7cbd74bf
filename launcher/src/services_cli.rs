//! `stc service NAME …`: the launcher starts each service as this same executable, so the
//! five processes always match the command's version. Each service also has a binary of its
//! own (`stc-plant`, …) that runs the same code.

use clap::{Args, ValueEnum};
use stc_harness::ServiceArgs;

/// The services `stc service` can run.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ServiceName {
    /// The trajectory generator.
    Trajectory,
    /// The robot plant.
    Plant,
    /// The STC scheduler.
    Scheduler,
    /// The controller.
    Controller,
    /// The channel-load monitor.
    Monitor,
}

/// Arguments of `stc service`.
#[derive(Args, Debug, Clone)]
pub struct ServiceCommand {
    /// Which service.
    #[arg(value_enum)]
    pub name: ServiceName,
    /// The service's own arguments.
    #[command(flatten)]
    pub args: ServiceArgs,
}

/// Runs one service in this process; never returns.
pub fn run(cmd: ServiceCommand) -> ! {
    let (name, result) = match cmd.name {
        ServiceName::Trajectory => ("trajectory", stc_trajectory::service::run(cmd.args)),
        ServiceName::Plant => ("plant", stc_plant::service::run(cmd.args)),
        ServiceName::Scheduler => ("scheduler", stc_scheduler::service::run(cmd.args)),
        ServiceName::Controller => ("controller", stc_controller::service::run(cmd.args)),
        ServiceName::Monitor => ("monitor", stc_monitor::service::run(cmd.args)),
    };
    stc_harness::exit_on_error(name, result)
}
