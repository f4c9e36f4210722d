//! Caps for a mesh's holes, so that a mesh with an open side has an inside: every boundary loop (a
//! cycle of edges that only one triangle has) triangulated by ear clipping in the plane of its
//! Newell normal (its vector area).
//!
//! The rigid-body drop needs an inside twice: parry's VHACD fills a mesh's voxels from the outside
//! in, so an open side lets the fill run through the whole object and leaves its parts a shell; and
//! the pile's check on the meshes ([`crate::scene::mesh_depth`]) tells inside from outside by the
//! parity of a ray's crossings, which a hole miscounts. Linemod's lamp (obj_000014) is a scan with
//! its front open (one loop of 198 edges, 117 mm across, flat to 0.8 mm rms); the built-in mug's
//! handle is a tube whose open ends lie inside the mug's wall. Capped, both are closed surfaces: each
//! cap triangle runs along the loop's edges the other way from the triangle beside it, so that a
//! consistently oriented mesh stays so.
//!
//! Only the drop's copy of a mesh is capped; what is rendered and labelled keeps the mesh as read.

use super::mesh::{position_key, Mesh};
use glam::{DVec2, DVec3};
use std::collections::{HashMap, HashSet};
use std::fmt;

/// The longest boundary loop capped (edges): ear clipping and the simplicity check take time
/// quadratic in a loop's length.
pub const MAX_LOOP_EDGES: usize = 4096;

/// The most work spent on one mesh's caps, in segment and corner tests (the simplicity checks' and
/// ear clipping's, over all its loops; about half a second: a circle of 4,095 edges takes an eighth
/// of it, in 62 ms on a release build), so that a mesh of many long or
/// intricate holes is refused rather than capped for minutes.
pub const MAX_CAP_WORK: usize = 1 << 27;

/// Why a mesh's holes were not capped (the mesh is then used as it is).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NotCapped {
    /// An edge with more than two triangles: the surface is not a manifold and has no one inside.
    NonManifoldEdge,
    /// Two holes meet at a vertex, or the triangles around a hole disagree on their orientation, so
    /// that its edges do not form one cycle.
    TangledBoundary,
    /// A loop longer than [`MAX_LOOP_EDGES`].
    LoopTooLong,
    /// Holes whose capping would take more than [`MAX_CAP_WORK`].
    TooCostly,
    /// A loop that crosses itself seen along its Newell normal (its vector area), or one that ear
    /// clipping finds no ear of.
    NotSimple(usize),
    /// A cap would run along an edge the mesh already has (a rim folded over its hole), or would lie
    /// on the mesh's own surface (an open sheet, whose "cap" is the sheet again).
    CapOnSurface,
    /// Capped, the mesh is still not closed.
    StillOpen,
}

impl fmt::Display for NotCapped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NotCapped::NonManifoldEdge => write!(f, "an edge is shared by more than two triangles"),
            NotCapped::TangledBoundary => {
                write!(f, "its open edges do not form separate oriented loops")
            }
            NotCapped::LoopTooLong => {
                write!(f, "a hole's loop has more than {MAX_LOOP_EDGES} edges")
            }
            NotCapped::TooCostly => write!(f, "its holes are too many and too long to cap"),
            NotCapped::NotSimple(n) => {
                write!(
                    f,
                    "a hole's loop of {n} edges crosses itself seen along its normal"
                )
            }
            NotCapped::CapOnSurface => write!(
                f,
                "a cap would lie on the mesh's own surface (an open sheet, or a rim folded over \
                 its hole)"
            ),
            NotCapped::StillOpen => write!(f, "capped, it is still not closed"),
        }
    }
}

/// The triangles (indices into `mesh.positions`) that cap every hole of `mesh`, with the number of
/// holes; none where the mesh is closed. Vertices at one place (split at seams) are matched by
/// position ([`position_key`]) and zero-area triangles (a lathe's pole) ignored, as
/// [`crate::scene::mesh_depth::is_closed`] does, so that adding the caps makes it closed.
pub fn hole_caps(mesh: &Mesh) -> Result<(Vec<[u32; 3]>, usize), NotCapped> {
    // Each position's first vertex stands for all vertices there.
    let mut first: HashMap<[i64; 3], u32> = HashMap::with_capacity(mesh.positions.len());
    let weld: Vec<u32> = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| *first.entry(position_key(*p)).or_insert(i as u32))
        .collect();
    // Directed edges of the triangles, and how many triangles each undirected edge has.
    let mut count: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.triangles.len() * 3 / 2);
    let mut directed: Vec<(u32, u32)> = Vec::with_capacity(mesh.triangles.len() * 3);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| weld[i as usize]);
        if a == b || b == c || c == a {
            continue;
        }
        for (p, q) in [(a, b), (b, c), (c, a)] {
            *count.entry((p.min(q), p.max(q))).or_insert(0) += 1;
            directed.push((p, q));
        }
    }
    if count.values().any(|&n| n > 2) {
        return Err(NotCapped::NonManifoldEdge);
    }
    // The open edges as the triangles run along them: a loop's next vertex after each of its vertices.
    let mut next: HashMap<u32, u32> = HashMap::new();
    for &(p, q) in &directed {
        if count[&(p.min(q), p.max(q))] == 1 && next.insert(p, q).is_some() {
            return Err(NotCapped::TangledBoundary);
        }
    }
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut done: HashSet<u32> = HashSet::with_capacity(next.len());
    let (mut caps, mut holes, mut budget) = (Vec::new(), 0usize, MAX_CAP_WORK);
    for s in starts {
        if done.contains(&s) {
            continue;
        }
        let mut ring = vec![s];
        done.insert(s);
        let mut at = s;
        loop {
            let Some(&n) = next.get(&at) else {
                return Err(NotCapped::TangledBoundary);
            };
            if n == s {
                break;
            }
            if ring.len() >= MAX_LOOP_EDGES {
                return Err(NotCapped::LoopTooLong);
            }
            if !done.insert(n) {
                return Err(NotCapped::TangledBoundary);
            }
            ring.push(n);
            at = n;
        }
        // The cap runs along the loop the other way round.
        ring.reverse();
        let points: Vec<DVec3> = ring.iter().map(|&i| mesh.positions[i as usize]).collect();
        let triangles = cap_polygon(&points, &mut budget)?;
        // A diagonal of the cap (an edge between corners not next to each other on the loop) that
        // the mesh already has would get a third triangle.
        let n = ring.len();
        let diagonal = |x: usize, y: usize| (x + 1) % n != y && (y + 1) % n != x;
        for t in &triangles {
            for (x, y) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                let (p, q) = (ring[x], ring[y]);
                if diagonal(x, y) && count.contains_key(&(p.min(q), p.max(q))) {
                    return Err(NotCapped::CapOnSurface);
                }
            }
        }
        caps.extend(triangles.iter().map(|t| t.map(|k| ring[k])));
        holes += 1;
    }
    Ok((caps, holes))
}

/// `mesh` with its holes capped ([`hole_caps`]): the same vertices, the caps' triangles after the
/// mesh's own; with the number of holes.
pub fn capped(mesh: &Mesh) -> Result<(Mesh, usize), NotCapped> {
    let (caps, holes) = hole_caps(mesh)?;
    let mut out = mesh.clone();
    out.triangles.extend(caps);
    Ok((out, holes))
}

/// Triangles (indices into `points`) covering the polygon `points`, each running the way the
/// polygon does: ear clipping in the plane of its Newell normal (the polygon's vector area, Newell
/// 1972), so the triangles face the way the polygon turns. A polygon that encloses no area (a crack
/// along a line, such as a T-junction leaves) gets a fan of zero-area triangles, which closes it.
/// Each segment or corner test is taken from `budget`. Fails when the polygon crosses itself in
/// that plane, or the budget runs out.
pub fn cap_polygon(points: &[DVec3], budget: &mut usize) -> Result<Vec<[usize; 3]>, NotCapped> {
    let n = points.len();
    if n < 3 {
        return Err(NotCapped::NotSimple(n));
    }
    let fan = || (1..n - 1).map(|i| [0, i, i + 1]).collect();
    let normal: DVec3 = (0..n)
        .map(|i| points[i].cross(points[(i + 1) % n]))
        .sum::<DVec3>();
    let perimeter: f64 = (0..n)
        .map(|i| (points[(i + 1) % n] - points[i]).length())
        .sum();
    // Twice the projected area against the perimeter squared (4 pi for a circle).
    if !normal.is_finite() {
        return Err(NotCapped::NotSimple(n));
    }
    if normal.length() <= 1e-9 * perimeter * perimeter {
        return Ok(fan());
    }
    let (u, v) = normal.normalize().any_orthonormal_pair();
    let centre = points.iter().copied().sum::<DVec3>() / n as f64;
    // Counter-clockwise in (u, v) when the polygon turns about the normal: u x v = normal.
    let flat: Vec<DVec2> = points
        .iter()
        .map(|p| DVec2::new((*p - centre).dot(u), (*p - centre).dot(v)))
        .collect();
    *budget = budget.checked_sub(n * n / 2).ok_or(NotCapped::TooCostly)?;
    if self_crossing(&flat) {
        return Err(NotCapped::NotSimple(n));
    }
    ear_clip(&flat, budget)
}

/// Twice the signed area of the triangle `a b c` (positive counter-clockwise).
fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// Whether two edges of the closed polygon `p` that share no corner intersect.
fn self_crossing(p: &[DVec2]) -> bool {
    let n = p.len();
    // Segments meet where each one's ends are not both strictly on one side of the other's line;
    // collinear ones where their extents along the line overlap.
    let crosses = |a: DVec2, b: DVec2, c: DVec2, d: DVec2| {
        let (d1, d2) = (orient(a, b, c), orient(a, b, d));
        if d1 == 0.0 && d2 == 0.0 {
            return overlap(a, b, c, d);
        }
        d1 * d2 <= 0.0 && orient(c, d, a) * orient(c, d, b) <= 0.0
    };
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        for j in i + 2..n {
            if (j + 1) % n == i {
                continue;
            }
            if crosses(a, b, p[j], p[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

/// Whether collinear segments `a b` and `c d` share a point.
fn overlap(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let axis = b - a;
    let t = |p: DVec2| (p - a).dot(axis);
    let (lo, hi) = (t(c).min(t(d)), t(c).max(t(d)));
    hi >= 0.0 && lo <= axis.length_squared()
}

/// Ear clipping of a simple counter-clockwise polygon: repeatedly cut off a convex corner whose
/// triangle holds no other corner, each corner test taken from `budget` (ear clipping by turns can
/// take n^3 tests on intricate outlines). Fails if no ear is found (a polygon that is not simple).
/// The last triangle is kept whatever its rounding makes of its area: it closes the loop.
fn ear_clip(p: &[DVec2], budget: &mut usize) -> Result<Vec<[usize; 3]>, NotCapped> {
    let mut ring: Vec<usize> = (0..p.len()).collect();
    let mut out = Vec::with_capacity(p.len() - 2);
    let mut i = 0usize;
    let mut since_cut = 0usize;
    while ring.len() > 3 {
        let m = ring.len();
        let (ia, ib, ic) = (ring[(i + m - 1) % m], ring[i % m], ring[(i + 1) % m]);
        let (a, b, c) = (p[ia], p[ib], p[ic]);
        let convex = orient(a, b, c) > 0.0;
        if convex {
            *budget = budget.checked_sub(m).ok_or(NotCapped::TooCostly)?;
        }
        let is_ear = convex
            && ring.iter().all(|&k| {
                if k == ia || k == ib || k == ic {
                    return true;
                }
                let q = p[k];
                // Outside the ear, or on it only at one of its corners (a corner visited twice).
                !(orient(a, b, q) >= 0.0 && orient(b, c, q) >= 0.0 && orient(c, a, q) >= 0.0)
                    || q == a
                    || q == b
                    || q == c
            });
        if is_ear {
            out.push([ia, ib, ic]);
            ring.remove(i % m);
            since_cut = 0;
            i %= ring.len();
        } else {
            since_cut += 1;
            if since_cut > ring.len() {
                return Err(NotCapped::NotSimple(p.len()));
            }
            i = (i + 1) % m;
        }
    }
    out.push([ring[0], ring[1], ring[2]]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::closed_surface::{closed_orientation, SurfaceOrientation};
    use crate::scene::mesh_depth::is_closed;

    /// The volume a closed surface encloses (divergence theorem), positive for outward triangles.
    fn volume(positions: &[DVec3], triangles: &[[u32; 3]]) -> f64 {
        triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// The side walls of the prism over the counter-clockwise polygon `outline` (z from 0 to
    /// `height`), facing out, with both ends open; each wall its own four vertices, as a mesh split at
    /// its creases is.
    fn open_prism(outline: &[[f64; 2]], height: f64) -> Mesh {
        let mut m = Mesh::default();
        let n = outline.len();
        for i in 0..n {
            let ([x0, y0], [x1, y1]) = (outline[i], outline[(i + 1) % n]);
            let k = m.positions.len() as u32;
            m.positions.extend([
                DVec3::new(x0, y0, 0.0),
                DVec3::new(x1, y1, 0.0),
                DVec3::new(x1, y1, height),
                DVec3::new(x0, y0, height),
            ]);
            m.triangles.push([k, k + 1, k + 2]);
            m.triangles.push([k, k + 2, k + 3]);
        }
        m.normals = vec![DVec3::Z; m.positions.len()];
        m
    }

    /// Shoelace area of a counter-clockwise outline.
    fn area(outline: &[[f64; 2]]) -> f64 {
        let n = outline.len();
        (0..n)
            .map(|i| {
                let ([x0, y0], [x1, y1]) = (outline[i], outline[(i + 1) % n]);
                x0 * y1 - x1 * y0
            })
            .sum::<f64>()
            / 2.0
    }

    /// How many open edges `mesh` has, after checking that every one of them, as its triangle runs
    /// along it, is run the other way by exactly one of `caps` (matched by position).
    fn open_edges_run_back(mesh: &Mesh, caps: &[[u32; 3]]) -> usize {
        let key = |i: u32| position_key(mesh.positions[i as usize]);
        let edges = |tris: &[[u32; 3]]| {
            let mut runs: HashMap<([i64; 3], [i64; 3]), (u32, i32)> = HashMap::new();
            for t in tris {
                let k = t.map(key);
                // Zero-area triangles have no edges (as for `is_closed`).
                if k[0] == k[1] || k[1] == k[2] || k[2] == k[0] {
                    continue;
                }
                for (a, b) in [(k[0], k[1]), (k[1], k[2]), (k[2], k[0])] {
                    let e = runs.entry((a.min(b), a.max(b))).or_insert((0, 0));
                    e.0 += 1;
                    e.1 += if a < b { 1 } else { -1 };
                }
            }
            runs
        };
        let (own, capped) = (edges(&mesh.triangles), edges(caps));
        let open: Vec<_> = own.iter().filter(|(_, &(n, _))| n == 1).collect();
        for (e, &(_, run)) in &open {
            assert_eq!(
                capped.get(*e).map(|c| (c.0, c.1 + run)),
                Some((1, 0)),
                "{e:?}"
            );
        }
        open.len()
    }

    #[test]
    fn a_prism_open_at_both_ends_is_closed_by_two_caps_of_its_outline_s_area() {
        // A U whose mouth is wider than its base: not star-shaped from its centroid, so a fan from
        // there would fold over; ear clipping must follow the notch.
        let u = [
            [0.0, 0.0],
            [60.0, 0.0],
            [70.0, 50.0],
            [45.0, 50.0],
            [40.0, 12.0],
            [20.0, 12.0],
            [15.0, 50.0],
            [-10.0, 50.0],
        ];
        let m = open_prism(&u, 30.0);
        assert!(!is_closed(&m));
        let (capped, holes) = capped(&m).unwrap();
        assert_eq!(holes, 2);
        assert_eq!(
            open_edges_run_back(&m, &capped.triangles[m.triangles.len()..]),
            2 * u.len()
        );
        assert!(is_closed(&capped));
        assert_eq!(
            closed_orientation(&capped.positions, &capped.triangles),
            Some(SurfaceOrientation::Outward)
        );
        // The enclosed volume is the outline's area times the height only if the caps cover the
        // outline exactly once (no fold, no gap).
        let expected = area(&u) * 30.0;
        let got = volume(&capped.positions, &capped.triangles);
        assert!(
            (got - expected).abs() < 1e-9 * expected,
            "{got} vs {expected}"
        );
        // Every cap triangle faces out of the prism (down at z = 0, up at the top).
        for t in &capped.triangles[m.triangles.len()..] {
            let [a, b, c] = t.map(|i| capped.positions[i as usize]);
            let nz = (b - a).cross(c - a).z;
            assert!(if a.z == 0.0 { nz < 0.0 } else { nz > 0.0 });
        }
    }

    #[test]
    fn a_closed_mesh_gets_no_caps_and_a_built_in_mug_s_open_handle_gets_two() {
        let brick = crate::objects::Builtin::Brick.mesh();
        assert_eq!(hole_caps(&brick).unwrap(), (Vec::new(), 0));
        // The handle's tube ends inside the wall: two loops of 16 edges.
        let mug = crate::objects::Builtin::Mug.mesh();
        assert!(!is_closed(&mug));
        let (caps, holes) = hole_caps(&mug).unwrap();
        assert_eq!((caps.len(), holes), (2 * 14, 2));
        assert_eq!(open_edges_run_back(&mug, &caps), 2 * 16);
        let mut m = mug.clone();
        m.triangles.extend(caps);
        assert!(is_closed(&m));
    }

    #[test]
    fn meshes_whose_holes_have_no_one_cap_are_left_as_they_are() {
        // Three triangles on one edge: a fin on a crease of the prism.
        let mut fin = open_prism(&[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]], 5.0);
        let k = fin.positions.len() as u32;
        fin.positions.push(DVec3::new(-5.0, -5.0, 2.0));
        fin.normals.push(DVec3::Z);
        // Vertices 1 and 2 are the crease between the first two walls.
        fin.triangles.push([1, 2, k]);
        assert_eq!(hole_caps(&fin), Err(NotCapped::NonManifoldEdge));
        // Two holes meeting at a vertex: two triangles sharing one corner.
        let mut bow = Mesh {
            positions: vec![
                DVec3::ZERO,
                DVec3::new(10.0, 0.0, 0.0),
                DVec3::new(0.0, 10.0, 0.0),
                DVec3::new(-10.0, 0.0, 0.0),
                DVec3::new(0.0, -10.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 3, 4]],
            ..Mesh::default()
        };
        bow.normals = vec![DVec3::Z; 5];
        assert_eq!(hole_caps(&bow), Err(NotCapped::TangledBoundary));
        // A flat quad's one loop: its cap's diagonal is the quad's own.
        let quad = Mesh {
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            positions: vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y],
            normals: vec![DVec3::Z; 4],
            ..Mesh::default()
        };
        assert_eq!(hole_caps(&quad), Err(NotCapped::CapOnSurface));
        // A loop that crosses itself seen along its normal (lobes of unequal area, so that it
        // has a normal).
        let crossed = [[0.0, 0.0], [30.0, 0.0], [30.0, 10.0], [10.0, -5.0]]
            .map(|[x, y]| DVec3::new(x, y, 0.0));
        let mut budget = MAX_CAP_WORK;
        assert_eq!(
            cap_polygon(&crossed, &mut budget),
            Err(NotCapped::NotSimple(4))
        );
        // The same corners in another order are a simple quadrilateral.
        let simple = [crossed[0], crossed[1], crossed[2], crossed[3]];
        let simple = [simple[0], simple[3], simple[1], simple[2]];
        assert_eq!(cap_polygon(&simple, &mut budget).map(|t| t.len()), Ok(2));
        let square = [DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        assert_eq!(cap_polygon(&square, &mut budget).unwrap().len(), 2);
        // Out of budget.
        assert_eq!(cap_polygon(&square, &mut 3), Err(NotCapped::TooCostly));
        // A loop longer than the bound: refused before any work on it.
        let n = MAX_LOOP_EDGES + 1;
        let circle: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [50.0 * a.cos(), 50.0 * a.sin()]
            })
            .collect();
        assert_eq!(
            hole_caps(&open_prism(&circle, 10.0)),
            Err(NotCapped::LoopTooLong)
        );
    }

    #[test]
    fn a_crack_with_no_area_is_closed_by_a_fan() {
        // A T-junction: a vertex on the middle of an edge, its triangles on one side only, leaves a
        // loop of three corners on a line.
        let line = [DVec3::ZERO, DVec3::X * 2.0, DVec3::X];
        assert_eq!(
            cap_polygon(&line, &mut MAX_CAP_WORK.clone()),
            Ok(vec![[0, 1, 2]])
        );
    }

    #[test]
    fn a_bent_loop_is_capped_across_its_vector_area() {
        // A square hole bent 10 mm out of its plane along a diagonal: its caps still close the
        // surface, each triangle facing the way the loop turns.
        let loop_points = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(40.0, 0.0, 10.0),
            DVec3::new(40.0, 40.0, 0.0),
            DVec3::new(0.0, 40.0, 10.0),
        ];
        let tris = cap_polygon(&loop_points, &mut MAX_CAP_WORK.clone()).unwrap();
        assert_eq!(tris.len(), 2);
        for t in tris {
            let [a, b, c] = t.map(|i| loop_points[i]);
            assert!((b - a).cross(c - a).z > 0.0);
        }
    }

    /// Linemod's lamp (when the test data is present): its open front is one loop of 198 edges,
    /// and capped the scan is a closed surface facing out.
    #[test]
    fn the_linemod_lamp_s_open_front_is_one_cap() {
        let Some(path) = crate::util::test_data::test_data_path(
            "the_linemod_lamp_s_open_front_is_one_cap",
            "lm/models/obj_000014.ply",
        ) else {
            return;
        };
        let lamp = crate::objects::source::MeshSource::Cad { path, scale: 1.0 }
            .load()
            .unwrap()
            .mesh;
        assert!(!is_closed(&lamp));
        let (caps, holes) = hole_caps(&lamp).unwrap();
        assert_eq!((holes, caps.len()), (1, 196));
        // The scan's own triangles disagree on their orientation along 141 edges, so the capped
        // surface is closed but not consistently oriented; each cap still runs its rim back.
        assert_eq!(open_edges_run_back(&lamp, &caps), 198);
        let mut m = lamp.clone();
        m.triangles.extend(caps);
        assert!(is_closed(&m));
    }

    /// Random small meshes on a coarse grid (coincident, collinear and repeated corners, triangles
    /// on one edge, two holes at a vertex): capping never panics, and whenever it caps, every open
    /// edge is run back by one cap and the capped mesh is closed.
    #[test]
    fn random_meshes_are_capped_closed_or_refused() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(29);
        let (mut capped_meshes, mut refused) = (0, 0);
        for _ in 0..4000 {
            let nv = rng.random_range(3..10usize);
            let positions: Vec<DVec3> = (0..nv)
                .map(|_| {
                    DVec3::new(0.0, 0.0, 0.0)
                        + DVec3::from_array([0; 3].map(|_| rng.random_range(0..4) as f64 * 10.0))
                })
                .collect();
            let triangles: Vec<[u32; 3]> = (0..rng.random_range(1..10usize))
                .map(|_| [0; 3].map(|_| rng.random_range(0..nv as u32)))
                .collect();
            let mesh = Mesh {
                normals: vec![DVec3::Z; nv],
                positions,
                triangles,
                ..Mesh::default()
            };
            // The drop's copy too: closed only where it is.
            let shared = std::sync::Arc::new(mesh.clone());
            let bvh = std::sync::Arc::new(crate::raytrace::MeshBvh::new(
                &shared.positions,
                &shared.triangles,
            ));
            let solid = crate::scene::solid_mesh::SolidMesh::of(&shared, &bvh);
            assert_eq!(solid.closed, is_closed(&solid.mesh));
            match hole_caps(&mesh) {
                Ok((caps, holes)) if holes > 0 => {
                    open_edges_run_back(&mesh, &caps);
                    let mut m = mesh.clone();
                    m.triangles.extend(&caps);
                    assert!(is_closed(&m), "{mesh:?} capped by {caps:?}");
                    capped_meshes += 1;
                }
                Ok(_) => {}
                Err(_) => refused += 1,
            }
        }
        // Both ways taken often enough to mean something.
        assert!(
            capped_meshes > 100 && refused > 100,
            "{capped_meshes} capped, {refused} refused"
        );
    }
}
