//! Selection of the keypoints to localise.

/// The `n_sel` keypoints of highest importance ordered by (importance desc, index asc) — the paper's
/// "N' = N/2 keypoints with highest importance" (section "From Visibility-Aware Importance to Pose
/// Estimation"); or, when the visible fraction `n_vis / N` is below `min_visible_fraction`, the first `n_sel`
/// keypoints in FPS order (evenly distributed) with `fallback = true`.
pub fn select_keypoints(
    importance: &[f32],
    n_vis: usize,
    n_sel: usize,
    min_visible_fraction: f64,
) -> (Vec<i32>, bool) {
    let n = importance.len();
    if (n_vis as f64) < min_visible_fraction * n as f64 {
        return ((0..n_sel as i32).collect(), true);
    }
    // One u64 per keypoint whose ascending order is (importance desc, index asc): the f32 bits mapped to
    // an order-preserving u32, inverted, above the index.
    let mut keys: Vec<u64> = importance
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let b = r.to_bits();
            let ordered = if b >> 31 == 1 { !b } else { b | 0x8000_0000 };
            ((!ordered as u64) << 32) | i as u64
        })
        .collect();
    if n_sel > 0 && n_sel < n {
        keys.select_nth_unstable(n_sel - 1);
        keys.truncate(n_sel);
    }
    keys.sort_unstable();
    let idx: Vec<i32> = keys
        .iter()
        .take(n_sel)
        .map(|k| (*k & 0xFFFF_FFFF) as i32)
        .collect();
    (idx, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_by_importance_then_index() {
        let r = [0.1, 0.5, 0.5, 0.2, 0.0, 0.5];
        assert_eq!(select_keypoints(&r, 6, 3, 0.1), (vec![1, 2, 5], false));
        assert_eq!(select_keypoints(&r, 6, 4, 0.1).0, vec![1, 2, 5, 3]);
        // Below the visible fraction: the first keypoints in FPS order.
        assert_eq!(select_keypoints(&r, 0, 3, 0.1), (vec![0, 1, 2], true));
        // Against a plain sort by (importance desc, index asc), negative and zero values included.
        let r: Vec<f32> = (0..300)
            .map(|i| ((i * 37 % 101) as f32 - 20.0) * 0.25)
            .collect();
        let mut want: Vec<i32> = (0..300).collect();
        want.sort_by(|a, b| {
            r[*b as usize]
                .partial_cmp(&r[*a as usize])
                .unwrap()
                .then(a.cmp(b))
        });
        assert_eq!(select_keypoints(&r, 300, 150, 0.1).0, want[..150].to_vec());
    }
}
