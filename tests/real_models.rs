//! Tests on the real BOP Linemod models in ../shared/data (skipped with a message when absent).

mod common;

use common::*;
use rand::Rng;
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::labels::symmetry::apply_symmetry;
use vapo_synth::objects::card::{CardParams, CardSource, ObjectCard};
use vapo_synth::objects::keypoints::farthest_point_sampling;
use vapo_synth::objects::model_info::{exact_diameter, read_models_info};
use vapo_synth::objects::prepare::prepare_models;
use vapo_synth::objects::source::load_mesh_file;

#[test]
fn fps_reproduces_the_golden_vertex_ids_of_the_linemod_ape() {
    let Some(data) = test_data("fps golden ids") else {
        return;
    };
    let mesh = load_mesh_file(&data.join("lm/models/obj_000001.ply")).unwrap();
    assert_eq!(mesh.positions.len(), 5841);
    let fps = farthest_point_sampling(&mesh.positions, 512);
    assert_eq!(
        &fps.ids[..8],
        &[3432, 47, 5092, 5530, 2693, 2510, 2973, 5718]
    );
    assert_eq!(fps.ids[511], 378);
    // The card (FPS over surface vertices) keeps them: every ape vertex is on a face.
    let info = vapo_synth::objects::ModelInfo::compute(&mesh.positions);
    let src = CardSource {
        file: String::new(),
        sha256: String::new(),
    };
    let card = ObjectCard::build(
        1,
        &mesh,
        &info,
        CardParams::default(),
        src,
        std::path::Path::new("ape"),
    )
    .unwrap();
    assert_eq!(
        card.vertex_ids
            .iter()
            .map(|&v| v as usize)
            .collect::<Vec<_>>(),
        fps.ids
    );
}

#[test]
fn prepare_reproduces_models_info_diameters_for_every_linemod_model() {
    let Some(data) = test_data("prepare diameters") else {
        return;
    };
    let models = data.join("lm/models");
    let infos = read_models_info(&models.join("models_info.json")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let done = prepare_models(
        &models,
        None,
        CardParams {
            n: 128,
            ..CardParams::default()
        },
        1.0,
        out.path(),
    )
    .unwrap();
    assert_eq!(done.len(), 8);
    for p in &done {
        let want = infos[&p.obj_id].diameter;
        assert!(
            (p.computed_diameter - want).abs() < 0.01,
            "obj {}: {} vs {want}",
            p.obj_id,
            p.computed_diameter
        );
        let card = ObjectCard::load(out.path(), p.obj_id).unwrap();
        assert_eq!(card.n(), 128);
        // Discrete symmetric objects (eggbox 10, glue 11) get p_sym.
        assert_eq!(
            card.p_sym.is_some(),
            !infos[&p.obj_id].symmetries.discrete.is_empty()
        );
    }
}

#[test]
fn binary_models_eval_without_normals_load_and_prepare() {
    let Some(data) = test_data("models_eval") else {
        return;
    };
    let models = data.join("lm/models_eval");
    let out = tempfile::tempdir().unwrap();
    let done = prepare_models(&models, None, CardParams::default(), 1.0, out.path()).unwrap();
    assert_eq!(
        done.iter().map(|p| p.obj_id).collect::<Vec<_>>(),
        vec![1, 3]
    );
    for p in &done {
        let mesh = load_mesh_file(&models.join(format!("obj_{:06}.ply", p.obj_id))).unwrap();
        assert!(mesh.normals_computed);
        // models_eval shares models_info with models/: the decimated mesh's diameter is close, not equal.
        assert!((exact_diameter(&mesh.positions) - p.diameter).abs() < 0.002 * p.diameter);
        let card = ObjectCard::load(out.path(), p.obj_id).unwrap();
        assert!(card.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
    }
}

/// Eggbox and glue: labels from R and from R S (S from models_info) agree up to BOP's symmetry residue.
#[test]
fn linemod_discrete_symmetries_give_the_same_labels_up_to_the_residue() {
    let Some(data) = test_data("linemod symmetry") else {
        return;
    };
    let models = data.join("lm/models");
    let infos = read_models_info(&models.join("models_info.json")).unwrap();
    let cam = Camera::LINEMOD;
    for id in [10u32, 11] {
        let path = models.join(format!("obj_{id:06}.ply"));
        let mesh = load_mesh_file(&path).unwrap();
        let info = &infos[&id];
        let card = ObjectCard::build(
            id,
            &mesh,
            info,
            CardParams::default(),
            CardSource {
                file: path.display().to_string(),
                sha256: String::new(),
            },
            &path,
        )
        .unwrap();
        let mut r = rng(id as u64);
        let (mut total, mut differ) = (0usize, 0usize);
        for trial in 0..20 {
            let pose = random_pose(&mut r, info.centre(), 4.0 * info.diameter);
            let mask = silhouette(&mesh, &pose, &cam);
            let s = info.symmetries.discrete[r.random_range(0..info.symmetries.discrete.len())];
            let a = labels(&card, &pose, &cam, &mask);
            let b = labels(&card, &apply_symmetry(&pose, &s), &cam, &mask);
            // BOP's symmetries are not closed: S S = E differs from the identity (glue: ~3 degrees). The canonical
            // pose from R S is then the one from R, or it composed with E or E^-1 — the residue, nothing else.
            let e = Pose::new(s.r * s.r, s.r * s.t + s.t);
            let e_inv = Pose::new(e.r.transpose(), -(e.r.transpose() * e.t));
            let close = |p: &Pose, q: &Pose| {
                let dr = (p.r - q.r)
                    .to_cols_array()
                    .iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                dr < 1e-9 && (p.t - q.t).length() < 1e-6
            };
            let (ca, cb) = (a.canonical.pose, b.canonical.pose);
            assert!(
                close(&ca, &cb) || close(&ca.compose(&e), &cb) || close(&ca.compose(&e_inv), &cb),
                "obj {id} trial {trial}: canonical poses differ by more than the symmetry residue"
            );
            total += a.v.len();
            // Every label that differs is explained by the residue: V_ex only where the keypoint moved to
            // another pixel, V_in only where the view is within the residue's angle of grazing.
            let angle = ((e.r.x_axis.x + e.r.y_axis.y + e.r.z_axis.z - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos();
            for i in 0..a.v.len() {
                if a.v_ex[i] != b.v_ex[i] {
                    let (pa, pb) = (a.uv[i], b.uv[i]);
                    assert!(
                        (pa[0].floor(), pa[1].floor()) != (pb[0].floor(), pb[1].floor()),
                        "obj {id} trial {trial} keypoint {i}: V_ex differs on the same pixel"
                    );
                }
                if a.v_in[i] != b.v_in[i] {
                    let p = ca.apply(card.keypoints[i]);
                    let n = ca.r * card.normals[i];
                    let cos = (-p).normalize().dot(n.normalize()).abs();
                    // A rotation by `angle` turns the normal by `angle` and moves the point by at most
                    // angle x radius (≤ diameter/2 at 4 diameters away): a bound of 1.5 angle.
                    assert!(
                        cos <= 1.5 * angle + 1e-3,
                        "obj {id} trial {trial} keypoint {i}: V_in differs at cos {cos}"
                    );
                }
                differ += (a.v[i] != b.v[i]) as usize;
            }
        }
        // Few labels may move at all.
        assert!(
            (differ as f64) < 0.03 * total as f64,
            "obj {id}: {differ} of {total} labels differ"
        );
    }
}

/// Back-face culling in the appearance pass is invisible exactly when, from outside, the first surface a
/// ray meets is front-facing. For every Linemod model that `closed_orientation` calls closed, ray-trace
/// rays from a sphere at twice the diameter towards random surface vertices and check the winding of the
/// first triangle hit (outward: `dir . n < 0`).
#[test]
fn closed_linemod_models_show_only_front_faces_from_outside() {
    use glam::DVec3;
    use vapo_synth::objects::closed_surface::{closed_orientation, SurfaceOrientation};
    use vapo_synth::objects::ModelInfo;
    use vapo_synth::raytrace::MeshBvh;
    let Some(data) = test_data("closed-surface culling (Linemod)") else {
        return;
    };
    let mut closed = Vec::new();
    let mut r = rng(41);
    for entry in std::fs::read_dir(data.join("lm/models")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "ply") {
            continue;
        }
        let mesh = load_mesh_file(&path).unwrap();
        let Some(facing) = closed_orientation(&mesh.positions, &mesh.triangles) else {
            continue;
        };
        let id: u32 = path.file_stem().unwrap().to_str().unwrap()[4..]
            .parse()
            .unwrap();
        closed.push(id);
        let info = ModelInfo::compute(&mesh.positions);
        let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
        let mut back = 0;
        for _ in 0..4000 {
            let d = DVec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            )
            .normalize_or(DVec3::Z);
            let o = info.centre() + 2.0 * info.diameter * d;
            let p = mesh.positions[r.random_range(0..mesh.positions.len())];
            // Aim a little off the vertex, so the ray does not run exactly through an edge or corner.
            let jitter = 1e-3 * info.diameter * DVec3::new(r.random(), r.random(), r.random());
            let dir = p + jitter - o;
            if let Some((_, f)) = bvh.closest(o, dir, 0.0) {
                let [a, b, c] = mesh.triangles[f as usize].map(|i| mesh.positions[i as usize]);
                let n = (b - a).cross(c - a);
                let front = match facing {
                    SurfaceOrientation::Outward => dir.dot(n) < 0.0,
                    SurfaceOrientation::Inward => dir.dot(n) > 0.0,
                };
                back += !front as usize;
            }
        }
        assert_eq!(back, 0, "{}: a back face was hit first", path.display());
    }
    // Known from the data: five of the eight models are closed (can, eggbox and lamp are not).
    closed.sort();
    assert_eq!(closed, vec![1, 6, 8, 9, 11]);
}
