//! The monitor service as a stand-alone process (the launcher starts the same code as
//! `stc service monitor`).

use clap::Parser;

/// Command line of the monitor service.
#[derive(Parser)]
#[command(
    name = "stc-monitor",
    about = "The monitor service of the stc system (normally started by `stc run`)"
)]
struct Cli {
    #[command(flatten)]
    args: stc_harness::ServiceArgs,
}

fn main() {
    let cli = Cli::parse();
    stc_harness::exit_on_error("monitor", stc_monitor::service::run(cli.args));
}
