//! Progress of a long run: a bar with images/s and ETA on a terminal, else a log line on stderr every
//! `interval` (for Kubernetes and Slurm logs), and nothing when disabled.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Counts images as they are written.
pub struct Progress {
    bar: Option<ProgressBar>,
    log_every: Option<Duration>,
    total: u64,
    done: AtomicU64,
    start: Instant,
    last_log: Mutex<Instant>,
}

impl Progress {
    /// `enabled`: show progress at all; on a terminal as a bar, otherwise as periodic log lines.
    pub fn new(total: u64, enabled: bool) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        let bar = (enabled && terminal).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("{bar:40} {pos}/{len} images  {per_sec}  eta {eta}")
                    .expect("valid template"),
            );
            b
        });
        Progress {
            bar,
            log_every: (enabled && !terminal).then_some(Duration::from_secs(10)),
            total,
            done: AtomicU64::new(0),
            start: Instant::now(),
            last_log: Mutex::new(Instant::now()),
        }
    }

    /// One more image written.
    pub fn inc(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
        }
        if let Some(every) = self.log_every {
            let mut last = self.last_log.lock().expect("not poisoned");
            if last.elapsed() >= every || done == self.total {
                *last = Instant::now();
                let secs = self.start.elapsed().as_secs_f64().max(1e-9);
                let rate = done as f64 / secs;
                let eta = (self.total - done) as f64 / rate.max(1e-9);
                eprintln!(
                    "progress: {done}/{} images, {rate:.2} images/s, eta {eta:.0} s",
                    self.total
                );
            }
        }
    }

    /// Images counted so far.
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
