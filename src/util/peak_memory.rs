//! The process's peak resident set size, for run summaries (Linux `VmHWM`; `None` elsewhere).

/// Peak RSS in bytes, from `/proc/self/status`.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the peak RSS to the current RSS (Linux: `5` written to `/proc/self/clear_refs`), so a later
/// [`peak_rss_bytes`] measures from now; does nothing where that is not possible.
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

#[cfg(test)]
mod tests {
    #[test]
    fn peak_rss_covers_a_buffer_just_touched() {
        let before = super::peak_rss_bytes();
        if before.is_none() {
            return; // not Linux
        }
        let v = vec![1u8; 64 << 20];
        let after = super::peak_rss_bytes().unwrap();
        assert!(v.iter().map(|&b| b as u64).sum::<u64>() == 64 << 20);
        assert!(after >= 64 << 20, "peak {after} below a 64 MiB buffer");
    }
}
