//! A mesh with fewer surface vertices than N (Blender's Suzanne has 507, N = 512; DESIGN section 4): the
//! keypoints come from FPS over the surface vertices plus area-uniform surface samples. The test builds a
//! closed 506-vertex mesh itself, checks the card against brute force, and runs `prepare --n 512` on it.

use glam::DVec3;
use std::path::{Path, PathBuf};
use std::process::Command;
use vapo_synth::objects::card::{
    face_normal, keypoint_sample_count, surface_vertices, CardParams, CardSource, ObjectCard,
    CARD_FORMAT_VERSION, KEYPOINT_SAMPLE_SEED,
};
use vapo_synth::objects::model_info::ModelInfo;
use vapo_synth::objects::source::load_mesh_file;
use vapo_synth::objects::surface_samples::{area_uniform_samples, area_uniform_samples_on_faces};
use vapo_synth::objects::Mesh;

const STACKS: usize = 22;
const SLICES: usize = 24;
/// `2 + (STACKS - 1) SLICES`.
const VERTICES: usize = 506;
const N: usize = 512;

/// A closed, bumpy, asymmetric UV sphere (radius about 50 mm) of [`VERTICES`] vertices, wound outwards,
/// coordinates rounded to f32 (so a PLY or OBJ of it reads back the same mesh); normals not yet computed.
fn bumpy_sphere() -> Mesh {
    let r = |theta: f64, phi: f64| {
        50.0 * (1.0 + 0.15 * (3.0 * theta).sin() * (2.0 * phi).cos() + 0.1 * theta.cos())
    };
    let at = |theta: f64, phi: f64| {
        let p = r(theta, phi)
            * DVec3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            )
            + DVec3::new(3.0, -2.0, 1.0);
        DVec3::new(p.x as f32 as f64, p.y as f32 as f64, p.z as f32 as f64)
    };
    let mut m = Mesh::default();
    m.positions.push(at(0.0, 0.0));
    for i in 1..STACKS {
        let theta = std::f64::consts::PI * i as f64 / STACKS as f64;
        for j in 0..SLICES {
            m.positions
                .push(at(theta, std::f64::consts::TAU * j as f64 / SLICES as f64));
        }
    }
    m.positions.push(at(std::f64::consts::PI, 0.0));
    let ring = |i: usize, j: usize| (1 + (i - 1) * SLICES + j % SLICES) as u32;
    let south = (m.positions.len() - 1) as u32;
    for j in 0..SLICES {
        m.triangles.push([0, ring(1, j), ring(1, j + 1)]);
        m.triangles
            .push([south, ring(STACKS - 1, j + 1), ring(STACKS - 1, j)]);
    }
    for i in 1..STACKS - 1 {
        for j in 0..SLICES {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            m.triangles.push([a, c, d]);
            m.triangles.push([a, d, b]);
        }
    }
    assert_eq!(m.positions.len(), VERTICES);
    m
}

fn finished(mut m: Mesh) -> Mesh {
    let stats = m.finish(Path::new("bumpy_sphere")).unwrap();
    assert_eq!(stats.degenerate_dropped, 0);
    m
}

fn params() -> CardParams {
    CardParams {
        n: N,
        ..CardParams::default()
    }
}

fn build(mesh: &Mesh) -> ObjectCard {
    let info = ModelInfo::compute(&mesh.positions);
    let source = CardSource {
        file: "bumpy_sphere".into(),
        sha256: String::new(),
    };
    ObjectCard::build(1, mesh, &info, params(), source, Path::new("bumpy_sphere"))
        .expect("a mesh with fewer vertices than N builds")
}

/// Distance from `p` to triangle `abc` (closest point by region, Ericson's "Real-Time Collision
/// Detection" 5.1.5).
fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (p - a).length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (p - b).length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + v * ab)).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (p - c).length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + w * ac)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + w * (c - b))).length();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + v * ab + w * ac)).length()
}

fn min_pairwise(points: &[DVec3]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            best = best.min((points[i] - points[j]).length());
        }
    }
    best
}

fn f32s(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

#[test]
fn a_mesh_with_fewer_vertices_than_n_gets_surface_sample_keypoints() {
    let mesh = finished(bumpy_sphere());
    assert_eq!(surface_vertices(&mesh).len(), VERTICES);
    let card = build(&mesh);
    assert_eq!(card.n(), N);
    assert_eq!(card.keypoints.len(), N);
    assert_eq!(card.normals.len(), N);
    assert_eq!(card.vertex_ids.len(), N);
    let samples = card.vertex_ids.iter().filter(|&&v| v == -1).count();
    let vertices = card.vertex_ids.iter().filter(|&&v| v >= 0).count();
    assert_eq!(samples + vertices, N, "every vertex id is -1 or a vertex");
    assert!(samples >= N - VERTICES, "{samples} samples");
    assert_eq!(card.keypoints_from_samples(), samples);
    let js = card.to_json(mesh.normals_computed, 0.0);
    assert_eq!(js.keypoints_from_samples, samples);
    assert_eq!(js.card_format_version, 2);
    eprintln!("{vertices} vertex keypoints, {samples} sample keypoints");

    let centre = mesh.positions.iter().sum::<DVec3>() / mesh.positions.len() as f64;
    let mut distinct_vertices = std::collections::BTreeSet::new();
    for j in 0..N {
        let (p, n) = (card.keypoints[j], card.normals[j]);
        assert!(
            (n.length() - 1.0).abs() < 1e-6,
            "keypoint {j}: |n| = {}",
            n.length()
        );
        if card.vertex_ids[j] >= 0 {
            let v = card.vertex_ids[j] as usize;
            assert!(distinct_vertices.insert(v), "vertex {v} twice");
            assert_eq!(f32s(p), f32s(mesh.positions[v]), "keypoint {j}");
            assert_eq!(f32s(n), f32s(mesh.normals[v]), "keypoint {j}");
            continue;
        }
        // A sample: on the surface (brute force over all triangles), with the oriented unit normal of a
        // triangle it lies on; outward, as the mesh is star-shaped about its centre.
        let near: Vec<usize> = (0..mesh.triangles.len())
            .filter(|&f| {
                let [a, b, c] = mesh.triangles[f].map(|v| mesh.positions[v as usize]);
                point_triangle_distance(p, a, b, c) < 1e-3
            })
            .collect();
        assert!(!near.is_empty(), "keypoint {j} {p} is off the surface");
        assert!(
            near.iter().any(|&f| {
                let [a, b, c] = mesh.triangles[f].map(|v| mesh.positions[v as usize]);
                let g = (b - a).cross(c - a).normalize();
                (n - g).length() < 1e-5 && (n - face_normal(&mesh, f)).length() < 1e-5
            }),
            "keypoint {j}: normal {n} is not the normal of its face"
        );
        assert!(
            (p - centre).dot(n) > 0.0,
            "keypoint {j}: normal {n} points in"
        );
    }

    // Distinct keypoints, spread as FPS spreads them: FPS over the candidates (surface vertices, then the
    // seeded samples) is greedy, so every candidate lies within the smallest keypoint distance of a
    // keypoint.
    let fps_min = min_pairwise(&card.keypoints);
    assert!(fps_min > 0.0, "repeated keypoints");
    let surface = surface_vertices(&mesh);
    let mut candidates: Vec<DVec3> = surface.iter().map(|&i| mesh.positions[i]).collect();
    let count = keypoint_sample_count(N, surface.len());
    assert_eq!(surface.len() + count, 10_000);
    candidates.extend(
        area_uniform_samples_on_faces(&mesh, count, KEYPOINT_SAMPLE_SEED)
            .iter()
            .map(|(p, _)| *p),
    );
    let covering = candidates
        .iter()
        .map(|c| {
            card.keypoints
                .iter()
                .map(|k| (*c - *k).length())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(
        covering <= fps_min + 1e-4,
        "a candidate is {covering} mm from every keypoint, the keypoints {fps_min} mm apart"
    );
    // Against N random surface points: FPS keeps its points far apart, and near the hexagonal packing
    // spacing sqrt(2A / (sqrt(3) N)).
    let random = area_uniform_samples(&mesh, N, 12345);
    let random_min = min_pairwise(&random);
    let packing = (2.0 * mesh.area() / (3f64.sqrt() * N as f64)).sqrt();
    eprintln!(
        "min distance: FPS {fps_min:.3} mm, random {random_min:.3} mm, packing {packing:.3} mm"
    );
    assert!(
        fps_min > 10.0 * random_min,
        "FPS {fps_min}, random {random_min}"
    );
    assert!(fps_min > 0.5 * packing, "FPS {fps_min}, packing {packing}");

    // The fixed seed makes the card reproducible.
    let again = build(&mesh);
    assert_eq!(again.keypoints, card.keypoints);
    assert_eq!(again.vertex_ids, card.vertex_ids);
}

fn ascii_ply(mesh: &Mesh) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for p in &mesh.positions {
        let [x, y, z] = f32s(*p);
        s += &format!("{x:?} {y:?} {z:?}\n");
    }
    for [a, b, c] in &mesh.triangles {
        s += &format!("3 {a} {b} {c}\n");
    }
    s
}

fn obj(mesh: &Mesh) -> String {
    let mut s = String::new();
    for p in &mesh.positions {
        let [x, y, z] = f32s(*p);
        s += &format!("v {x:?} {y:?} {z:?}\n");
    }
    for [a, b, c] in &mesh.triangles {
        s += &format!("f {} {} {}\n", a + 1, b + 1, c + 1);
    }
    s
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_vapo-synth"))
}

#[test]
fn prepare_writes_a_version_2_card_that_counts_its_sample_keypoints() {
    let tmp = tempfile::tempdir().unwrap();
    let models = tmp.path().join("models");
    std::fs::create_dir_all(&models).unwrap();
    let mesh = bumpy_sphere();
    let ply = models.join("obj_000001.ply");
    std::fs::write(&ply, ascii_ply(&mesh)).unwrap();
    let out = tmp.path().join("models_kp");
    let o = Command::new(bin())
        .args(["prepare", "--models"])
        .arg(&models)
        .args(["--n", "512", "--out"])
        .arg(&out)
        .output()
        .expect("binary runs");
    assert!(
        o.status.success(),
        "prepare failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("506 vertices"), "{stdout}");

    let json_path = out.join("obj_000001.json");
    let text = std::fs::read_to_string(&json_path).unwrap();
    let js: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(js["card_format_version"], 2);
    assert_eq!(CARD_FORMAT_VERSION, 2);
    assert_eq!(js["n"], 512);
    let card = ObjectCard::load(&out, 1).expect("the written card loads");
    let samples = card.vertex_ids.iter().filter(|&&v| v == -1).count();
    assert!(samples >= N - VERTICES);
    assert_eq!(js["keypoints_from_samples"], samples);

    // The card from the file is the card of the mesh, and an OBJ of the mesh gives the same card.
    let direct = build(&finished(mesh.clone()));
    assert_eq!(card.vertex_ids, direct.vertex_ids);
    for j in 0..N {
        assert_eq!(
            (card.keypoints[j], card.normals[j]),
            (direct.keypoints[j], direct.normals[j]),
            "keypoint {j} (vertex {})",
            card.vertex_ids[j]
        );
    }
    let obj_path = tmp.path().join("bumpy_sphere.obj");
    std::fs::write(&obj_path, obj(&mesh)).unwrap();
    // (tobj numbers the vertices in order of first use, so the vertex ids are permuted.)
    let obj_mesh = load_mesh_file(&obj_path).expect("the OBJ loads");
    let from_obj = build(&obj_mesh);
    assert_eq!(from_obj.keypoints, direct.keypoints);
    for j in 0..N {
        let (o, d) = (from_obj.vertex_ids[j], direct.vertex_ids[j]);
        assert_eq!(o == -1, d == -1, "keypoint {j}");
        if o >= 0 {
            assert_eq!(obj_mesh.positions[o as usize], mesh.positions[d as usize]);
        }
    }

    // A count that disagrees with the npz is refused, naming the JSON file.
    let mut bad = js.clone();
    bad["keypoints_from_samples"] = (samples + 1).into();
    std::fs::write(&json_path, bad.to_string()).unwrap();
    let e = ObjectCard::load(&out, 1).unwrap_err().to_string();
    assert!(
        e.contains("obj_000001.json") && e.contains("keypoints_from_samples"),
        "{e}"
    );
    // A version-1 card (no keypoints_from_samples) gets the version error, not a parse error.
    let mut v1 = js.clone();
    v1["card_format_version"] = 1.into();
    v1.as_object_mut().unwrap().remove("keypoints_from_samples");
    std::fs::write(&json_path, v1.to_string()).unwrap();
    let e = ObjectCard::load(&out, 1).unwrap_err().to_string();
    assert!(
        e.contains("obj_000001.json")
            && e.contains("card format version 1 (this binary reads 2): run `prepare` again"),
        "{e}"
    );
}

#[test]
fn a_mesh_with_no_area_is_refused_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let models = tmp.path().join("models");
    std::fs::create_dir_all(&models).unwrap();
    // Every face degenerate: the loader refuses it before keypoints, naming the file.
    std::fs::write(
        models.join("obj_000001.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
         element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n",
    )
    .unwrap();
    let o = Command::new(bin())
        .args(["prepare", "--models"])
        .arg(&models)
        .args(["--n", "8", "--k", "2", "--out"])
        .arg(tmp.path().join("kp"))
        .output()
        .expect("binary runs");
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("obj_000001.ply") && e.contains("degenerate"),
        "{e}"
    );
}
