//! Exact nearest-neighbour distances among a model's points, for ADD-S: a k-d tree built once per
//! model (median splits on the widest axis, leaves of up to 8 points), queried in the model frame.
//! bop_toolkit's `adi` uses scipy's `cKDTree` for the same query.

use glam::DVec3;

const LEAF: usize = 8;

/// A k-d tree over points; nodes are implicit in the permuted point order.
#[derive(Debug, Clone)]
pub struct PointTree {
    points: Vec<DVec3>,
    nodes: Vec<Node>,
}

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf {
        start: usize,
        end: usize,
    },
    Split {
        axis: usize,
        value: f64,
        left: usize,
        right: usize,
    },
}

impl PointTree {
    pub fn new(points: &[DVec3]) -> PointTree {
        let mut t = PointTree {
            points: points.to_vec(),
            nodes: Vec::new(),
        };
        if !points.is_empty() {
            t.build(0, points.len());
        }
        t
    }

    /// Builds the node of `points[start..end]`; returns its index.
    fn build(&mut self, start: usize, end: usize) -> usize {
        let at = self.nodes.len();
        self.nodes.push(Node::Leaf { start, end });
        if end - start <= LEAF {
            return at;
        }
        let (lo, hi) = self.points[start..end]
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        let ext = hi - lo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = start + (end - start) / 2;
        self.points[start..end]
            .select_nth_unstable_by(mid - start, |a, b| a[axis].total_cmp(&b[axis]));
        let value = self.points[mid][axis];
        let left = self.build(start, mid);
        let right = self.build(mid, end);
        self.nodes[at] = Node::Split {
            axis,
            value,
            left,
            right,
        };
        at
    }

    /// The distance from `q` to the nearest point (infinite for an empty tree).
    pub fn nearest_distance(&self, q: DVec3) -> f64 {
        if self.nodes.is_empty() {
            return f64::INFINITY;
        }
        let mut best = f64::INFINITY;
        self.search(0, q, &mut best);
        best.sqrt()
    }

    fn search(&self, node: usize, q: DVec3, best: &mut f64) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for p in &self.points[start..end] {
                    *best = best.min((*p - q).length_squared());
                }
            }
            Node::Split {
                axis,
                value,
                left,
                right,
            } => {
                let d = q[axis] - value;
                let (near, far) = if d < 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                self.search(near, q, best);
                if d * d < *best {
                    self.search(far, q, best);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Equal to brute force on random clouds, duplicates and queries far outside included.
    #[test]
    fn nearest_distances_equal_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [1usize, 7, 9, 100, 1000] {
            let mut pts: Vec<DVec3> = (0..n)
                .map(|_| {
                    DVec3::new(
                        rng.random(),
                        rng.random::<f64>() * 3.0,
                        rng.random::<f64>() * 0.1,
                    )
                })
                .collect();
            pts.extend_from_slice(&pts.clone()[..n / 3]);
            let tree = PointTree::new(&pts);
            for _ in 0..200 {
                let q = DVec3::new(rng.random(), rng.random(), rng.random()) * 4.0 - 1.0;
                let brute = pts
                    .iter()
                    .map(|p| (*p - q).length_squared())
                    .fold(f64::INFINITY, f64::min)
                    .sqrt();
                assert_eq!(tree.nearest_distance(q), brute);
            }
        }
        assert_eq!(
            PointTree::new(&[]).nearest_distance(DVec3::ZERO),
            f64::INFINITY
        );
    }
}
