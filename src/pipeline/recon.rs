//! CAD-free objects (DESIGN section 11): a reconstruction set made ready for a job — each mesh's
//! vertices visible from its own view (back-face rule plus ray-traced self-occlusion), the combined
//! visible parts (the object's surface estimate: written as its model and used for placement), the
//! visible-part keypoints and card, and nearest-view selection for each rendered pose.

use crate::geometry::nearest_view::{nearest_view, pose_view_direction};
use crate::geometry::Pose;
use crate::objects::card::{CardParams, CardSource, ObjectCard, ReconCard};
use crate::objects::error::{ObjectError, Result};
use crate::objects::mesh::{bbox_of, Mesh};
use crate::objects::model_info::{exact_diameter, ModelInfo};
use crate::objects::prepare::write_card;
use crate::objects::recon_keypoints::{
    camera_facing_vertices, merge_meshes, recon_keypoints, view_camera_centre, visible_part,
};
use crate::objects::recon_set::{load_recon_set, ReconSet};
use crate::raytrace::mesh_bvh::MeshBvh;
use crate::raytrace::visibility::{raytraced_visibility, DEFAULT_EPS_FRACTION};
use glam::DVec3;
use rayon::prelude::*;
use std::path::Path;

/// A reconstruction set with its visibility worked out.
#[derive(Debug, Clone)]
pub struct ReconObject {
    pub set: ReconSet,
    /// Per mesh, its vertices visible from its own view (ascending).
    pub visible: Vec<Vec<usize>>,
    /// The union of the visible parts (faces whose vertices are all visible from their view).
    pub combined: Mesh,
    /// Model info of the object: bbox of the combined visible parts, diameter from the set or computed
    /// from them, the set's symmetries.
    pub info: ModelInfo,
    /// The view directions `R_i^T e_z`.
    pub directions: Vec<DVec3>,
}

/// The vertices of `mesh` visible from `camera` (object frame): facing it (Eq. visib_inner) and not
/// self-occluded (segment test of [`raytraced_visibility`], tolerance 1e-3 x `diameter`).
pub fn visible_vertices(mesh: &Mesh, bvh: &MeshBvh, camera: DVec3, diameter: f64) -> Vec<usize> {
    let facing = camera_facing_vertices(mesh, camera);
    let pts: Vec<DVec3> = facing.iter().map(|&i| mesh.positions[i]).collect();
    let vis = raytraced_visibility(bvh, &pts, camera, DEFAULT_EPS_FRACTION * diameter);
    facing
        .into_iter()
        .zip(vis)
        .filter(|(_, v)| *v == 1)
        .map(|(i, _)| i)
        .collect()
}

impl ReconObject {
    /// Works out visibility: view i's camera sits `2 x diameter` from the bbox centre of all meshes
    /// along `-R_i^T e_z` (diameter: the set's, or of all meshes together).
    pub fn new(set: ReconSet) -> Result<ReconObject> {
        let all: Vec<DVec3> = set
            .views
            .iter()
            .flat_map(|v| v.mesh.positions.iter().copied())
            .collect();
        let (lo, hi) = bbox_of(&all);
        let centre = 0.5 * (lo + hi);
        let diameter = set.diameter.unwrap_or_else(|| exact_diameter(&all));
        let directions = set.directions();
        let visible: Vec<Vec<usize>> = set
            .views
            .par_iter()
            .zip(&directions)
            .map(|(v, d)| {
                let bvh = MeshBvh::new(&v.mesh.positions, &v.mesh.triangles);
                let cam = view_camera_centre(centre, diameter, *d);
                visible_vertices(&v.mesh, &bvh, cam, diameter)
            })
            .collect();
        let parts: Vec<Mesh> = set
            .views
            .iter()
            .zip(&visible)
            .map(|(v, vis)| visible_part(&v.mesh, vis))
            .collect();
        let combined = merge_meshes(&parts);
        if combined.triangles.is_empty() {
            return Err(ObjectError::unusable(
                &set.path,
                "no face of any mesh is visible from its own view (check cam_R_m2c and the transforms)",
            ));
        }
        let (lo, hi) = bbox_of(&combined.positions);
        let info = ModelInfo {
            diameter: set
                .diameter
                .unwrap_or_else(|| exact_diameter(&combined.positions)),
            min: lo,
            size: hi - lo,
            symmetries: set.symmetries.clone(),
        };
        Ok(ReconObject {
            set,
            visible,
            combined,
            info,
            directions,
        })
    }

    /// The object card from the visible-part keypoints (DESIGN section 11); `set_label` is recorded as
    /// the set's file (e.g. relative to a dataset root).
    pub fn card(
        &self,
        obj_id: u32,
        params: CardParams,
        source: CardSource,
        set_label: &str,
    ) -> Result<ObjectCard> {
        params.validate()?;
        let meshes: Vec<&Mesh> = self.set.views.iter().map(|v| &v.mesh).collect();
        let kp = recon_keypoints(&meshes, &self.visible, params.n, &self.set.path)?;
        let mut card = ObjectCard::from_keypoints(
            obj_id,
            kp.points,
            kp.normals,
            kp.vertex_ids,
            &self.info,
            params,
            source,
        );
        card.recon = Some(ReconCard {
            set: set_label.to_string(),
            set_sha256: self.set.sha256.clone(),
            views: self.set.views.len(),
            keypoints_per_view: kp.per_view,
            visible_vertices: self.visible.iter().map(Vec::len).collect(),
            source_mesh: kp.source_mesh,
        });
        Ok(card)
    }

    /// The view whose mesh is drawn for `pose` (nearest view, ties to the lower index) and the angle
    /// (degrees) between its direction and the pose's.
    pub fn nearest(&self, pose: &Pose) -> (usize, f64) {
        let c = self.info.centre();
        let i = nearest_view(&self.directions, pose, c).expect("a set has views");
        let cos = self.directions[i]
            .normalize()
            .dot(pose_view_direction(pose, c))
            .clamp(-1.0, 1.0);
        (i, cos.acos().to_degrees())
    }
}

/// The card of a CAD-free object in `cards` (`obj_{id:06}.npz` + `.json`): reused when it was built from
/// the same set (sha256) with the same N/k/c, built from the set and written otherwise. Returns the card
/// and whether it was built.
pub fn recon_card(
    cards: &Path,
    obj_id: u32,
    params: CardParams,
    set_path: &Path,
) -> Result<(ObjectCard, bool)> {
    let set = load_recon_set(set_path)?;
    if let Ok(card) = ObjectCard::load(cards, obj_id) {
        if card.params == params && card.recon.as_ref().map(|r| &r.set_sha256) == Some(&set.sha256)
        {
            return Ok((card, false));
        }
    }
    let label = set_path.display().to_string();
    let source = CardSource {
        file: label.clone(),
        sha256: set.sha256.clone(),
    };
    let object = ReconObject::new(set)?;
    let card = object.card(obj_id, params, source, &label)?;
    let computed = exact_diameter(&object.combined.positions);
    write_card(&card, cards, object.combined.normals_computed, computed)?;
    Ok((card, true))
}
