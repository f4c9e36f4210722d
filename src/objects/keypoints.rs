//! Farthest point sampling over keypoint candidates, exactly as CheckerPose (DESIGN section 4): the surface
//! vertices of a mesh, followed by surface samples when it has fewer than N (see `card::mesh_keypoints`).

use glam::DVec3;

/// The result of FPS: emitted vertex ids and the distance each had when it was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct FpsResult {
    pub ids: Vec<usize>,
    pub distances: Vec<f64>,
}

/// CheckerPose-exact FPS: `c` = bbox centre; `dist[i] = 10 |bbox max - bbox min|`; `far = c`; repeated
/// `n` times: `dist = min(dist, |x - far|)`, `i = argmax(dist)` (lowest index on ties), emit `i`,
/// `far = x_i`. The bbox centre thus acts as a member of the set and every prefix is evenly spread.
///
/// An emitted point is never emitted again: once only duplicates of emitted positions remain (distance
/// 0), they are emitted in index order, so the ids stay distinct; before that this is exactly the rule
/// above (an emitted point's distance is 0 from then on and never wins).
///
/// At most `points.len()` ids are emitted.
pub fn farthest_point_sampling(points: &[DVec3], n: usize) -> FpsResult {
    let n = n.min(points.len());
    if n == 0 {
        return FpsResult {
            ids: Vec::new(),
            distances: Vec::new(),
        };
    }
    let (lo, hi) = super::mesh::bbox_of(points);
    let mut far = 0.5 * (lo + hi);
    let mut dist = vec![10.0 * (hi - lo).length(); points.len()];
    let mut ids = Vec::with_capacity(n);
    let mut distances = Vec::with_capacity(n);
    for _ in 0..n {
        let mut best = usize::MAX;
        let mut best_d = f64::NEG_INFINITY;
        for (i, (p, d)) in points.iter().zip(dist.iter_mut()).enumerate() {
            if *d < 0.0 {
                continue; // emitted
            }
            let e = (*p - far).length();
            if e < *d {
                *d = e;
            }
            // Strictly greater: the lowest index wins ties.
            if *d > best_d {
                best_d = *d;
                best = i;
            }
        }
        ids.push(best);
        distances.push(best_d);
        dist[best] = -1.0;
        far = points[best];
    }
    FpsResult { ids, distances }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_pick_is_the_brute_force_argmax() {
        let pts: Vec<DVec3> = (0..300)
            .map(|i| {
                let t = i as f64 * 0.37;
                DVec3::new(t.sin() * 20.0, (1.7 * t).cos() * 15.0, (i % 17) as f64)
            })
            .collect();
        let r = farthest_point_sampling(&pts, 64);
        let (lo, hi) = crate::objects::mesh::bbox_of(&pts);
        let mut set = vec![0.5 * (lo + hi)];
        for (k, &id) in r.ids.iter().enumerate() {
            let d = |p: &DVec3| {
                set.iter()
                    .map(|s| (*p - *s).length())
                    .fold(f64::INFINITY, f64::min)
            };
            let best = (0..pts.len())
                .max_by(|&a, &b| d(&pts[a]).total_cmp(&d(&pts[b])).then(b.cmp(&a)))
                .unwrap();
            assert_eq!(id, best, "pick {k}");
            assert_eq!(r.distances[k], d(&pts[id]));
            set.push(pts[id]);
        }
        assert!(r.distances.windows(2).all(|w| w[1] <= w[0]));
        // Every point once, duplicated positions included: distinct ids, distance 0 once only
        // duplicates of emitted positions remain.
        let mut twice = pts[..50].to_vec();
        twice.extend_from_slice(&pts[..50]);
        let all = farthest_point_sampling(&twice, 100);
        let mut ids = all.ids.clone();
        ids.sort();
        assert_eq!(ids, (0..100).collect::<Vec<_>>());
        assert!(all.distances[..50].iter().all(|&d| d > 0.0));
        assert!(all.distances[50..].iter().all(|&d| d == 0.0));
    }
}
