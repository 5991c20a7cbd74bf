//! The `stc` command's library (launcher/src): its modules' own tests (the experiments'
//! subcommands, the process supervisor). The command's system tests are tests/stc.

mod cores;
mod experiments_cli;
mod supervise;
