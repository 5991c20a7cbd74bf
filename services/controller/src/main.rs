//! The controller service as a stand-alone process (the launcher starts the same code as
//! `stc service controller`).

use clap::Parser;

/// Command line of the controller service.
#[derive(Parser)]
#[command(
    name = "stc-controller",
    about = "The controller service of the stc system (normally started by `stc run`)"
)]
struct Cli {
    #[command(flatten)]
    args: stc_harness::ServiceArgs,
}

fn main() {
    let cli = Cli::parse();
    stc_harness::exit_on_error("controller", stc_controller::service::run(cli.args));
}
