//! Visibility-aware importance by Personalized PageRank.

/// The restart vector, Eq. def_restart_vector: `s(p) = 1 / N_vis` for visible keypoints, 0 otherwise
/// (all zero when `N_vis = 0`).
pub fn restart_vector(v: &[u8]) -> Vec<f64> {
    let n_vis = v.iter().filter(|&&x| x != 0).count();
    if n_vis == 0 {
        return vec![0.0; v.len()];
    }
    let w = 1.0 / n_vis as f64;
    v.iter().map(|&x| if x != 0 { w } else { 0.0 }).collect()
}

/// Importance, Eq. ppr_solve: `r = T_ppr s` with the restart vector of `v` (row-major `t_ppr`, (n, n)),
/// accumulated in f64 over the visible columns only; `r = 0` when nothing is visible.
pub fn importance(t_ppr: &[f32], v: &[u8]) -> Vec<f64> {
    let n = v.len();
    let visible: Vec<usize> = (0..n).filter(|&j| v[j] != 0).collect();
    if visible.is_empty() {
        return vec![0.0; n];
    }
    let w = 1.0 / visible.len() as f64;
    (0..n)
        .map(|i| {
            let row = &t_ppr[i * n..(i + 1) * n];
            visible.iter().map(|&j| row[j] as f64).sum::<f64>() * w
        })
        .collect()
}

/// Power iteration of the random walk with restart, Eq. ppr_random_walk: `r ← c T r + (1-c) s` with
/// `T = A^T / k` from the k-NN graph, until the l1 change is below `tol`. The independent check of `t_ppr`.
pub fn random_walk_with_restart(knn: &[u32], k: usize, c: f64, s: &[f64], tol: f64) -> Vec<f64> {
    let n = s.len();
    let mut r = s.to_vec();
    for _ in 0..100_000 {
        let mut next: Vec<f64> = s.iter().map(|x| (1.0 - c) * x).collect();
        for p in 0..n {
            let share = c * r[p] / k as f64;
            for &q in &knn[p * k..(p + 1) * k] {
                next[q as usize] += share;
            }
        }
        let delta: f64 = next.iter().zip(&r).map(|(a, b)| (a - b).abs()).sum();
        r = next;
        if delta < tol {
            break;
        }
    }
    r
}
