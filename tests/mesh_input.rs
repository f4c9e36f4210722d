//! Mesh input: PLY (ASCII, both binary endiannesses), OBJ+MTL, glTF/GLB — round trips against the mesh
//! that was written, and a table of malformed files with the error each must produce.

mod common;

use glam::DVec3;
use std::path::Path;
use vapo_synth::objects::model_info::read_models_info;
use vapo_synth::objects::source::load_mesh_file;
use vapo_synth::objects::{Builtin, Mesh};

#[derive(Clone, Copy)]
enum Fmt {
    Ascii,
    Little,
    Big,
}

/// Writes a PLY with BOP's property names, colours (uchar), texture_u/v and a TextureFile comment.
#[allow(clippy::needless_range_loop)] // i indexes positions, normals, colours and the uv pattern
fn write_ply(mesh: &Mesh, fmt: Fmt) -> Vec<u8> {
    let name = match fmt {
        Fmt::Ascii => "ascii",
        Fmt::Little => "binary_little_endian",
        Fmt::Big => "binary_big_endian",
    };
    let mut out = format!(
        "ply\nformat {name} 1.0\ncomment TextureFile tex.png\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\nproperty float texture_u\nproperty float texture_v\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .into_bytes();
    let colors = mesh.colors.as_ref().unwrap();
    for i in 0..mesh.positions.len() {
        let p = mesh.positions[i];
        let n = mesh.normals[i];
        let c: Vec<u8> = colors[i]
            .iter()
            .map(|v| (v * 255.0).round() as u8)
            .collect();
        let uv = [(i % 7) as f32 / 7.0, (i % 5) as f32 / 5.0];
        let floats = [
            p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32,
        ];
        match fmt {
            Fmt::Ascii => {
                let f: Vec<String> = floats.iter().map(|v| format!("{v:?}")).collect();
                out.extend(
                    format!(
                        "{} {} {} {} {} {} {} {:?} {:?}\n",
                        f.join(" "),
                        c[0],
                        c[1],
                        c[2],
                        c[3],
                        0,
                        0,
                        uv[0],
                        uv[1]
                    )
                    .replace(" 0 0 ", " ")
                    .into_bytes(),
                );
            }
            Fmt::Little | Fmt::Big => {
                let put = |out: &mut Vec<u8>, v: f32| match fmt {
                    Fmt::Little => out.extend(v.to_le_bytes()),
                    _ => out.extend(v.to_be_bytes()),
                };
                for v in floats {
                    put(&mut out, v);
                }
                out.extend(&c);
                put(&mut out, uv[0]);
                put(&mut out, uv[1]);
            }
        }
    }
    for t in &mesh.triangles {
        match fmt {
            Fmt::Ascii => out.extend(format!("3 {} {} {}\n", t[0], t[1], t[2]).into_bytes()),
            Fmt::Little | Fmt::Big => {
                out.push(3);
                for v in t {
                    match fmt {
                        Fmt::Little => out.extend((*v as i32).to_le_bytes()),
                        _ => out.extend((*v as i32).to_be_bytes()),
                    }
                }
            }
        }
    }
    out
}

fn f32v(p: DVec3) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

#[test]
fn ply_ascii_and_both_binary_endiannesses_read_back_the_written_mesh() {
    let mesh = Builtin::Mug.mesh();
    let dir = tempfile::tempdir().unwrap();
    for (fmt, name) in [
        (Fmt::Ascii, "a.ply"),
        (Fmt::Little, "le.ply"),
        (Fmt::Big, "be.ply"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, write_ply(&mesh, fmt)).unwrap();
        let m = load_mesh_file(&path).unwrap();
        assert_eq!(m.positions.len(), mesh.positions.len(), "{name}");
        assert_eq!(m.triangles, mesh.triangles, "{name}");
        assert!(!m.normals_computed);
        for i in 0..m.positions.len() {
            assert_eq!(
                f32v(m.positions[i]),
                f32v(mesh.positions[i]),
                "{name} vertex {i}"
            );
            assert!((m.normals[i] - mesh.normals[i]).length() < 1e-6);
            let uv = m.uvs.as_ref().unwrap()[i];
            assert_eq!(uv, [(i % 7) as f32 / 7.0, (i % 5) as f32 / 5.0]);
            let c = m.colors.as_ref().unwrap()[i];
            let want = mesh.colors.as_ref().unwrap()[i];
            for k in 0..4 {
                assert!((c[k] - (want[k] * 255.0).round() / 255.0).abs() < 1e-6);
            }
        }
        assert_eq!(
            m.texture.as_deref(),
            Some(dir.path().join("tex.png").as_path())
        );
    }
}

#[test]
fn ply_polygons_are_fan_triangulated_and_missing_normals_computed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("quad.ply");
    std::fs::write(
        &path,
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n",
    )
    .unwrap();
    let m = load_mesh_file(&path).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert!(m.normals_computed);
    assert!(m.normals.iter().all(|n| (*n - DVec3::Z).length() < 1e-12));
}

#[test]
fn obj_with_mtl_reads_texture_and_colours() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.mtl"),
        "newmtl red\nKd 0.8 0.1 0.1\nmap_Kd img/tex.png\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("m.obj"),
        "mtllib m.mtl\nv 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl red\nf 1/1 2/2 3/3 4/4\n",
    )
    .unwrap();
    let m = load_mesh_file(&dir.path().join("m.obj")).unwrap();
    assert_eq!(m.triangles.len(), 2);
    assert_eq!(
        m.texture.as_deref(),
        Some(dir.path().join("img/tex.png").as_path())
    );
    assert!((m.colors.as_ref().unwrap()[0][0] - 0.8).abs() < 1e-6);
    assert_eq!(m.uvs.as_ref().unwrap()[2], [1.0, 1.0]);
    assert!((m.area() - 100.0).abs() < 1e-9);
}

#[test]
fn textured_fuze_obj_from_the_test_data_loads() {
    let Some(data) = common::test_data("fuze obj") else {
        return;
    };
    let m = load_mesh_file(&data.join("meshes/fuze/fuze.obj")).unwrap();
    assert_eq!(m.triangles.len(), 1000);
    assert!(m.uvs.is_some());
    assert_eq!(
        m.texture.as_deref(),
        Some(data.join("meshes/fuze/fuze_uv.jpg").as_path())
    );
    let teapot = load_mesh_file(&data.join("meshes/teapot.obj")).unwrap();
    assert!(teapot.triangles.len() > 1000);
}

fn b64(bytes: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let v = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(v >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A glTF document with one triangle pair (a 10 mm square) translated by a node, and its buffer.
fn square_gltf(uri: Option<String>) -> (String, Vec<u8>) {
    let mut buf = Vec::new();
    for p in [
        [0.0f32, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [10.0, 10.0, 0.0],
        [0.0, 10.0, 0.0],
    ] {
        for v in p {
            buf.extend(v.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        buf.extend(i.to_le_bytes());
    }
    let uri = uri
        .map(|u| format!(r#", "uri": "{u}""#))
        .unwrap_or_default();
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}],
        "nodes": [{{"mesh": 0, "translation": [0, 0, 5]}}],
        "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
        "buffers": [{{"byteLength": {len}{uri}}}],
        "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}],
        "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,0], "max": [10,10,0]}},
                      {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#,
        len = buf.len()
    );
    (json, buf)
}

#[test]
fn gltf_with_a_data_uri_and_glb_read_the_same_square() {
    let dir = tempfile::tempdir().unwrap();
    let (_, buf) = square_gltf(None);
    let (json, _) = square_gltf(Some(format!(
        "data:application/octet-stream;base64,{}",
        b64(&buf)
    )));
    std::fs::write(dir.path().join("s.gltf"), &json).unwrap();
    let (glb_json, _) = square_gltf(None);
    let mut j = glb_json.into_bytes();
    while j.len() % 4 != 0 {
        j.push(b' ');
    }
    let mut bin = buf.clone();
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut glb = Vec::new();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend(((12 + 8 + j.len() + 8 + bin.len()) as u32).to_le_bytes());
    glb.extend((j.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&j);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);
    std::fs::write(dir.path().join("s.glb"), &glb).unwrap();
    for name in ["s.gltf", "s.glb"] {
        let m = load_mesh_file(&dir.path().join(name)).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]], "{name}");
        assert_eq!(
            m.positions[2],
            DVec3::new(10.0, 10.0, 5.0),
            "{name}: node translation applied"
        );
        assert!(m.normals_computed);
    }
}

const HEADER: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn malformed_meshes_give_errors_that_name_the_file_and_the_element() {
    let mut bin_trunc = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".as_bytes().to_vec();
    bin_trunc.extend([0u8; 12 * 2 + 5]);
    let cases: Vec<(&str, Vec<u8>, &[&str])> = vec![
        ("trunc_bin.ply", bin_trunc, &["vertex 2", "file ends at byte"]),
        ("few_lines.ply", format!("{HEADER}0 0 0\n1 0 0\n").into_bytes(), &["vertex 2", "ends before this element"]),
        ("extra.ply", format!("{HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n7 7 7\n").into_bytes(), &["line 14", "data after the last element"]),
        ("nan.ply", format!("{HEADER}0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n").into_bytes(), &["vertex 1", "not finite"]),
        ("inf.ply", format!("{HEADER}0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n").into_bytes(), &["vertex 1", "not finite"]),
        ("index.ply", format!("{HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").into_bytes(), &["face 0", "index 7 is out of range"]),
        ("neg.ply", format!("{HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n").into_bytes(), &["face 0", "not a valid index"]),
        ("two.ply", format!("{HEADER}0 0 0\n1 0 0\n0 1 0\n2 0 1\n").into_bytes(), &["face 0", "at least 3"]),
        ("word.ply", format!("{HEADER}0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").into_bytes(), &["line 11", "`zero` is not a number"]),
        ("short.ply", format!("{HEADER}0 0 0\n1 0\n0 1 0\n3 0 1 2\n").into_bytes(), &["line 11", "too few values"]),
        ("long.ply", format!("{HEADER}0 0 0\n1 0 0 4\n0 1 0\n3 0 1 2\n").into_bytes(), &["line 11", "4 values on this line, the header declares 3"]),
        ("empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n".into(), &["no vertices"]),
        ("cloud.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n".into(), &["point cloud"]),
        ("degenerate.ply", format!("{HEADER}0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n").into_bytes(), &["all 1 faces are degenerate"]),
        ("noend.ply", "ply\nformat ascii 1.0\nelement vertex 3\n".into(), &["header", "end_header"]),
        ("fmt.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n".into(), &["line 2", "unknown format"]),
        ("notply.ply", "solid cube\n".into(), &["line 1", "not a PLY file"]),
        ("noz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n".into(), &["no property `z`"]),
        ("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".into(), &["line 4", "refers past the 3 elements"]),
        ("num.obj", "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n".into(), &["line 2", "`x` is not a number"]),
        ("bad.gltf", "{\"asset\": 3}".into(), &["document"]),
        ("cube.stl", "solid\n".into(), &["unsupported mesh format `.stl`"]),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes, expect) in &cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let err = match load_mesh_file(&path) {
            Ok(_) => panic!("{name}: loaded, expected an error"),
            Err(e) => e.to_string(),
        };
        assert!(
            err.contains(name),
            "{name}: error does not name the file: {err}"
        );
        for e in *expect {
            assert!(err.contains(e), "{name}: expected `{e}` in: {err}");
        }
    }
    let missing = load_mesh_file(&dir.path().join("missing.ply"))
        .unwrap_err()
        .to_string();
    assert!(
        missing.contains("missing.ply") && missing.contains("cannot read"),
        "{missing}"
    );
}

#[test]
fn malformed_models_info_names_the_json_location() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str])] = &[
        ("{\"1\": {\"diameter\": 10,}}", &["line 1 column"]),
        ("{\"1\": {\"diameter\": -1, \"min_x\": 0, \"min_y\": 0, \"min_z\": 0, \"size_x\": 1, \"size_y\": 1, \"size_z\": 1}}", &["\"1\".diameter", "positive"]),
        ("{\"x\": {\"diameter\": 1, \"min_x\": 0, \"min_y\": 0, \"min_z\": 0, \"size_x\": 1, \"size_y\": 1, \"size_z\": 1}}", &["key \"x\"", "integers"]),
        ("{\"3\": {\"diameter\": 1, \"min_x\": 0, \"min_y\": 0, \"min_z\": 0, \"size_x\": 1, \"size_y\": 1, \"size_z\": 1, \"symmetries_continuous\": [{\"axis\": [0,0,0], \"offset\": [0,0,0]}]}}", &["\"3\".symmetries_continuous[0].axis", "non-zero"]),
        ("{\"3\": {\"diameter\": 1, \"min_x\": 0, \"min_y\": 0, \"min_z\": 0, \"size_x\": 1, \"size_y\": 1, \"size_z\": 1, \"symmetries_discrete\": [[1,0,0]]}}", &["\"3\".symmetries_discrete[0]", "16 finite numbers"]),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("models_info_{i}.json"));
        std::fs::write(&path, text).unwrap();
        let err = read_models_info(&path).unwrap_err().to_string();
        assert!(err.contains(&format!("models_info_{i}.json")), "{err}");
        for e in *expect {
            assert!(err.contains(e), "case {i}: expected `{e}` in: {err}");
        }
    }
    let _ = Path::new("");
}

/// YCB's google-16k OBJs carry a few `vn nan nan nan`: such a normal is recomputed from the faces, like a
/// zero normal, and the other normals stay as given (unit length), through the real binary too.
#[test]
fn a_non_finite_normal_is_recomputed_like_a_zero_normal() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nan_normal.obj");
    // Two triangles of a unit square in z = 0 (normal +z), one corner's normal NaN, one tilted.
    std::fs::write(
        &path,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
         vn 0 0 1\nvn nan nan nan\nvn 0 0 2\nvn 0 1 1\n\
         f 1//1 2//2 3//3\nf 1//1 3//3 4//4\n",
    )
    .unwrap();
    let m = load_mesh_file(&path).unwrap();
    assert!(!m.normals_computed);
    assert!(m.normals.iter().all(|n| n.is_finite()));
    // Vertex 2 (1-based) lies only on the first triangle, whose normal is +z.
    assert!(
        (m.normals[1] - glam::DVec3::Z).length() < 1e-12,
        "{:?}",
        m.normals[1]
    );
    assert!((m.normals[2] - glam::DVec3::Z).length() < 1e-12);
    let tilted = glam::DVec3::new(0.0, 1.0, 1.0).normalize();
    assert!((m.normals[3] - tilted).length() < 1e-12);
    let out = check_input_mesh(&path);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("normals that are not finite") && stderr.contains("count=1"),
        "{stderr}"
    );
}

/// The real binary's `check-input mesh` on `path`, which must succeed.
fn check_input_mesh(path: &Path) -> std::process::Output {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vapo-synth"))
        .args(["check-input", "mesh"])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `check-input mesh` says whether the mesh is closed and what the rigid-body drop makes of its holes:
/// a cube (its faces as quads, fan-triangulated) is closed; with its top face left out it has one hole
/// (four open edges), with top and bottom two, each capped; a lone square has holes whose caps would lie
/// on its own surface, which the drop refuses to cap, and so does a lone triangle, whose one cap would
/// be itself turned over.
#[test]
fn check_input_mesh_reports_holes_as_the_drop_sees_them() {
    let dir = tempfile::tempdir().unwrap();
    let corners = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
    // Outward-wound faces: bottom, top, then the four sides.
    let faces = [
        "f 1 4 3 2\n",
        "f 5 6 7 8\n",
        "f 1 2 6 5\n",
        "f 2 3 7 6\n",
        "f 3 4 8 7\n",
        "f 4 1 5 8\n",
    ];
    let run = |name: &str, text: String| -> String {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        String::from_utf8_lossy(&check_input_mesh(&path).stdout)
            .trim()
            .to_string()
    };
    let cube = run("cube.obj", format!("{corners}{}", faces.concat()));
    assert_eq!(cube, "mesh: 8 vertices, 12 triangles, closed");
    let open_top = run(
        "open_top.obj",
        format!("{corners}{}", faces[2..].concat() + faces[0]),
    );
    assert_eq!(
        open_top,
        "mesh: 8 vertices, 10 triangles, 1 hole, capped for the drop"
    );
    let tube = run("tube.obj", format!("{corners}{}", faces[2..].concat()));
    assert_eq!(
        tube,
        "mesh: 8 vertices, 8 triangles, 2 holes, capped for the drop"
    );
    let sheet = run(
        "sheet.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n".to_string(),
    );
    assert!(
        sheet.starts_with("mesh: 4 vertices, 2 triangles, holes the drop cannot cap: "),
        "{sheet}"
    );
    let lone = run(
        "lone.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_string(),
    );
    assert!(
        lone.starts_with("mesh: 3 vertices, 1 triangles, holes the drop cannot cap: "),
        "{lone}"
    );
}
