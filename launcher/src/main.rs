//! The `stc` command.

use clap::Parser;

fn main() {
    let cli = stc::cli::Cli::parse();
    if let Err(e) = stc::cli::run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(e.exit_code());
    }
}
