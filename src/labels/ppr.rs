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

/// `T_ppr` by columns, for the fast evaluation of Eq. ppr_solve: `r = T_ppr s = (1/N_vis) sum of the
/// columns j with V(j) = 1`, each column contiguous so the sum vectorises. Built once per object.
///
/// Optionally with a partition of the keypoints into groups (see [`super::ppr_groups`]) and the f64 sum of
/// each group's columns: a fully visible group adds its precomputed sum instead of its columns. The sum is
/// the same up to the order of f64 additions.
#[derive(Debug, Clone)]
pub struct PprColumns {
    n: usize,
    cols: Vec<f32>,
    /// The groups' members, one group after the other; group `g` is `members[starts[g]..starts[g + 1]]`.
    members: Vec<u32>,
    starts: Vec<usize>,
    /// Row-major (groups, n): the f64 sum of each group's columns, in member order.
    group_sums: Vec<f64>,
}

/// The largest group the label tables use ([`super::ppr_groups::covisible_groups`]).
pub const PPR_GROUP_SIZE: usize = 8;

impl PprColumns {
    /// From the card's row-major `(n, n)` `t_ppr`.
    pub fn from_row_major(t_ppr: &[f32], n: usize) -> PprColumns {
        assert_eq!(t_ppr.len(), n * n, "t_ppr must be n x n");
        let mut cols = vec![0f32; n * n];
        for i in 0..n {
            for j in 0..n {
                cols[j * n + i] = t_ppr[i * n + j];
            }
        }
        PprColumns {
            n,
            cols,
            members: Vec::new(),
            starts: vec![0],
            group_sums: Vec::new(),
        }
    }

    /// [`PprColumns::from_row_major`] with `groups`, which must partition `0..n` (each keypoint in exactly
    /// one group; a programming error otherwise).
    pub fn with_groups(t_ppr: &[f32], n: usize, groups: &[Vec<u32>]) -> PprColumns {
        let mut p = Self::from_row_major(t_ppr, n);
        let mut seen = vec![false; n];
        for g in groups {
            assert!(!g.is_empty(), "PPR groups must not be empty");
            for &j in g {
                assert!(
                    (j as usize) < n && !std::mem::replace(&mut seen[j as usize], true),
                    "PPR groups must partition the keypoints: {j} is out of range or repeated"
                );
            }
            p.members.extend_from_slice(g);
            p.starts.push(p.members.len());
        }
        assert!(
            seen.iter().all(|&s| s),
            "PPR groups must cover every keypoint"
        );
        p.group_sums = vec![0f64; groups.len() * n];
        for (g, members) in groups.iter().enumerate() {
            let sum = &mut p.group_sums[g * n..(g + 1) * n];
            for &j in members {
                for (a, &x) in sum
                    .iter_mut()
                    .zip(&p.cols[j as usize * n..(j as usize + 1) * n])
                {
                    *a += x as f64;
                }
            }
        }
        p
    }

    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of groups (0 without groups).
    pub fn groups(&self) -> usize {
        self.starts.len() - 1
    }

    /// Importance, Eq. ppr_solve with the restart vector of Eq. def_restart_vector; `r = 0` when nothing is
    /// visible. Equal to [`importance`] up to the order of the f64 additions.
    pub fn importance(&self, v: &[u8]) -> Vec<f64> {
        let n = self.n;
        let v = &v[..n];
        // Counts and compactions without data-dependent branches: visibility differs per instance, so
        // branches on it are mispredicted about half the time.
        let n_vis = super::batch_visibility::count_set(v);
        let mut acc = vec![0f64; n];
        if n_vis == 0 {
            return acc;
        }
        // The visible columns still to add one by one, compacted into `single[..m]`, and the fully
        // visible groups, `full[..f]`.
        let mut single = vec![0u32; n];
        let mut m = 0;
        let mut full = vec![0u32; self.groups()];
        let mut f = 0;
        if self.groups() == 0 {
            for (j, &x) in v.iter().enumerate() {
                single[m] = j as u32;
                m += (x != 0) as usize;
            }
        } else {
            // One pass per group: its visible members are appended to `single`, and taken back (a select,
            // not a branch) when that was all of them.
            for (g, w) in self.starts.windows(2).enumerate() {
                let members = &self.members[w[0]..w[1]];
                let start = m;
                for &j in members {
                    single[m] = j;
                    m += (v[j as usize] != 0) as usize;
                }
                let whole = m - start == members.len();
                full[f] = g as u32;
                f += whole as usize;
                m = if whole { start } else { m };
            }
        }
        sum_rows_f64(&mut acc, &self.group_sums, &full[..f]);
        sum_columns(&mut acc, &self.cols, &single[..m]);
        let w = 1.0 / n_vis as f64;
        for a in &mut acc {
            *a *= w;
        }
        acc
    }
}

crate::avx2_kernel!(
    /// `acc += sum of the columns `which` of the column-major `cols`` in f64, eight columns per pass over
    /// `acc`.
    fn sum_columns(acc: &mut [f64], cols: &[f32], which: &[u32]) => sum_columns_portable
);

crate::avx2_kernel!(
    /// `acc += sum of the rows `which` of the row-major f64 `rows``, four rows per pass over `acc`.
    fn sum_rows_f64(acc: &mut [f64], rows: &[f64], which: &[u32]) => sum_rows_f64_portable
);

#[inline(always)]
fn sum_rows_f64_portable(acc: &mut [f64], rows: &[f64], which: &[u32]) {
    let n = acc.len();
    let row = |g: u32| &rows[g as usize * n..(g as usize + 1) * n];
    let mut quads = which.chunks_exact(4);
    for q in &mut quads {
        let r: [&[f64]; 4] = std::array::from_fn(|k| row(q[k]));
        for i in 0..n {
            acc[i] += (r[0][i] + r[1][i]) + (r[2][i] + r[3][i]);
        }
    }
    for &g in quads.remainder() {
        for (a, &x) in acc.iter_mut().zip(row(g)) {
            *a += x;
        }
    }
}

#[inline(always)]
fn sum_columns_portable(acc: &mut [f64], cols: &[f32], which: &[u32]) {
    let n = acc.len();
    let col = |j: u32| &cols[j as usize * n..(j as usize + 1) * n];
    let mut octs = which.chunks_exact(8);
    for q in &mut octs {
        let c: [&[f32]; 8] = std::array::from_fn(|k| col(q[k]));
        for i in 0..n {
            let a = (c[0][i] as f64 + c[1][i] as f64) + (c[2][i] as f64 + c[3][i] as f64);
            let b = (c[4][i] as f64 + c[5][i] as f64) + (c[6][i] as f64 + c[7][i] as f64);
            acc[i] += a + b;
        }
    }
    for &j in octs.remainder() {
        for (a, &x) in acc.iter_mut().zip(col(j)) {
            *a += x as f64;
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A 9 x 9 `T_ppr` with entries of very different magnitudes.
    fn t_ppr() -> Vec<f32> {
        (0..81)
            .map(|x| ((x * 37 % 23) as f32 + 1.0) * 10f32.powi(-(x % 5)))
            .collect()
    }

    /// Groups {0,1,2} whole, {3,4,5} partial, {6,7,8} hidden, and every other pattern of the 9
    /// keypoints: the grouped importance equals the plain one, and so does the layout without groups.
    #[test]
    fn grouped_importance_equals_the_plain_sum() {
        let t = t_ppr();
        let groups = vec![vec![0, 1, 2], vec![5, 3, 4], vec![8, 6, 7]];
        let grouped = PprColumns::with_groups(&t, 9, &groups);
        let plain = PprColumns::from_row_major(&t, 9);
        assert_eq!((grouped.groups(), plain.groups()), (3, 0));
        let mut patterns = vec![vec![1, 1, 1, 1, 0, 1, 0, 0, 0]];
        patterns.extend((0..512u32).map(|bits| (0..9).map(|i| (bits >> i & 1) as u8).collect()));
        for v in patterns {
            let want = importance(&t, &v);
            for got in [grouped.importance(&v), plain.importance(&v)] {
                for i in 0..9 {
                    assert!(
                        (got[i] - want[i]).abs() <= 1e-15 * want[i].abs(),
                        "{v:?}: entry {i}: {} vs {}",
                        got[i],
                        want[i]
                    );
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "out of range or repeated")]
    fn groups_with_a_repeated_keypoint_are_refused() {
        PprColumns::with_groups(&t_ppr(), 9, &[vec![0, 1, 2, 3], vec![3, 4, 5, 6, 7, 8]]);
    }

    #[test]
    #[should_panic(expected = "out of range or repeated")]
    fn groups_with_a_keypoint_out_of_range_are_refused() {
        PprColumns::with_groups(&t_ppr(), 9, &[vec![0, 1, 2, 3, 4, 5, 6, 7, 9]]);
    }

    #[test]
    #[should_panic(expected = "cover every keypoint")]
    fn groups_missing_a_keypoint_are_refused() {
        PprColumns::with_groups(&t_ppr(), 9, &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);
    }

    #[test]
    #[should_panic(expected = "must not be empty")]
    fn empty_groups_are_refused() {
        PprColumns::with_groups(&t_ppr(), 9, &[vec![0, 1, 2, 3, 4, 5, 6, 7, 8], vec![]]);
    }
}
