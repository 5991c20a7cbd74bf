//! The trajectory service as a stand-alone process (the launcher starts the same code as
//! `stc service trajectory`).

use clap::Parser;

/// Command line of the trajectory service.
#[derive(Parser)]
#[command(
    name = "stc-trajectory",
    about = "The trajectory service of the stc system (normally started by `stc run`)"
)]
struct Cli {
    #[command(flatten)]
    args: stc_harness::ServiceArgs,
}

fn main() {
    let cli = Cli::parse();
    stc_harness::exit_on_error("trajectory", stc_trajectory::service::run(cli.args));
}
