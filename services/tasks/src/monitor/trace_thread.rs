//! The monitor's trace writer on a thread of its own, so that serialising, compressing and
//! writing the trace never delays the control loop.
//!
//! In sim mode the launcher pins the services' event loops to one core for the run (lockstep:
//! one process works at a time). The monitor's drain and bookkeeping stay there, but turning
//! ~1.4 KB of JSON per update into zstd chunks is about a third of the monitor's work and
//! comes in bursts (one 128 KiB zstd block every ~100 updates, ~0.2 ms): on the loop's core
//! that burst is the loop's 99th percentile. The launcher pins only each service's main thread
//! to the loop's core and moves other threads, this one, to the other cores: on two or more
//! cores it writes in parallel with the loop; on one core it is simply another thread. See
//! BENCHMARKS.md.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use anyhow::{anyhow, Context, Result};
use stc_trace::{Record, TraceWriter};

/// Batches of records in flight at most (one batch per monitor wake-up, i.e. about one update):
/// bounds the memory, and holds the monitor back if the writer falls that far behind.
const QUEUE: usize = 4096;

enum Job {
    /// Records with their robot and log time, written in order.
    Write(Vec<(u32, i64, Record)>),
    /// Close the open chunk (see [`TraceWriter::flush`]).
    Flush,
    /// Answer once everything before has been written.
    Sync(SyncSender<()>),
    /// Write the run's summary: as the trace's last record, at this log time, and as a
    /// pretty-printed JSON file.
    Summary(i64, serde_json::Value, PathBuf),
}

/// A [`TraceWriter`] running on its own thread; the same calls, asynchronous.
pub struct TraceThread {
    jobs: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl TraceThread {
    /// Moves `writer` to a new thread.
    pub fn spawn(writer: TraceWriter) -> Result<Self> {
        let (jobs, rx) = sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || run(writer, rx))
            .context("starting the trace writer thread")?;
        Ok(Self {
            jobs: Some(jobs),
            thread: Some(thread),
        })
    }

    fn send(&mut self, job: Job) -> Result<()> {
        let sent = self.jobs.as_ref().is_some_and(|j| j.send(job).is_ok());
        if sent {
            Ok(())
        } else {
            // The thread has stopped: report why.
            Err(self
                .join()
                .err()
                .unwrap_or_else(|| anyhow!("the trace writer stopped")))
        }
    }

    /// Queues records to be written in order.
    pub fn write(&mut self, items: Vec<(u32, i64, Record)>) -> Result<()> {
        if items.is_empty() {
            return Ok(());
        }
        self.send(Job::Write(items))
    }

    /// Queues a [`TraceWriter::flush`].
    pub fn flush(&mut self) -> Result<()> {
        self.send(Job::Flush)
    }

    /// Waits until everything queued so far has been written (before the monitor says it is
    /// done: the launcher stops the services soon after).
    pub fn sync(&mut self) -> Result<()> {
        let (tx, rx) = sync_channel(1);
        self.send(Job::Sync(tx))?;
        match rx.recv() {
            Ok(()) => Ok(()),
            Err(_) => Err(self
                .join()
                .err()
                .unwrap_or_else(|| anyhow!("the trace writer stopped"))),
        }
    }

    /// Writes the run's summary to the trace and to `path` (pretty JSON) and waits until it
    /// and everything before it are written.
    pub fn finish_run(&mut self, log_time: i64, summary: serde_json::Value, path: PathBuf) -> Result<()> {
        self.send(Job::Summary(log_time, summary, path))?;
        self.sync()
    }

    /// Writes what is queued, finishes the file ([`TraceWriter::finish`]) and ends the thread.
    pub fn finish(mut self) -> Result<()> {
        self.join()
    }

    fn join(&mut self) -> Result<()> {
        self.jobs = None;
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| anyhow!("the trace writer panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for TraceThread {
    fn drop(&mut self) {
        // Finishes the file even on an early return (errors are reported by `finish` only).
        let _ = self.join();
    }
}

fn run(mut writer: TraceWriter, jobs: Receiver<Job>) -> Result<()> {
    for job in jobs {
        match job {
            Job::Write(items) => {
                for (robot, t, record) in &items {
                    writer.write_for(*robot, record, *t)?;
                }
            }
            Job::Flush => writer.flush()?,
            Job::Sync(done) => {
                let _ = done.send(());
            }
            Job::Summary(t, json, path) => {
                let text = super::summary_text(&json)?;
                writer.write(&Record::Summary(json), t)?;
                std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
            }
        }
    }
    writer.finish()?;
    Ok(())
}
