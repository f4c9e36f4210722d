//! Chamfer distance between point sets (DESIGN section 11; the paper's reconstruction-error table):
//! the symmetric mean nearest-neighbour distance, with the nearest neighbours found in a uniform grid.

use glam::DVec3;

/// The Chamfer distance of two point sets: the mean nearest-neighbour distance from `a` to `b`, from `b`
/// to `a`, and their average (the symmetric value reported).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chamfer {
    pub a_to_b: f64,
    pub b_to_a: f64,
    pub symmetric: f64,
}

/// A uniform grid over a point set for nearest-neighbour queries.
pub struct PointGrid<'a> {
    points: &'a [DVec3],
    lo: DVec3,
    cell: f64,
    dims: [i64; 3],
    /// Start of each cell's points in `order` (CSR), `dims` product + 1 entries.
    starts: Vec<u32>,
    order: Vec<u32>,
}

impl<'a> PointGrid<'a> {
    /// A grid of about 2 points per cell. `points` must not be empty.
    pub fn new(points: &'a [DVec3]) -> PointGrid<'a> {
        let (lo, hi) = points.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l, h), p| (l.min(*p), h.max(*p)),
        );
        let ext = (hi - lo).max(DVec3::splat(1e-9));
        let vol = ext.x * ext.y * ext.z;
        let cell = (vol * 2.0 / points.len() as f64)
            .cbrt()
            .max(ext.max_element() / 256.0);
        let dims = [0, 1, 2].map(|k| ((ext[k] / cell).floor() as i64 + 1).max(1));
        let mut grid = PointGrid {
            points,
            lo,
            cell,
            dims,
            starts: Vec::new(),
            order: Vec::new(),
        };
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        let idx: Vec<usize> = points
            .iter()
            .map(|p| grid.index(grid.cell_of(*p)))
            .collect();
        let mut starts = vec![0u32; cells + 1];
        for &i in &idx {
            starts[i + 1] += 1;
        }
        for i in 0..cells {
            starts[i + 1] += starts[i];
        }
        let mut fill = starts.clone();
        let mut order = vec![0u32; points.len()];
        for (p, &i) in idx.iter().enumerate() {
            order[fill[i] as usize] = p as u32;
            fill[i] += 1;
        }
        grid.starts = starts;
        grid.order = order;
        grid
    }

    fn cell_of(&self, p: DVec3) -> [i64; 3] {
        [0, 1, 2]
            .map(|k| (((p[k] - self.lo[k]) / self.cell).floor() as i64).clamp(0, self.dims[k] - 1))
    }

    fn index(&self, c: [i64; 3]) -> usize {
        ((c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]) as usize
    }

    /// The distance from `q` to the nearest point of the set: cells are visited in rings of growing
    /// Chebyshev radius r around q's (clamped) cell, stopping once the best distance cannot be beaten by
    /// a point in a farther ring.
    pub fn nearest_distance(&self, q: DVec3) -> f64 {
        let c = self.cell_of(q);
        let max_r = self.dims.iter().copied().max().unwrap_or(1);
        let mut best2 = f64::INFINITY;
        for r in 0..=max_r {
            for z in (c[2] - r).max(0)..=(c[2] + r).min(self.dims[2] - 1) {
                for y in (c[1] - r).max(0)..=(c[1] + r).min(self.dims[1] - 1) {
                    let on_shell = (z - c[2]).abs() == r || (y - c[1]).abs() == r;
                    let step = if on_shell { 1 } else { 2 * r.max(1) };
                    let mut x = c[0] - r;
                    while x <= c[0] + r {
                        if x >= 0 && x < self.dims[0] {
                            let i = self.index([x, y, z]);
                            for &p in
                                &self.order[self.starts[i] as usize..self.starts[i + 1] as usize]
                            {
                                best2 = best2.min((self.points[p as usize] - q).length_squared());
                            }
                        }
                        x += step;
                    }
                }
            }
            // A point in a ring > r is more than r cells from q along some axis (also when q lies
            // outside the grid: its cell is then the clamped one, on the side facing q).
            let bound = r as f64 * self.cell;
            if best2 <= bound * bound {
                break;
            }
        }
        best2.sqrt()
    }
}

/// The mean nearest-neighbour distance from each point of `from` to the set of `grid` (summed in order,
/// so the value does not depend on threads).
fn mean_nearest(from: &[DVec3], grid: &PointGrid) -> f64 {
    let sum: f64 = from.iter().map(|p| grid.nearest_distance(*p)).sum();
    sum / from.len() as f64
}

/// The Chamfer distance of two non-empty point sets.
pub fn chamfer_distance(a: &[DVec3], b: &[DVec3]) -> Chamfer {
    let a_to_b = mean_nearest(a, &PointGrid::new(b));
    let b_to_a = mean_nearest(b, &PointGrid::new(a));
    Chamfer {
        a_to_b,
        b_to_a,
        symmetric: 0.5 * (a_to_b + b_to_a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scatter(n: usize, seed: u64, scale: DVec3, shift: DVec3) -> Vec<DVec3> {
        let mut s = seed;
        let mut r = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| DVec3::new(r(), r() * r(), r().powi(3)) * scale + shift)
            .collect()
    }

    #[test]
    fn nearest_distance_equals_brute_force() {
        let pts = scatter(3000, 1, DVec3::new(100.0, 40.0, 10.0), DVec3::ZERO);
        let grid = PointGrid::new(&pts);
        // Queries inside, near and far outside the set's box.
        let queries = scatter(
            500,
            2,
            DVec3::new(300.0, 200.0, 100.0),
            DVec3::splat(-100.0),
        );
        for q in queries {
            let brute = pts
                .iter()
                .map(|p| (*p - q).length())
                .fold(f64::INFINITY, f64::min);
            assert_eq!(grid.nearest_distance(q), brute, "{q}");
        }
    }

    #[test]
    fn chamfer_of_known_sets() {
        let a = scatter(2000, 3, DVec3::splat(50.0), DVec3::ZERO);
        let c = chamfer_distance(&a, &a);
        assert_eq!(c.symmetric, 0.0);
        // A pure shift by 1 mm along x, much less than the spacing is not exact, but a single point
        // shifted gives its distance exactly.
        let p = [DVec3::new(1.0, 2.0, 3.0)];
        let q = [DVec3::new(4.0, 6.0, 3.0)];
        let c = chamfer_distance(&p, &q);
        assert_eq!((c.a_to_b, c.b_to_a, c.symmetric), (5.0, 5.0, 5.0));
        let b = scatter(1500, 4, DVec3::splat(50.0), DVec3::new(5.0, 0.0, 0.0));
        let brute = |x: &[DVec3], y: &[DVec3]| {
            x.iter()
                .map(|p| {
                    y.iter()
                        .map(|q| (*p - *q).length())
                        .fold(f64::INFINITY, f64::min)
                })
                .sum::<f64>()
                / x.len() as f64
        };
        let c = chamfer_distance(&a, &b);
        assert!((c.a_to_b - brute(&a, &b)).abs() < 1e-9);
        assert!((c.b_to_a - brute(&b, &a)).abs() < 1e-9);
    }
}
