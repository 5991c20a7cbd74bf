//! How a service waits for a deadline on the wall clock (`stc run --timer`), and the
//! real-time scheduling of `stc run --realtime`.
//!
//! iceoryx2's `WaitSet` takes its timeouts in whole milliseconds (epoll), so waiting to a
//! deadline with it alone wakes up to 1 ms late. The precise timers here wait to an absolute
//! `CLOCK_MONOTONIC` instant (the clock of [`Instant`]), so that a late wake-up of one update
//! is never carried into the next.

use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use clap::ValueEnum;
use iceoryx2::prelude::{FileDescriptor, FileDescriptorBased, SynchronousMultiplexing};

/// How [`Reactor::wait_until`](crate::Reactor::wait_until) waits for a deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum Timer {
    /// The `WaitSet`'s own timeout, in whole milliseconds, to about 1 ms before the deadline,
    /// then a spin that polls the `WaitSet` to the deadline.
    Waitset,
    /// The `WaitSet` in whole milliseconds, then `clock_nanosleep(CLOCK_MONOTONIC,
    /// TIMER_ABSTIME)` for the last 1–2 ms: a message in that stretch waits for the deadline.
    Sleep,
    /// As `sleep`, but sleeps to [`SPIN`] before the deadline and spins the rest.
    SleepSpin,
    /// An absolute `CLOCK_MONOTONIC` timerfd attached to the `WaitSet`: one wait for messages
    /// and the deadline, to the nanosecond.
    Timerfd,
    /// As `timerfd`, armed [`SPIN`] before the deadline; spins the rest.
    #[default]
    TimerfdSpin,
}

/// How long before a deadline the `-spin` timers stop sleeping and spin: a thread woken by a
/// timer in this VM runs 50–90 µs late at the median under load, milliseconds at worst
/// (BENCHMARKS.md, "Wall-clock lateness"); 100 µs left the p99 at 3 times that of 200 µs.
pub const SPIN: Duration = Duration::from_micros(300);

/// How long before a deadline the `waitset` timer stops sleeping and spins (the `WaitSet`
/// rounds timeouts up to whole milliseconds and wakes late by the scheduler's latency).
pub const WAITSET_SPIN: Duration = Duration::from_millis(1);

impl Timer {
    /// The value's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Timer::Waitset => "waitset",
            Timer::Sleep => "sleep",
            Timer::SleepSpin => "sleep-spin",
            Timer::Timerfd => "timerfd",
            Timer::TimerfdSpin => "timerfd-spin",
        }
    }

    /// How long before the deadline the timer stops sleeping and spins.
    pub fn spin(self) -> Duration {
        match self {
            Timer::Waitset => WAITSET_SPIN,
            Timer::Sleep | Timer::Timerfd => Duration::ZERO,
            Timer::SleepSpin | Timer::TimerfdSpin => SPIN,
        }
    }

    /// True for the timers that need a timerfd attached to the `WaitSet`.
    pub fn uses_timerfd(self) -> bool {
        matches!(self, Timer::Timerfd | Timer::TimerfdSpin)
    }
}

/// The `CLOCK_MONOTONIC` instant of `at`, never earlier than it: the clock is read just after
/// `Instant::now()` and `at` is added as an offset from that.
fn monotonic(at: Instant) -> libc::timespec {
    let before = Instant::now();
    // SAFETY: clock_gettime writes the timespec it is given.
    let mut now: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now);
    }
    let ahead = at.saturating_duration_since(before);
    let nanos = now.tv_nsec as u64 + u64::from(ahead.subsec_nanos());
    libc::timespec {
        tv_sec: now.tv_sec + ahead.as_secs() as libc::time_t + (nanos / 1_000_000_000) as libc::time_t,
        tv_nsec: (nanos % 1_000_000_000) as libc::c_long,
    }
}

/// Sleeps until `at` (`clock_nanosleep`, absolute). Returns early only on a signal.
pub fn sleep_until(at: Instant) {
    let ts = monotonic(at);
    // SAFETY: an absolute sleep on a valid timespec; the remainder is not asked for.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// A one-shot absolute `CLOCK_MONOTONIC` timer as a file descriptor (`timerfd`), which the
/// reactor's `WaitSet` waits on beside the listeners.
#[derive(Debug)]
pub(crate) struct DeadlineTimer {
    fd: FileDescriptor,
}

impl FileDescriptorBased for DeadlineTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for DeadlineTimer {}

impl DeadlineTimer {
    pub(crate) fn new() -> Result<Self> {
        // SAFETY: timerfd_create returns a new descriptor or -1.
        let raw =
            unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC) };
        if raw < 0 {
            bail!("timerfd_create: {}", std::io::Error::last_os_error());
        }
        let Some(fd) = FileDescriptor::new(raw) else {
            bail!("timerfd_create returned an unusable descriptor {raw}");
        };
        Ok(Self { fd })
    }

    fn raw(&self) -> i32 {
        // SAFETY: the descriptor is only used for the calls below while `self` owns it.
        unsafe { self.fd.native_handle() }
    }

    /// Fires once at `at` (replacing any earlier setting; an expiry not yet read is cleared).
    pub(crate) fn arm(&self, at: Instant) -> Result<()> {
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: monotonic(at),
        };
        // SAFETY: a valid descriptor and itimerspec; the old value is not asked for.
        if unsafe { libc::timerfd_settime(self.raw(), libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut()) }
            != 0
        {
            bail!("timerfd_settime: {}", std::io::Error::last_os_error());
        }
        Ok(())
    }

    /// Reads the expiry so that the descriptor is no longer readable.
    pub(crate) fn clear(&self) {
        let mut expirations = 0u64;
        // SAFETY: reads at most 8 bytes into a u64; a non-blocking descriptor.
        unsafe {
            libc::read(self.raw(), (&mut expirations as *mut u64).cast(), 8);
        }
    }
}

/// Lowers the calling thread's timer slack to 1 ns (the default, 50 µs, delays every sleep of
/// a normal thread by up to that much).
pub fn precise_timer_slack() -> std::io::Result<()> {
    // SAFETY: prctl(PR_SET_TIMERSLACK) on the calling thread.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The `SCHED_FIFO` priority of the control loop's services under `stc run --realtime`:
/// above every normal thread, below the kernel's interrupt threads (50).
pub const REALTIME_PRIORITY: i32 = 10;

/// The `SCHED_FIFO` priority of the background services (the monitor and its trace writer)
/// under `stc run --realtime`: below the loop, which they must never hold up, but above the
/// machine's normal threads, because the loop's topics never drop: a monitor left behind by
/// them stops the plant once the ground truth's buffer is full.
pub const BACKGROUND_REALTIME_PRIORITY: i32 = 5;

/// Puts the calling thread under `SCHED_FIFO` at `priority` (needs root or CAP_SYS_NICE).
pub fn set_realtime(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: sched_setscheduler on the calling thread (0) with a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}
