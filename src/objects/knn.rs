//! k-nearest-neighbour graph of keypoints, ordered by (distance, index), self excluded.

use glam::DVec3;
use rayon::prelude::*;

/// For each point, the indices of its `k` nearest other points ordered by (distance, index).
/// Row-major `(n, k)`. Requires `k < points.len()`.
pub fn knn_graph(points: &[DVec3], k: usize) -> Vec<u32> {
    let n = points.len();
    assert!(k < n, "k must be below the number of points");
    let rows: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut d: Vec<(f64, u32)> = (0..n)
                .filter(|&j| j != i)
                .map(|j| ((points[j] - points[i]).length(), j as u32))
                .collect();
            let cmp = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            d.select_nth_unstable_by(k - 1, cmp);
            let mut head = d[..k].to_vec();
            head.sort_by(cmp);
            head.into_iter().map(|x| x.1).collect()
        })
        .collect();
    rows.concat()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_full_sort_with_ties() {
        // A grid has many exact distance ties: the (distance, index) order must hold.
        let pts: Vec<DVec3> = (0..64)
            .map(|i| DVec3::new((i % 4) as f64, ((i / 4) % 4) as f64, (i / 16) as f64))
            .collect();
        let k = 7;
        let g = knn_graph(&pts, k);
        for i in 0..pts.len() {
            let mut all: Vec<(f64, u32)> = (0..pts.len())
                .filter(|&j| j != i)
                .map(|j| ((pts[j] - pts[i]).length(), j as u32))
                .collect();
            all.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.1.cmp(&b.1)));
            let expect: Vec<u32> = all[..k].iter().map(|x| x.1).collect();
            assert_eq!(&g[i * k..(i + 1) * k], &expect[..], "row {i}");
        }
    }
}
