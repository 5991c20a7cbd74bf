//! stc-core's tests, through the crate's public API: one file per module of the crate
//! (`unit_channel` for `channel`, `fleet_*` and `medium_*` for the submodules), and the
//! channel emulators, the medium models, the paper's runs and scenario parsing as a whole.

mod channel;
mod fleet;
mod fleet_coordinator;
mod fleet_simulate;
mod kinematics;
mod laws;
mod medium_airtime;
mod medium_bianchi;
mod medium_config;
mod medium_dcf;
mod medium_stats;
mod metrics;
mod paper_runs;
mod plan;
mod plant;
mod prediction;
mod realism;
mod scenario;
mod scenario_fuzz;
mod supervisor;
mod time;
mod traced;
mod trigger;
mod trigger_scans;
mod unit_channel;
