//! The plant service as a stand-alone process (the launcher starts the same code as
//! `stc service plant`).

use clap::Parser;

/// Command line of the plant service.
#[derive(Parser)]
#[command(
    name = "stc-plant",
    about = "The plant service of the stc system (normally started by `stc run`)"
)]
struct Cli {
    #[command(flatten)]
    args: stc_harness::ServiceArgs,
}

fn main() {
    let cli = Cli::parse();
    stc_harness::exit_on_error("plant", stc_plant::service::run(cli.args));
}
