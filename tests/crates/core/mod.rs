//! stc-core's integration tests: the channel emulators, the medium models, the paper's runs
//! and scenario parsing, through the crate's public API.

mod channel;
mod medium_bianchi;
mod medium_dcf;
mod paper_runs;
mod scenario_fuzz;
