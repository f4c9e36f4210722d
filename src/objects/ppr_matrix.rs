//! The precomputed Personalized-PageRank matrix of a k-NN graph.

use rayon::prelude::*;

/// `T_ppr = (1-c)(I - cT)^{-1}` with `T = A^T / k` (Eqs. def_transition_matrix, ppr_precompute_coef),
/// `A` the adjacency of the directed k-NN graph (`knn` row-major `(n, k)`: edge p → each neighbour).
///
/// Solved by Gauss-Jordan elimination in f64 with partial pivoting (the matrix is strictly diagonally
/// dominant by columns, so pivots stay on the diagonal and the solve is stable). Returns row-major `(n, n)`.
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
    for j in 0..n {
        let piv = (j..n)
            .max_by(|&x, &y| a[x * w + j].abs().total_cmp(&a[y * w + j].abs()).then(y.cmp(&x)))
            .expect("non-empty range");
        if piv != j {
            for col in 0..w {
                a.swap(j * w + col, piv * w + col);
            }
        }
        let inv = 1.0 / a[j * w + j];
        for col in j..w {
            a[j * w + col] *= inv;
        }
        let pivot_row: Vec<f64> = a[j * w..(j + 1) * w].to_vec();
        a.par_chunks_mut(w).enumerate().for_each(|(i, row)| {
            if i == j {
                return;
            }
            let f = row[j];
            if f != 0.0 {
                for col in j..w {
                    row[col] -= f * pivot_row[col];
                }
            }
        });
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
