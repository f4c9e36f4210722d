//! Rendering overlapped with encoding: the producer (the GPU thread) hands items to a pool of consumer
//! threads through a bounded queue, so at most a few rendered frames wait in memory.

use std::sync::{mpsc, Mutex};

/// Runs `produce` on this thread and `consume` on `workers` threads, with at most `depth` items queued.
/// `produce` gets a `send` that returns false once a consumer has failed (the producer should stop).
/// Returns the producer's error, else the first consumer error.
pub fn produce_consume<T: Send, E: Send>(
    workers: usize,
    depth: usize,
    produce: impl FnOnce(&mut dyn FnMut(T) -> bool) -> Result<(), E>,
    consume: impl Fn(T) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let (tx, rx) = mpsc::sync_channel::<T>(depth);
    let rx = Mutex::new(rx);
    let failure: Mutex<Option<E>> = Mutex::new(None);
    let produced = std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| loop {
                let item = rx.lock().expect("not poisoned").recv();
                let Ok(item) = item else { break };
                if let Err(e) = consume(item) {
                    failure.lock().expect("not poisoned").get_or_insert(e);
                }
            });
        }
        let mut send =
            |item: T| failure.lock().expect("not poisoned").is_none() && tx.send(item).is_ok();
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
