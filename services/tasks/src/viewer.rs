//! The live viewer as a service (`stc run --live [ADDR:PORT]`): the monitor's view frames,
//! served by stc-viewer (the official Foxglove SDK's WebSocket server and the built-in page).
//!
//! - **The address.** The launcher binds it before it starts any service, so that a port in
//!   use or an address of no interface is bad input (exit 2) before anything runs, and there
//!   is no window in which another program could take the port between a check and a bind.
//!   It hands the listening socket to this process as file descriptor [`LISTEN_FD`] (systemd's
//!   socket activation does the same); the viewer serves on it.
//! - **The data.** It reads only the view topic, which the monitor feeds and which drops the
//!   oldest frame for a slow reader instead of blocking its publisher (see
//!   `stc_tasks::monitor::view`). The viewer's own queue and the SDK's per-client queues drop
//!   too, so a slow client loses messages and never holds anything up.
//! - **Off the loop.** It runs at the lowest priority (every thread, from the start) and the
//!   launcher keeps all of its threads off the core the loop is pinned to.
//! - **The end.** The run is over once the viewer has shown every robot's last frame (the
//!   counters then equal the summary) and, if clients are connected, given them [`LINGER`] to
//!   receive it.

use std::net::TcpListener;
use std::os::fd::{FromRawFd, RawFd};
use std::time::Duration;

use anyhow::{bail, Context as _, Result};
use ipc_types::messages::{ServiceId, ViewKind};
use stc_core::Nanos;
use stc_runtime::{Context, Input, Msg, Outbox, ServiceArgs, Task, TaskError};
use stc_viewer::{
    ChannelLoad, Planar, PoseSample, RobotCounters, RunStart, Update, Viewer, ViewerOptions, ViewerSink,
};

/// The file descriptor of the listening socket the launcher hands the viewer.
pub const LISTEN_FD: RawFd = 3;
/// Longest wait without a frame before every subscription is drained anyway (clears a lost
/// wake-up of iceoryx2).
const LOST_WAKEUP_WATCHDOG: Duration = Duration::from_millis(50);
/// How long connected clients get to receive the last messages before the run ends.
pub const LINGER: Duration = Duration::from_millis(500);
/// Messages queued per client before its oldest are dropped.
const CLIENT_BACKLOG: usize = 16_384;
/// The viewer's log filter when `RUST_LOG` is not set.
const QUIET_LOG_FILTER: &str = "info,foxglove=warn,stc_viewer=warn";
/// How long a client has subscribed before a run that waits for one starts.
const CLIENT_SETTLE: Duration = Duration::from_secs(1);

/// Runs the viewer service of the run `args` describes: takes the launcher's socket, starts
/// serving, waits for a client if asked to, then hands the view frames to the viewer until
/// the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    // The launcher says where the viewer serves; the server's own start and stop are noise
    // there (RUST_LOG still decides, if set).
    if std::env::var_os("RUST_LOG").is_none() {
        let _ = tracing_subscriber::fmt()
            .with_env_filter(tracing_subscriber::EnvFilter::new(QUIET_LOG_FILTER))
            .with_writer(std::io::stderr)
            .try_init();
    }
    stc_runtime::init_logging();
    // Lowest priority while the run's loop runs (watching must not slow it), raised back to show
    // the end (`finish`). First of all, so that every thread started from here on inherits it
    // (the nice value is per thread on Linux, copied at creation).
    if let Err(e) = stc_runtime::set_thread_nice(19) {
        tracing::debug!("viewer: cannot lower its priority: {e}");
    }
    let listener = take_listener(LISTEN_FD)?;
    // A sim run is over in a fraction of a second: a client's backlog holds the whole of one
    // (7 200 pose messages for paper-experiment), so that a client that reads everything sees
    // everything; beyond it the client's oldest messages are dropped.
    let options = ViewerOptions {
        client_backlog: CLIENT_BACKLOG,
        ..ViewerOptions::default()
    };
    let viewer = Viewer::from_listener(listener, options)?;
    // What the run is, before any client can subscribe: its channels are advertised at once.
    let ctx = Context::load(ServiceId::Viewer, args.clone())?;
    let spec = ctx.spec(0);
    viewer.sink().run(RunStart {
        scenario: spec.name.clone(),
        trigger: spec.trigger.rule.label(),
        clock: ctx.clock().name().to_string(),
        robots: ctx.graph.shape.robots,
        horizon_ns: spec.trigger.horizon,
    });
    if args.wait_for_client {
        while viewer.subscription_count() == 0 {
            std::thread::sleep(Duration::from_millis(20));
        }
        // The client subscribes to one channel after another: let it finish.
        std::thread::sleep(CLIENT_SETTLE);
    }
    stc_runtime::run(ServiceId::Viewer, args, move |ctx| {
        Ok(ViewerTask::new(ctx, viewer))
    })
}

/// The listening TCP socket at `fd`, owned from now on by the caller.
fn take_listener(fd: RawFd) -> Result<TcpListener> {
    // SAFETY: fstat and getsockopt only write into the locals passed; an fd that is not open
    // makes them fail.
    let listening = unsafe {
        let mut st: libc::stat = std::mem::zeroed();
        let mut accepting: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        libc::fstat(fd, &mut st) == 0
            && (st.st_mode & libc::S_IFMT) == libc::S_IFSOCK
            && libc::getsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_ACCEPTCONN,
                (&mut accepting as *mut libc::c_int).cast(),
                &mut len,
            ) == 0
            && accepting != 0
    };
    if !listening {
        bail!(
            "no listening socket at file descriptor {fd}: the viewer serves the address that \
             `stc run --live` binds and hands it"
        );
    }
    // SAFETY: fd is an open listening socket that nothing else in this process owns (the
    // launcher handed it over for this purpose); it is not inherited further.
    unsafe {
        libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC);
        let listener = TcpListener::from_raw_fd(fd);
        listener
            .local_addr()
            .context("the socket handed to the viewer is not a TCP socket")?;
        Ok(listener)
    }
}

/// What the viewer keeps of one robot.
#[derive(Debug, Default, Clone, Copy)]
struct Robot {
    /// The latest frame's (utilisation, accesses per second, accesses).
    load: (f64, f64, u64),
    last_seq: u64,
    frames_lost: u64,
    ended: bool,
}

/// The viewer of a run: hands every frame to the viewer's sink (which never blocks).
pub struct ViewerTask {
    viewer: Viewer,
    sink: ViewerSink,
    robots: Vec<Robot>,
    latest_ns: Nanos,
    done: bool,
}

impl ViewerTask {
    /// The task of `ctx`'s run, serving with `viewer`.
    pub fn new(ctx: &Context, viewer: Viewer) -> Self {
        Self {
            sink: viewer.sink(),
            viewer,
            robots: vec![Robot::default(); ctx.graph.shape.robots as usize],
            latest_ns: 0,
            done: false,
        }
    }

    fn on_frame(&mut self, robot: u32, h: &ipc_types::ViewHeader, items: &[ipc_types::ViewItem]) {
        let Some(r) = self.robots.get_mut(robot as usize) else {
            return;
        };
        // Frames the topic dropped because this process was late: counted, never waited for.
        if h.header.seq > r.last_seq + 1 {
            r.frames_lost += h.header.seq - r.last_seq - 1;
        }
        r.last_seq = r.last_seq.max(h.header.seq);
        r.load = (h.channel_utilisation, h.accesses_per_s, h.accesses);
        r.ended |= h.is_final();
        for item in items {
            match ViewKind::from_code(item.kind) {
                Some(ViewKind::Pose) => self.sink.pose(
                    robot,
                    PoseSample {
                        t_ns: item.t_ns,
                        pose: Planar::new(item.x, item.y, item.theta),
                        reference: Planar::new(item.ref_x, item.ref_y, item.ref_theta),
                    },
                ),
                Some(ViewKind::Update) => self.sink.update(
                    robot,
                    Update {
                        t_ns: item.t_ns,
                        x: item.x,
                        y: item.y,
                        next_t_ns: Some(item.next_t_ns),
                    },
                ),
                // Refused by the frame's contract before it got here.
                None => false,
            };
        }
        self.latest_ns = self.latest_ns.max(h.header.t_ns);
        self.sink.counters(
            robot,
            RobotCounters {
                t_ns: h.header.t_ns,
                updates: h.updates,
                accesses: h.accesses,
                d_rms: (h.d_samples > 0).then_some(h.d_rms_m),
                d_samples: h.d_samples,
            },
        );
        // The channel is shared: its load is the sum of every robot's.
        let mut load = ChannelLoad {
            t_ns: self.latest_ns,
            ..ChannelLoad::default()
        };
        for r in &self.robots {
            load.utilisation += r.load.0;
            load.accesses_per_s += r.load.1;
            load.accesses += r.load.2;
        }
        self.sink.channel_load(load);
    }

    /// Every robot's last frame is in: show it, give the clients time to receive it.
    fn finish(&mut self) {
        // The loop is over: the end is shown at normal priority. At nice 19 beside CPU-bound
        // processes the viewer's threads got ~1 % of a core, and a sim run's burst did not reach
        // its clients within the launcher's grace (4 of 11 loaded runs of the live tests lost it;
        // 7 of 7 passed at nice 0). Without CAP_SYS_NICE it stays low.
        if let Err(e) = stc_runtime::set_process_nice(0) {
            tracing::debug!("viewer: cannot raise its priority back: {e}");
        }
        self.viewer.flush();
        if self.viewer.client_count() > 0 {
            std::thread::sleep(LINGER);
        }
        let lost: u64 = self.robots.iter().map(|r| r.frames_lost).sum();
        let stats = self.viewer.stats();
        let message = format!(
            "viewer: the run is shown; {lost} frames lost on the view topic, {} events dropped, \
             {} refused, {} clients",
            stats.dropped, stats.rejected, stats.clients
        );
        // Losing what the viewer could not keep up with is by design; say so, quietly.
        if lost + stats.dropped + stats.rejected > 0 {
            tracing::info!("{message}");
        } else {
            tracing::debug!("{message}");
        }
        self.done = true;
    }
}

impl Task for ViewerTask {
    fn process(&mut self, _now: Nanos, input: Input<'_>, _out: &mut Outbox<'_>) -> Result<(), TaskError> {
        match input {
            Input::Message {
                robot,
                msg: Msg::View(h, items),
            } if !self.done => self.on_frame(robot, h, items),
            Input::Drained if !self.done && self.robots.iter().all(|r| r.ended) => self.finish(),
            _ => {}
        }
        Ok(())
    }

    fn watchdog(&self) -> Option<Duration> {
        Some(LOST_WAKEUP_WATCHDOG)
    }

    fn is_done(&self) -> bool {
        self.done
    }

    fn stop(&mut self) -> Result<()> {
        if !self.done {
            self.viewer.flush();
        }
        Ok(())
    }
}
