//! The copy of an object's mesh that the rigid-body drop works on: the mesh with its holes capped
//! ([`crate::objects::hole_caps`]), so that VHACD fills its inside and the pile's check on the meshes
//! ([`crate::scene::mesh_depth`]) can tell its inside by parity. A closed mesh is its own; a mesh
//! whose holes cannot be capped (or whose caps would lie on its own surface, as an open sheet's do,
//! or leave it open) is used as it is and left out of the check, with a warning.
//! Rendering, labels and the other placements keep the mesh as read.

use crate::objects::hole_caps::{capped, NotCapped};
use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use crate::scene::mesh_depth::{is_closed, nearest_surface_point};
use std::sync::Arc;

/// A mesh for the drop, with its BVH.
pub struct SolidMesh {
    pub mesh: Arc<Mesh>,
    pub bvh: Arc<MeshBvh>,
    /// Whether `mesh` is closed ([`is_closed`]), so that its inside is defined.
    pub closed: bool,
    /// The holes capped (0 for a closed mesh).
    pub holes_capped: usize,
    /// Why the holes were not capped, for a mesh with holes that could not be.
    pub not_capped: Option<NotCapped>,
}

impl SolidMesh {
    /// The solid copy of `mesh` (whose BVH is `bvh`): shared with it where it is closed or cannot be
    /// capped, else the capped mesh with its own BVH.
    pub fn of(mesh: &Arc<Mesh>, bvh: &Arc<MeshBvh>) -> SolidMesh {
        let same = |closed, not_capped| SolidMesh {
            mesh: mesh.clone(),
            bvh: bvh.clone(),
            closed,
            holes_capped: 0,
            not_capped,
        };
        if is_closed(mesh) {
            return same(true, None);
        }
        match capped(mesh) {
            Ok((solid, holes)) if holes > 0 => {
                if caps_on_surface(mesh, bvh, &solid.triangles[mesh.triangles.len()..]) {
                    return same(false, Some(NotCapped::CapOnSurface));
                }
                if !is_closed(&solid) {
                    return same(false, Some(NotCapped::StillOpen));
                }
                let bvh = Arc::new(MeshBvh::new(&solid.positions, &solid.triangles));
                SolidMesh {
                    mesh: Arc::new(solid),
                    bvh,
                    closed: true,
                    holes_capped: holes,
                    not_capped: None,
                }
            }
            // No open edge, yet not closed: no triangle of the mesh has area.
            Ok(_) => same(false, None),
            Err(why) => same(false, Some(why)),
        }
    }
}

/// Whether most of the caps' area lies on the mesh's own surface (each cap triangle's centroid
/// within the weld grid, 1e-4 mm, of it): an open sheet, whose caps would be the sheet again and
/// enclose nothing. (The slivers that ear clipping leaves along a curved rim have their centroids
/// a few thousandths of a millimetre inside it, and next to no area.)
fn caps_on_surface(mesh: &Mesh, bvh: &MeshBvh, caps: &[[u32; 3]]) -> bool {
    let (mut total, mut on) = (0.0, 0.0);
    for t in caps {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let area = 0.5 * (b - a).cross(c - a).length();
        total += area;
        if nearest_surface_point(mesh, bvh, (a + b + c) / 3.0, 1e-4).is_some() {
            on += area;
        }
    }
    on > 0.5 * total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    #[test]
    fn a_closed_mesh_is_its_own_solid_and_the_mug_s_is_capped() {
        let brick = Arc::new(Builtin::Brick.mesh());
        let bvh = Arc::new(MeshBvh::new(&brick.positions, &brick.triangles));
        let s = SolidMesh::of(&brick, &bvh);
        assert!(s.closed && Arc::ptr_eq(&s.mesh, &brick) && Arc::ptr_eq(&s.bvh, &bvh));
        let mug = Arc::new(Builtin::Mug.mesh());
        let bvh = Arc::new(MeshBvh::new(&mug.positions, &mug.triangles));
        let s = SolidMesh::of(&mug, &bvh);
        assert!(s.closed && s.holes_capped == 2);
        assert_eq!(s.mesh.positions, mug.positions);
        // A point in the handle's tube, outside the wall, and the ray along the tube towards its
        // end in the wall: through the mug's wall and out the other side, crossing the cap once more
        // than the open mesh, whose parity calls the point outside.
        let a = -0.5 * std::f64::consts::PI + 0.3;
        let p = glam::DVec3::new(40.0 + 26.0 * a.cos(), 0.0, 26.0 * a.sin());
        // (Tilted off the plane y = 0, where the tube's triangles meet at edges.)
        let along = glam::DVec3::new(a.sin(), 0.03, -a.cos());
        let crossings = |bvh: &MeshBvh, dir: glam::DVec3| {
            let (mut t, mut n) = (0.0, 0);
            while let Some((hit, _)) = bvh.closest(p, dir.normalize(), t) {
                n += 1;
                t = hit;
            }
            n
        };
        assert_eq!(crossings(&bvh, along) % 2, 0);
        for dir in [
            along,
            glam::DVec3::new(1.0, 0.1, 0.05),
            glam::DVec3::new(0.1, 1.0, 0.2),
            glam::DVec3::new(1.0, 2.0, 3.0),
        ] {
            assert_eq!(crossings(&s.bvh, dir) % 2, 1, "{dir}");
        }
    }

    #[test]
    fn an_open_sheet_is_not_made_a_solid() {
        // A flat quad whose cap's diagonal is not the quad's own: the caps would lie on it. And a
        // lone triangle, whose cap is itself turned over.
        let quad = Mesh {
            positions: vec![
                glam::DVec3::ZERO,
                glam::DVec3::X * 10.0,
                glam::DVec3::new(10.0, 10.0, 0.0),
                glam::DVec3::Y * 10.0,
            ],
            normals: vec![glam::DVec3::Z; 4],
            triangles: vec![[0, 1, 3], [1, 2, 3]],
            ..Mesh::default()
        };
        let mut lone = quad.clone();
        lone.triangles.truncate(1);
        for sheet in [quad, lone] {
            let sheet = Arc::new(sheet);
            let bvh = Arc::new(MeshBvh::new(&sheet.positions, &sheet.triangles));
            let s = SolidMesh::of(&sheet, &bvh);
            assert!(!s.closed && Arc::ptr_eq(&s.mesh, &sheet));
            assert_eq!(s.not_capped, Some(NotCapped::CapOnSurface));
        }
    }
}
