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

/// The bound of the link's delay that the wall clock's delay compensation uses
/// (`stc run --compensate-delay`): the scheduler computes each update's law for the state
/// predicted at `t_s + bound` and the robot applies the command from that instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DelayBound {
    /// The round trip the centre's bridge measures over the link (`measured`): the 90th
    /// percentile of the last [`ipc_types::LinkDelay::WINDOW`] updates' plus a margin (before
    /// the first, of the link's clock exchange).
    Measured,
    /// A configured bound (seconds on the command line, stored in ns).
    Fixed(stc_core::Nanos),
}

impl std::str::FromStr for DelayBound {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s == "measured" {
            return Ok(Self::Measured);
        }
        let bad = || format!("{s:?} is not `measured` or a delay bound in seconds (e.g. 0.005)");
        let seconds: f64 = s.parse().map_err(|_| bad())?;
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(bad());
        }
        stc_core::time::from_seconds(seconds)
            .map(Self::Fixed)
            .ok_or_else(bad)
    }
}

impl std::fmt::Display for DelayBound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Measured => f.write_str("measured"),
            Self::Fixed(ns) => write!(f, "{}", stc_core::time::to_seconds(*ns)),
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
    /// Wall clock: the delay compensation's bound (`stc run --compensate-delay`).
    #[arg(long, value_name = "BOUND")]
    pub compensate_delay: Option<DelayBound>,
    /// With a measured bound: the margin added to the measured round trip, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    pub delay_margin: f64,
}
