//! The command line every service process takes (`stc service NAME …`), and the run's clock.

use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// Which clock a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum ClockMode {
    /// Lockstep simulated time: no service reads the wall clock.
    #[default]
    Sim,
    /// Real time, or `--speed` times faster.
    Wall,
}

impl ClockMode {
    /// `sim` or `wall`.
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Sim => "sim",
            ClockMode::Wall => "wall",
        }
    }
}

/// The command line every service takes.
#[derive(Args, Debug, Clone)]
pub struct ServiceArgs {
    /// Run id: name-spaces every topic of the run, so runs never collide.
    #[arg(long)]
    pub run_id: String,
    /// Which process of its kind this is: the robot of a per-robot service (the plant).
    #[arg(long, default_value_t = 0)]
    pub instance: u32,
    /// The scenario file (TOML) of the run.
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// The run's output folder (trace and summary are written there by the monitor).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Clock mode.
    #[arg(long, value_enum, default_value_t = ClockMode::Sim)]
    pub clock: ClockMode,
    /// Speed-up of wall-clock mode.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Wall clock: how deadlines are waited for (`stc run --timer`).
    #[arg(long, value_enum, default_value_t = crate::Timer::default())]
    pub timer: crate::Timer,
    /// Wall clock: the control loop's services run under `SCHED_FIFO` (`stc run --realtime`).
    #[arg(long)]
    pub realtime: bool,
    /// This process replaces one of the run that died mid-run (`stc run --restart`): it
    /// joins the running loop instead of waiting for `Start`, and resumes its state from
    /// what its peers hand it.
    #[arg(long)]
    pub rejoin: bool,
    /// The run is watched live (`stc run --live`): its graph has the viewer, which the
    /// monitor feeds.
    #[arg(long)]
    pub live: bool,
    /// The viewer only: announce itself ready (and so let the run start) once a client has
    /// subscribed (`stc run --live --wait-for-client`).
    #[arg(long, requires = "live")]
    pub wait_for_client: bool,
    /// The run is split over two hosts (`stc run --role`): the host this process is on.
    #[arg(long, value_enum)]
    pub host: Option<crate::graph::Host>,
    /// The bridge only: the Zenoh endpoint (`tcp/ADDR:PORT`), listened on by the centre,
    /// connected to by the robot host.
    #[arg(long, value_name = "ENDPOINT", requires = "host")]
    pub link: Option<String>,
    /// The bridge only: how long to wait for the other host (connect and handshake), seconds.
    #[arg(long, default_value_t = 30.0)]
    pub peer_timeout: f64,
    /// A robot host serving only these robots (`stc run --role robot --robot-ids`).
    #[arg(long, value_name = "IDS", requires = "host")]
    pub robot_ids: Option<crate::graph::RobotIds>,
}
