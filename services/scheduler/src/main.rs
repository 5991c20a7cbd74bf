//! The scheduler service as a stand-alone process (the launcher starts the same code as
//! `stc service scheduler`).

use clap::Parser;

/// Command line of the scheduler service.
#[derive(Parser)]
#[command(
    name = "stc-scheduler",
    about = "The scheduler service of the stc system (normally started by `stc run`)"
)]
struct Cli {
    #[command(flatten)]
    args: stc_harness::ServiceArgs,
}

fn main() {
    let cli = Cli::parse();
    stc_harness::exit_on_error("scheduler", stc_scheduler::service::run(cli.args));
}
