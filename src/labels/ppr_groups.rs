//! Groups of keypoints for the grouped evaluation of Eq. ppr_solve ([`super::ppr::PprColumns`]).
//!
//! A group whose keypoints are all visible adds one precomputed sum of its `T_ppr` columns instead of the
//! columns, so the best groups are keypoints that are visible or hidden together. Two things hide a
//! keypoint: occluders and the image border, which hide neighbourhoods, and the back-face rule (Eq.
//! visib_inner), which hides the keypoints whose normals face away from the camera. A group therefore grows
//! through the k-NN graph, taking each time the neighbour whose back-face visibility over a sphere of
//! cameras differs least from the group's members.
//!
//! The grouping changes which f64 additions are made, never what is summed: the importance is the same up
//! to the order of f64 additions whatever the groups.

use crate::geometry::sphere::fibonacci_sphere;
use glam::DVec3;

/// Camera centres of the visibility patterns (Fibonacci sphere), and their distance from the bbox centre
/// in diameters (a typical training-view distance; the patterns hardly change between 4 and 10).
const PATTERN_VIEWS: usize = 256;
const PATTERN_DISTANCE: f64 = 4.0;
const WORDS: usize = PATTERN_VIEWS / 64;

/// Partitions the `n` keypoints into groups of at most `max(size, 1)`, in index (FPS) order: each
/// keypoint not yet grouped starts a group, which then takes, while it has fewer than that many members,
/// the not yet grouped k-NN neighbour of any member with the smallest summed Hamming distance between its
/// back-face visibility pattern (Eq. visib_inner from each camera centre) and the members' (lowest index
/// on ties). `knn` is row-major `(n, k)`.
pub fn covisible_groups(
    keypoints: &[DVec3],
    normals: &[DVec3],
    knn: &[u32],
    k: usize,
    centre: DVec3,
    diameter: f64,
    size: usize,
) -> Vec<Vec<u32>> {
    let n = keypoints.len();
    assert_eq!(normals.len(), n, "one normal per keypoint");
    assert_eq!(knn.len(), n * k, "k neighbours per keypoint");
    let patterns = visibility_patterns(keypoints, normals, centre, diameter);
    let pattern = |i: u32| &patterns[i as usize * WORDS..(i as usize + 1) * WORDS];
    let distance = |a: u32, b: u32| -> u32 {
        pattern(a)
            .iter()
            .zip(pattern(b))
            .map(|(x, y)| (x ^ y).count_ones())
            .sum()
    };
    let mut grouped = vec![false; n];
    let mut groups = Vec::new();
    for seed in 0..n as u32 {
        if grouped[seed as usize] {
            continue;
        }
        grouped[seed as usize] = true;
        let mut group = vec![seed];
        while group.len() < size.max(1) {
            let best = group
                .iter()
                .flat_map(|&m| &knn[m as usize * k..(m as usize + 1) * k])
                .copied()
                .filter(|&j| !grouped[j as usize])
                .map(|j| (group.iter().map(|&m| distance(j, m)).sum::<u32>(), j))
                .min();
            let Some((_, j)) = best else { break };
            grouped[j as usize] = true;
            group.push(j);
        }
        groups.push(group);
    }
    groups
}

/// Per keypoint, `WORDS` words of bits: bit `c` is the back-face rule from camera centre `c`,
/// `(C_c - p) . n_p > 0` with `C_c = centre + PATTERN_DISTANCE diameter f_c`.
fn visibility_patterns(
    keypoints: &[DVec3],
    normals: &[DVec3],
    centre: DVec3,
    diameter: f64,
) -> Vec<u64> {
    let cameras: Vec<DVec3> = fibonacci_sphere(PATTERN_VIEWS)
        .into_iter()
        .map(|f| centre + PATTERN_DISTANCE * diameter * f)
        .collect();
    let mut bits = vec![0u64; keypoints.len() * WORDS];
    for (i, (p, n)) in keypoints.iter().zip(normals).enumerate() {
        for (c, camera) in cameras.iter().enumerate() {
            if (*camera - *p).dot(*n) > 0.0 {
                bits[i * WORDS + c / 64] |= 1 << (c % 64);
            }
        }
    }
    bits
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Keypoints on the six faces of a cube, five per face in a row along the face, indexed row position
    /// first (so the k-NN of a face's first keypoint, which reach across the cube's edges, hold keypoints
    /// of other faces with lower indices than its face mates): the groups partition the keypoints, and
    /// each group of 5 is exactly one face, whose members see the same cameras.
    #[test]
    fn groups_partition_the_keypoints_and_follow_the_faces() {
        let mut keypoints = Vec::new();
        let mut normals = Vec::new();
        for s in 0..5 {
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    let mut n = DVec3::ZERO;
                    n[axis] = sign;
                    let u = DVec3::new(n.z.abs(), n.x.abs(), n.y.abs());
                    keypoints.push(n * 50.0 + u * (s as f64 - 2.0) * 20.0);
                    normals.push(n);
                }
            }
        }
        let n = keypoints.len();
        let k = 6;
        let mut knn = Vec::new();
        for i in 0..n {
            let mut others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
            others.sort_by(|&a, &b| {
                let (da, db) = (
                    keypoints[i].distance(keypoints[a]),
                    keypoints[i].distance(keypoints[b]),
                );
                da.total_cmp(&db).then(a.cmp(&b))
            });
            knn.extend(others[..k].iter().map(|&j| j as u32));
        }
        let groups = covisible_groups(&keypoints, &normals, &knn, k, DVec3::ZERO, 173.0, 5);
        let mut seen = vec![0; n];
        for g in &groups {
            assert!(!g.is_empty() && g.len() <= 5);
            for &j in g {
                seen[j as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "not a partition: {seen:?}");
        assert_eq!(groups.len(), 6, "{groups:?}");
        for g in &groups {
            let face = normals[g[0] as usize];
            assert!(g.iter().all(|&j| normals[j as usize] == face), "{g:?}");
        }
    }
}
