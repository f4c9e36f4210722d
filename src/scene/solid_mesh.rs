//! The copy of an object's mesh that the rigid-body drop works on: the mesh with its holes capped
//! ([`crate::objects::hole_caps`]), so that VHACD fills its inside and the pile's check on the meshes
//! ([`crate::scene::mesh_depth`]) can tell its inside by parity. A closed mesh is its own; a mesh
//! whose holes cannot be capped is used as it is and left out of the check, with a warning.
//! Rendering, labels and the other placements keep the mesh as read.

use crate::objects::hole_caps::{capped, NotCapped};
use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use crate::scene::mesh_depth::is_closed;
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
                let closed = is_closed(&solid);
                let bvh = Arc::new(MeshBvh::new(&solid.positions, &solid.triangles));
                SolidMesh {
                    mesh: Arc::new(solid),
                    bvh,
                    closed,
                    holes_capped: holes,
                    not_capped: None,
                }
            }
            // No open edge, yet not closed: two triangles on an edge run along it the same way.
            Ok(_) => same(false, None),
            Err(why) => same(false, Some(why)),
        }
    }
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
}
