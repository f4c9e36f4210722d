//! Growing a convex decomposition's parts into each other. The drop's engine takes one contact
//! manifold per pair of convex parts, and a manifold's normal is the shortest way out of that one
//! part. Where an object presses into another next to the face on which two of its parts meet, the
//! shortest way out of each part is through that inner face, sideways into the other part: the two
//! manifolds push against each other and the meshes stay interpenetrated by millimetres while the
//! colliders overlap by a tenth of one (what the mixed piles of docs/job-spec.md showed). Parts that
//! overlap their neighbours by more than a contact's depth give normals that leave through the
//! surface.
//!
//! Each part takes, neighbour by neighbour, the points of the neighbour's surface within
//! [`GROWTH_REACH_MM`] of its hull (or half, or a quarter of that), the farthest whose hull stays
//! within [`GROWTH_TOLERANCE_MM`] of the union of the original parts' hulls, so that growing never
//! lets a support stand further from the surface than that (a bowl's cavity and a torus's hole stay
//! open, a crease VHACD cut at stays cut).

use crate::scene::collider::{bounds, hull_mesh, hull_planes, outside, within};
use glam::DVec3;

/// How far (mm) a part may grow into a neighbour: past the depth at which the drop's contacts
/// settle (docs/job-spec.md, "The drop's contacts, measured").
pub const GROWTH_REACH_MM: f64 = 3.0;

/// How far (mm) a grown part's hull may stand outside the original parts' hulls.
pub const GROWTH_TOLERANCE_MM: f64 = 0.5;

/// The spacing (mm) of the surface points a part grows by.
pub const SAMPLE_SPACING_MM: f64 = 1.0;

/// Sub-triangles smaller than this (mm, longest edge) whose corners are within tolerance are taken
/// as within it: the distance to a union of convex sets changes by at most the step, so the bound
/// holds to the tolerance plus this over the square root of three.
const FINEST_EDGE_MM: f64 = 0.25;

/// Points on triangles `triangles` of `positions` (mm) at most `spacing` apart along each triangle's
/// longest edge: each triangle's barycentric grid.
pub fn surface_samples(positions: &[DVec3], triangles: &[[u32; 3]], spacing: f64) -> Vec<DVec3> {
    let mut out = Vec::new();
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let longest = (a - b).length().max((b - c).length()).max((c - a).length());
        let n = ((longest / spacing).ceil() as usize).clamp(1, 64);
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                out.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    out
}

/// A convex hull by its face planes and its bounding box (mm).
struct Hull {
    planes: Vec<(DVec3, f64)>,
    lo: DVec3,
    hi: DVec3,
}

/// Whether every point of the triangle `t` lies within `tol` of some hull of `hulls` (in the order
/// they are tried; a hull whose box lies farther than `tol` from the triangle's is skipped). Exact
/// where one hull holds all three corners to `tol` (the distance to a convex set is convex, so its
/// largest value on a triangle is at a corner); elsewhere the triangle is split in four down to
/// [`FINEST_EDGE_MM`]. False as soon as one corner lies farther than `tol` from every hull.
fn triangle_within(t: [DVec3; 3], hulls: &[&Hull], tol: f64) -> bool {
    let (lo, hi) = bounds(&t);
    let mut corner_ok = [false; 3];
    for h in hulls {
        if (h.lo - hi).max_element() > tol || (lo - h.hi).max_element() > tol {
            continue;
        }
        let ok = t.map(|p| within(&h.planes, p, tol));
        if ok.iter().all(|&x| x) {
            return true;
        }
        for k in 0..3 {
            corner_ok[k] |= ok[k];
        }
    }
    if !corner_ok.iter().all(|&ok| ok) {
        return false;
    }
    let [a, b, c] = t;
    let longest = (a - b).length().max((b - c).length()).max((c - a).length());
    if longest <= FINEST_EDGE_MM {
        return true;
    }
    let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
        .into_iter()
        .all(|s| triangle_within(s, hulls, tol))
}

/// `parts` (convex point sets, mm) grown into their neighbours (module doc): part `k` takes, for
/// each other part `j` in order, the points of `surface[j]` (part `j`'s surface) lying within
/// `reach` mm outside its original hull, or within half or a quarter of that, the first whose hull
/// stays within `tol` of the original parts' hulls. A part comes back as its hull's vertices; one
/// that could not grow comes back as it was. Each part grows from the originals alone, so the result
/// does not depend on the order parts are grown in.
pub fn grow_parts(
    parts: &[Vec<DVec3>],
    surface: &[Vec<DVec3>],
    reach: f64,
    tol: f64,
) -> Vec<Vec<DVec3>> {
    let originals: Vec<Hull> = parts
        .iter()
        .map(|p| {
            let (lo, hi) = bounds(p);
            Hull {
                planes: hull_planes(p),
                lo,
                hi,
            }
        })
        .collect();
    if originals.iter().any(|h| h.planes.is_empty()) || surface.len() != parts.len() {
        return parts.to_vec();
    }
    (0..parts.len())
        .map(|k| {
            let (lo, hi) = (originals[k].lo - reach, originals[k].hi + reach);
            let mut grown = parts[k].clone();
            for (j, theirs) in surface.iter().enumerate() {
                if j == k
                    || (originals[j].lo - hi).max_element() > 0.0
                    || (lo - originals[j].hi).max_element() > 0.0
                {
                    continue;
                }
                let near: Vec<(f64, DVec3)> = theirs
                    .iter()
                    .filter(|s| lo.cmple(**s).all() && s.cmple(hi).all())
                    .map(|s| (outside(&originals[k].planes, *s), *s))
                    .filter(|(d, _)| *d > 0.0 && *d <= reach)
                    .collect();
                if near.is_empty() {
                    continue;
                }
                // The two parts' own hulls first (they hold most faces), then the rest.
                let hulls: Vec<&Hull> = [k, j]
                    .into_iter()
                    .chain((0..parts.len()).filter(|&i| i != k && i != j))
                    .map(|i| &originals[i])
                    .collect();
                for r in [reach, reach / 2.0, reach / 4.0] {
                    let mut trial = grown.clone();
                    trial.extend(near.iter().filter(|(d, _)| *d <= r).map(|(_, s)| *s));
                    let Some((v, f)) = hull_mesh(&trial) else {
                        continue;
                    };
                    if f.iter()
                        .all(|t| triangle_within(t.map(|i| v[i as usize]), &hulls, tol))
                    {
                        grown = v;
                        break;
                    }
                }
            }
            grown
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 8 corners of the box `lo..hi` and its 12 triangles.
    fn cuboid(lo: DVec3, hi: DVec3) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let corners: Vec<DVec3> = (0..8)
            .map(|i| {
                DVec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        let quads = [
            [0, 2, 6, 4],
            [1, 5, 7, 3],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 1, 3, 2],
            [4, 6, 7, 5],
        ];
        let tris = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (corners, tris)
    }

    fn grow(boxes: &[(DVec3, DVec3)]) -> Vec<Vec<DVec3>> {
        let (parts, surface): (Vec<_>, Vec<_>) = boxes
            .iter()
            .map(|(lo, hi)| {
                let (c, t) = cuboid(*lo, *hi);
                let s = surface_samples(&c, &t, SAMPLE_SPACING_MM);
                (c, s)
            })
            .unzip();
        grow_parts(&parts, &surface, GROWTH_REACH_MM, GROWTH_TOLERANCE_MM)
    }

    /// Two halves of a box: each grows across the cut by the reach (to the samples' spacing), keeps
    /// what it had, and stays inside the box.
    #[test]
    fn halves_of_a_box_grow_across_their_cut_by_the_reach() {
        let v = |x, y, z| DVec3::new(x, y, z);
        let grown = grow(&[
            (v(-20.0, -10.0, -10.0), v(0.0, 10.0, 10.0)),
            (v(0.0, -10.0, -10.0), v(20.0, 10.0, 10.0)),
        ]);
        let reach = |p: &[DVec3], sign: f64| p.iter().map(|q| sign * q.x).fold(f64::MIN, f64::max);
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let r = reach(&grown[k], sign);
            assert!(
                (GROWTH_REACH_MM - SAMPLE_SPACING_MM..=GROWTH_REACH_MM + 1e-6).contains(&r),
                "part {k} reaches {r} mm past the cut"
            );
            let planes = hull_planes(&grown[k]);
            let (corners, _) = cuboid(
                v(-20.0 * sign.max(0.0), -10.0, -10.0),
                v(20.0 * (-sign).max(0.0), 10.0, 10.0),
            );
            assert!(corners.iter().all(|c| outside(&planes, *c) <= 1e-3));
            for p in &grown[k] {
                assert!(p.abs().cmple(v(20.0, 10.0, 10.0) + 1e-6).all(), "{p}");
            }
        }
    }

    /// An L of two boxes: growth fills the notch of its concave corner by at most the tolerance.
    #[test]
    fn an_ls_concave_corner_stays_open() {
        let v = |x, y, z| DVec3::new(x, y, z);
        let boxes = [
            (v(0.0, 0.0, 0.0), v(40.0, 10.0, 10.0)),
            (v(0.0, 10.0, 0.0), v(10.0, 40.0, 10.0)),
        ];
        let grown = grow(&boxes);
        let hulls: Vec<_> = grown.iter().map(|g| hull_planes(g)).collect();
        // Points in the notch farther from both arms than the tolerance (and the sub-triangles'
        // step) lie in no grown part.
        let margin = GROWTH_TOLERANCE_MM + FINEST_EDGE_MM;
        for a in 1..40 {
            for b in 1..40 {
                let (dx, dy) = (a as f64 * 0.25, b as f64 * 0.25);
                if dx.min(dy) > margin {
                    let p = v(10.0 + dx, 10.0 + dy, 5.0);
                    for h in &hulls {
                        assert!(outside(h, p) > 0.0, "{p} is in a grown part");
                    }
                }
            }
        }
        // Each arm still holds its own box.
        for (g, (lo, hi)) in grown.iter().zip(boxes) {
            let planes = hull_planes(g);
            assert!(cuboid(lo, hi)
                .0
                .iter()
                .all(|c| outside(&planes, *c) <= 1e-3));
        }
    }

    /// The coverage test against a brute force: points sampled densely on a triangle that bridges
    /// two boxes, each measured against both hulls.
    #[test]
    fn triangle_within_agrees_with_dense_sampling() {
        let v = |x, y, z| DVec3::new(x, y, z);
        let hulls: Vec<Hull> = [
            (v(0.0, 0.0, 0.0), v(10.0, 10.0, 10.0)),
            (v(10.0, 0.0, 0.0), v(20.0, 10.0, 11.0)),
        ]
        .iter()
        .map(|(lo, hi)| Hull {
            planes: hull_planes(&cuboid(*lo, *hi).0),
            lo: *lo,
            hi: *hi,
        })
        .collect();
        let refs: Vec<&Hull> = hulls.iter().collect();
        for top in [10.2, 10.45, 10.6, 11.0, 11.5] {
            // From the lower box's top to the higher box's top, lifted in the middle to `top`.
            let t = [v(2.0, 5.0, 10.0), v(18.0, 5.0, 11.0), v(10.0, 8.0, top)];
            let n = 400;
            let mut worst = 0f64;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (a, b) = (i as f64 / n as f64, j as f64 / n as f64);
                    let p = t[0] + (t[1] - t[0]) * a + (t[2] - t[0]) * b;
                    let d = refs
                        .iter()
                        .map(|h| outside(&h.planes, p))
                        .fold(f64::MAX, f64::min);
                    worst = worst.max(d);
                }
            }
            let tol = GROWTH_TOLERANCE_MM;
            let within = triangle_within(t, &refs, tol);
            if worst <= tol {
                assert!(
                    within,
                    "top {top}: worst {worst} within tolerance but refused"
                );
            } else if worst > tol + FINEST_EDGE_MM {
                assert!(!within, "top {top}: worst {worst} over tolerance but taken");
            }
        }
    }
}
