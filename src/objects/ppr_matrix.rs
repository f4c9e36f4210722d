//! The precomputed Personalized-PageRank matrix of a k-NN graph.

use rayon::prelude::*;

/// Pivots eliminated together: their rows are applied to every other row in one pass.
const PANEL: usize = 32;

/// Columns per tile of the panel update (the tile of the row stays in L1 while the panel rows pass).
const TILE: usize = 256;

crate::avx2_kernel!(
    /// `row -= sum_kk g[kk] * panel_row_kk`, tile by tile (for each entry the subtractions run over kk in
    /// order); `row` is the slice of columns starting at `start`.
    fn apply_panel(row: &mut [f64], g: &[f64], panel: &[f64], w: usize, start: usize) => apply_panel_portable);

#[inline(always)]
fn apply_panel_portable(row: &mut [f64], g: &[f64], panel: &[f64], w: usize, start: usize) {
    for (t, tile) in row.chunks_mut(TILE).enumerate() {
        let c0 = start + t * TILE;
        for (kk, &gk) in g.iter().enumerate() {
            if gk == 0.0 {
                continue;
            }
            let p = &panel[kk * w + c0..kk * w + c0 + tile.len()];
            for (x, &y) in tile.iter_mut().zip(p) {
                *x -= gk * y;
            }
        }
    }
}

/// `T_ppr = (1-c)(I - cT)^{-1}` with `T = A^T / k` (Eqs. def_transition_matrix, ppr_precompute_coef),
/// `A` the adjacency of the directed k-NN graph (`knn` row-major `(n, k)`: edge p → each neighbour).
///
/// Solved in f64 by blocked Gauss-Jordan elimination on `[I - cT | (1-c) I]`. `I - cT` is strictly
/// diagonally dominant by columns (diagonal 1, off-diagonal column sum c < 1), a property elimination
/// preserves, so the diagonal pivots are stable without row exchanges. Pivots are taken `PANEL` at a
/// time: the panel's rows are reduced among themselves, then applied to every other row in one pass
/// (a memory pass per panel instead of per pivot). Returns row-major `(n, n)`.
pub fn ppr_matrix(knn: &[u32], n: usize, k: usize, c: f64) -> Vec<f64> {
    let w = 2 * n;
    // Augmented [I - cT | (1-c) I], row-major with width 2n.
    let mut a = vec![0.0f64; n * w];
    for i in 0..n {
        a[i * w + i] = 1.0;
        a[i * w + n + i] = 1.0 - c;
    }
    for p in 0..n {
        for &q in &knn[p * k..(p + 1) * k] {
            // T[q][p] = A[p][q] / k.
            a[q as usize * w + p] -= c / k as f64;
        }
    }
    for j0 in (0..n).step_by(PANEL) {
        let j1 = (j0 + PANEL).min(n);
        // Columns that can be non-zero from here on: the left part from j0, the right part up to the
        // panel's identity columns (rows below the panel keep their own identity entry, which no pivot
        // row touches).
        // 1. Gauss-Jordan within the panel rows.
        for p in j0..j1 {
            let inv = 1.0 / a[p * w + p];
            debug_assert!(inv.is_finite(), "zero pivot: I - cT is diagonally dominant");
            for col in (j0..n).chain(n..n + j1) {
                a[p * w + col] *= inv;
            }
            for q in j0..j1 {
                if q == p {
                    continue;
                }
                let f = a[q * w + p];
                if f != 0.0 {
                    for col in (j0..n).chain(n..n + j1) {
                        a[q * w + col] -= f * a[p * w + col];
                    }
                }
            }
        }
        // 2. Apply the panel to every other row: row -= sum over pivots of row[pivot] * panel row.
        let panel: Vec<f64> = a[j0 * w..j1 * w].to_vec();
        let (head, rest) = a.split_at_mut(j0 * w);
        let tail = &mut rest[(j1 - j0) * w..];
        let apply = |row: &mut [f64]| {
            let g: Vec<f64> = (j0..j1).map(|p| row[p]).collect();
            if g.iter().all(|&x| x == 0.0) {
                return;
            }
            for range in [j0..n, n..n + j1] {
                apply_panel(&mut row[range.clone()], &g, &panel, w, range.start);
            }
        };
        head.par_chunks_mut(w).for_each(apply);
        tail.par_chunks_mut(w).for_each(apply);
    }
    let mut out = vec![0.0f64; n * n];
    for i in 0..n {
        out[i * n..(i + 1) * n].copy_from_slice(&a[i * w + n..(i + 1) * w]);
    }
    out
}

/// Largest absolute entry of `(I - cT) X - (1-c) I`: the accuracy of a computed `T_ppr`.
pub fn ppr_residual(x: &[f64], knn: &[u32], n: usize, k: usize, c: f64) -> f64 {
    (0..n)
        .into_par_iter()
        .map(|q| {
            // Row q of (I - cT) X = X[q] - (c/k) * sum over p with edge p→q of X[p].
            let mut row = x[q * n..(q + 1) * n].to_vec();
            for p in 0..n {
                if knn[p * k..(p + 1) * k].contains(&(q as u32)) {
                    for (r, v) in row.iter_mut().zip(&x[p * n..(p + 1) * n]) {
                        *r -= c / k as f64 * v;
                    }
                }
            }
            row[q] -= 1.0 - c;
            row.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        })
        .reduce(|| 0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_satisfies_the_random_walk_equation() {
        // A ring where each node points to its 2 successors.
        let n = 30;
        let k = 2;
        let knn: Vec<u32> = (0..n)
            .flat_map(|i| [((i + 1) % n) as u32, ((i + 2) % n) as u32])
            .collect();
        let x = ppr_matrix(&knn, n, k, 0.85);
        assert!(ppr_residual(&x, &knn, n, k, 0.85) < 1e-12);
        // Columns sum to one: r sums to 1 when s does.
        for col in 0..n {
            let s: f64 = (0..n).map(|r| x[r * n + col]).sum();
            assert!((s - 1.0).abs() < 1e-12);
        }
    }
}
