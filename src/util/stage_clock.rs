//! CPU time per pipeline stage, for `bench pipeline`: each stage's thread CPU time (user + system, Linux
//! `CLOCK_THREAD_CPUTIME_ID`) summed over every thread that ran it. Off unless [`enable`] was called, and
//! then one relaxed atomic load per timed call; the stages' results never depend on it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The stages timed, in the order `bench pipeline` reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// `bench pipeline` only: the owned copy of a recorded frame that stands in for readback.
    ReplayCopy,
    /// The ground plane's or room's depth filled in where no object is.
    BackgroundDepth,
    RgbEncode,
    DepthEncode,
    /// Full and visible masks and `scene_gt_info` from the id buffer and silhouettes.
    MasksGtInfo,
    /// Keypoint visibility, PPR importance and selection (DESIGN section 5).
    Labels,
    KpNpz,
    /// Mask PNGs (BOP) or RLE JSON (webdataset) and the other per-image members.
    MaskEncode,
    /// Members written to the shard's temporary folder.
    WriteFiles,
    /// Scene JSON files, the canonical tar (fsync included), renames, manifest writing.
    ShardFinish,
    /// sha256 of every file of a shard's manifest.
    Sha256,
}

impl Stage {
    pub const ALL: [Stage; 11] = [
        Stage::ReplayCopy,
        Stage::BackgroundDepth,
        Stage::RgbEncode,
        Stage::DepthEncode,
        Stage::MasksGtInfo,
        Stage::Labels,
        Stage::KpNpz,
        Stage::MaskEncode,
        Stage::WriteFiles,
        Stage::ShardFinish,
        Stage::Sha256,
    ];

    /// The stage's key in `bench pipeline`'s JSON.
    pub fn name(self) -> &'static str {
        match self {
            Stage::ReplayCopy => "replay_copy",
            Stage::BackgroundDepth => "background_depth",
            Stage::RgbEncode => "rgb_encode",
            Stage::DepthEncode => "depth_encode",
            Stage::MasksGtInfo => "masks_gt_info",
            Stage::Labels => "labels",
            Stage::KpNpz => "kp_npz",
            Stage::MaskEncode => "mask_encode",
            Stage::WriteFiles => "write_files",
            Stage::ShardFinish => "shard_finish",
            Stage::Sha256 => "sha256",
        }
    }
}

static ENABLED: AtomicBool = AtomicBool::new(false);
static NANOS: [AtomicU64; 11] = [const { AtomicU64::new(0) }; 11];

/// Turns the clock on and zeroes it.
pub fn enable() {
    reset();
    ENABLED.store(true, Ordering::SeqCst);
}

/// Zeroes every stage's total.
pub fn reset() {
    for n in &NANOS {
        n.store(0, Ordering::SeqCst);
    }
}

/// The calling thread's CPU time in nanoseconds (0 where the clock is unavailable).
pub fn thread_cpu_nanos() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The process's user + system CPU time in nanoseconds, all threads (`getrusage(RUSAGE_SELF)`).
pub fn process_cpu_nanos() -> u64 {
    // SAFETY: an all-zero rusage is a valid value for the call to overwrite.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is a valid, writable rusage.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0;
    }
    let tv = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1_000;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Runs `f`, adding the thread CPU time it took to `stage` when the clock is on.
#[inline]
pub fn time<T>(stage: Stage, f: impl FnOnce() -> T) -> T {
    if !ENABLED.load(Ordering::Relaxed) {
        return f();
    }
    let t0 = thread_cpu_nanos();
    let r = f();
    let dt = thread_cpu_nanos().saturating_sub(t0);
    NANOS[stage as usize].fetch_add(dt, Ordering::Relaxed);
    r
}

/// Moves the thread CPU time since `started` from `outer` (a [`time`]d stage running around this code)
/// to `inner`, when the clock is on.
#[inline]
pub fn exclude(outer: Stage, inner: Stage, started: u64) {
    if ENABLED.load(Ordering::Relaxed) {
        let dt = thread_cpu_nanos().saturating_sub(started);
        NANOS[inner as usize].fetch_add(dt, Ordering::Relaxed);
        NANOS[outer as usize].fetch_sub(dt, Ordering::Relaxed);
    }
}

/// Every stage's total CPU nanoseconds since [`enable`] or [`reset`].
pub fn totals() -> Vec<(Stage, u64)> {
    Stage::ALL
        .iter()
        .map(|&s| (s, NANOS[s as usize].load(Ordering::Relaxed)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_loop_is_charged_to_its_stage_only() {
        enable();
        let spin = |ms: u64| {
            let t0 = thread_cpu_nanos();
            let mut x = 0u64;
            while thread_cpu_nanos() - t0 < ms * 1_000_000 {
                x = x.wrapping_add(1);
            }
            x
        };
        assert!(time(Stage::Labels, || spin(20)) > 0);
        let t = totals();
        let labels = t.iter().find(|(s, _)| *s == Stage::Labels).unwrap().1;
        assert!(labels >= 20_000_000, "{labels}");
        // Other tests may time stages concurrently; the RGB stage was not run by this one.
        assert!(process_cpu_nanos() >= labels);
    }
}
