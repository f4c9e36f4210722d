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
    let mut idx: Vec<i32> = (0..n as i32).collect();
    let cmp = |a: &i32, b: &i32| {
        importance[*b as usize]
            .total_cmp(&importance[*a as usize])
            .then(a.cmp(b))
    };
    if n_sel < n && n_sel > 0 {
        idx.select_nth_unstable_by(n_sel - 1, cmp);
        idx.truncate(n_sel);
    }
    idx.sort_by(cmp);
    idx.truncate(n_sel);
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
    }
}
