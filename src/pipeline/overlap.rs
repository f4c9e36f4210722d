//! Rendering overlapped with encoding: the producer (the GPU thread) hands items to a pool of consumer
//! threads through a bounded queue, so at most a few rendered frames wait in memory.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::Instant;

/// How long each side of a [`produce_consume_timed`] queue waited on the other: the producer blocked
/// on a full queue (the consumers are the limit), the consumers idle on an empty one (the producer is).
#[derive(Debug, Default)]
pub struct QueueWaits {
    pub producer_blocked_nanos: AtomicU64,
    pub consumers_idle_nanos: AtomicU64,
}

impl QueueWaits {
    pub fn producer_blocked_seconds(&self) -> f64 {
        self.producer_blocked_nanos.load(Ordering::Relaxed) as f64 / 1e9
    }

    /// Summed over the consumer threads.
    pub fn consumers_idle_seconds(&self) -> f64 {
        self.consumers_idle_nanos.load(Ordering::Relaxed) as f64 / 1e9
    }
}

/// Runs `produce` on this thread and `consume` on `workers` threads, with at most `depth` items queued.
/// `produce` gets a `send` that returns false once a consumer has failed (the producer should stop).
/// Returns the producer's error, else the first consumer error.
pub fn produce_consume<T: Send, E: Send>(
    workers: usize,
    depth: usize,
    produce: impl FnOnce(&mut dyn FnMut(T) -> bool) -> Result<(), E>,
    consume: impl Fn(T) -> Result<(), E> + Sync,
) -> Result<(), E> {
    produce_consume_timed(workers, depth, &QueueWaits::default(), produce, consume)
}

/// [`produce_consume`], adding each side's waiting time to `waits`.
pub fn produce_consume_timed<T: Send, E: Send>(
    workers: usize,
    depth: usize,
    waits: &QueueWaits,
    produce: impl FnOnce(&mut dyn FnMut(T) -> bool) -> Result<(), E>,
    consume: impl Fn(T) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let (tx, rx) = mpsc::sync_channel::<T>(depth);
    let rx = Mutex::new(rx);
    let failure: Mutex<Option<E>> = Mutex::new(None);
    let nanos = |t0: Instant| t0.elapsed().as_nanos() as u64;
    let produced = std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| loop {
                let t0 = Instant::now();
                let item = rx.lock().expect("not poisoned").recv();
                waits
                    .consumers_idle_nanos
                    .fetch_add(nanos(t0), Ordering::Relaxed);
                let Ok(item) = item else { break };
                if let Err(e) = consume(item) {
                    failure.lock().expect("not poisoned").get_or_insert(e);
                }
            });
        }
        let mut send = |item: T| {
            if failure.lock().expect("not poisoned").is_some() {
                return false;
            }
            let t0 = Instant::now();
            let sent = tx.send(item).is_ok();
            waits
                .producer_blocked_nanos
                .fetch_add(nanos(t0), Ordering::Relaxed);
            sent
        };
        let r = produce(&mut send);
        drop(tx);
        r
    });
    produced?;
    match failure.into_inner().expect("not poisoned") {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn every_item_is_consumed_and_a_consumer_failure_stops_the_producer() {
        let sum = AtomicUsize::new(0);
        let r: Result<(), String> = produce_consume(
            3,
            2,
            |send| {
                for i in 0..100 {
                    if !send(i) {
                        break;
                    }
                }
                Ok(())
            },
            |i| {
                sum.fetch_add(i, Ordering::Relaxed);
                Ok(())
            },
        );
        assert!(r.is_ok());
        assert_eq!(sum.load(Ordering::Relaxed), 4950);
        let sent = AtomicUsize::new(0);
        let r: Result<(), String> = produce_consume(
            2,
            1,
            |send| {
                for i in 0..1_000_000 {
                    sent.fetch_add(1, Ordering::Relaxed);
                    if !send(i) {
                        break;
                    }
                }
                Ok(())
            },
            |i| {
                if i == 5 {
                    Err(format!("item {i}"))
                } else {
                    Ok(())
                }
            },
        );
        assert_eq!(r.unwrap_err(), "item 5");
        assert!(sent.load(Ordering::Relaxed) < 1000);
        let r: Result<(), String> = produce_consume(2, 1, |_| Err("gpu".into()), |_: u32| Ok(()));
        assert_eq!(r.unwrap_err(), "gpu");
    }
}
