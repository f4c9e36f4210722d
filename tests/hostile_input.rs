//! The hostile-input suite (issue: "the service survives hostile input"). For every reader of untrusted
//! bytes — PLY, OBJ/MTL, glTF/GLB, PNG, JPEG, HDR, EXR, tar bundles, npz, job specs, reconstruction sets,
//! models_info — seed files are generated here, then mutated: truncated, bit-flipped, counts inflated,
//! nesting deepened, cycles added, references pointed at devices and outside files. Each case runs the
//! real binary's `check-input` in its own process, bounded in time and under a 512 MiB cap on live heap
//! bytes: the reader must answer (exit 0 with a summary, or exit 3 with an error). A panic (exit 101), an
//! abort (a signal), or a hang past the time limit fails the case. The real models of `../shared/data`
//! are mutated too when present.

mod common;

use common::files::{png, png_declaring, tar_of};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use vapo_synth::objects::ply::write_ply_binary;
use vapo_synth::objects::Builtin;

const CAP_BYTES: u64 = 512 << 20;
const TIME_LIMIT: Duration = Duration::from_secs(60);

/// One file of a case: its name in the case folder and its bytes.
type File = (String, Vec<u8>);

/// A case: the reader, the files (the first is the one mutated), the one read, confinement, its name.
#[derive(Clone)]
struct Case {
    name: String,
    kind: &'static str,
    files: Vec<File>,
    read: String,
    confined: bool,
    /// The reader must refuse the file (a hostile reference, a huge declared size).
    must_refuse: bool,
}

/// Runs a case in its own process; returns a failure description.
fn run_case(dir: &Path, case: &Case) -> Option<String> {
    let folder = dir.join(&case.name);
    std::fs::create_dir_all(&folder).unwrap();
    for (n, b) in &case.files {
        std::fs::write(folder.join(n), b).unwrap();
    }
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_vapo-synth"));
    cmd.arg("check-input")
        .arg(case.kind)
        .arg(folder.join(&case.read))
        .env("VAPO_MAX_LIVE_BYTES", CAP_BYTES.to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    if case.confined {
        cmd.arg("--confined");
    }
    let mut child = cmd.spawn().unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            return Some(format!("{}: no answer within {TIME_LIMIT:?}", case.name));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut err = String::new();
    use std::io::Read;
    let _ = child.stderr.take().unwrap().read_to_string(&mut err);
    let _ = std::fs::remove_dir_all(&folder);
    match status.code() {
        Some(0) if case.must_refuse => Some(format!("{}: accepted, must be refused", case.name)),
        Some(0) | Some(3) => None,
        Some(c) => Some(format!("{}: exit {c}: {}", case.name, err.trim())),
        None => Some(format!("{}: killed by a signal: {}", case.name, err.trim())),
    }
}

/// Truncations and bit flips of `files[0]`, `n_flips` of them, from a seeded generator.
fn mutations(base: &Case, rng: &mut ChaCha8Rng, n_flips: usize) -> Vec<Case> {
    let main = &base.files[0].1;
    let mut out = Vec::new();
    for (i, frac) in [0.0, 0.1, 0.33, 0.5, 0.66, 0.9, 0.99].iter().enumerate() {
        let cut = ((main.len() as f64) * frac) as usize;
        out.push(variant(
            base,
            &format!("trunc{i}"),
            main[..cut].to_vec(),
            false,
        ));
    }
    for i in 0..n_flips {
        let mut m = main.clone();
        if m.is_empty() {
            break;
        }
        for _ in 0..rng.random_range(1..=4) {
            let at = rng.random_range(0..m.len());
            m[at] ^= 1 << rng.random_range(0..8);
        }
        out.push(variant(base, &format!("flip{i}"), m, false));
    }
    out
}

fn variant(base: &Case, suffix: &str, main: Vec<u8>, must_refuse: bool) -> Case {
    let mut files = base.files.clone();
    files[0].1 = main;
    Case {
        name: format!("{}-{suffix}", base.name),
        kind: base.kind,
        files,
        read: base.read.clone(),
        confined: base.confined,
        must_refuse,
    }
}

/// `text` with the first `from` replaced by `to` (the seed must contain it).
fn replace(text: &[u8], from: &str, to: &str) -> Vec<u8> {
    let s = String::from_utf8_lossy(text);
    assert!(s.contains(from), "seed lacks {from:?}");
    s.replacen(from, to, 1).into_bytes()
}

fn case(name: &str, kind: &'static str, files: Vec<File>) -> Case {
    Case {
        name: name.to_string(),
        kind,
        read: files[0].0.clone(),
        files,
        confined: false,
        must_refuse: false,
    }
}

fn reading(file: &str, mut c: Case) -> Case {
    c.read = file.to_string();
    c
}

fn f(name: &str, bytes: impl Into<Vec<u8>>) -> File {
    (name.to_string(), bytes.into())
}

fn ascii_ply(mesh: &vapo_synth::objects::Mesh) -> Vec<u8> {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float u\nproperty float v\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for p in &mesh.positions {
        s.push_str(&format!("{} {} {} 0.5 0.5\n", p.x, p.y, p.z));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("3 {} {} {}\n", t[0], t[1], t[2]));
    }
    s.into_bytes()
}

fn obj_text(mesh: &vapo_synth::objects::Mesh) -> String {
    let mut s = String::from("mtllib m.mtl\nusemtl red\n");
    for p in &mesh.positions {
        s.push_str(&format!("v {} {} {}\nvt 0.5 0.5\n", p.x, p.y, p.z));
    }
    for t in &mesh.triangles {
        s.push_str(&format!(
            "f {}/{} {}/{} {}/{}\n",
            t[0] + 1,
            t[0] + 1,
            t[1] + 1,
            t[1] + 1,
            t[2] + 1,
            t[2] + 1
        ));
    }
    s
}

/// A glTF with one triangle in an external buffer, a node tree of three, and a texture.
fn gltf_json(buffer_uri: &str, children: &str) -> String {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":{children}}},{{"children":[2]}},{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"material":0}}]}}],
"materials":[{{"pbrMetallicRoughness":{{"baseColorTexture":{{"index":0}}}}}}],
"textures":[{{"source":0}}],"images":[{{"uri":"tex.png"}}],
"buffers":[{{"uri":"{buffer_uri}","byteLength":42}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[10,10,0]}},
{{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
    )
}

fn gltf_buffer() -> Vec<u8> {
    let mut b = Vec::new();
    for v in [0f32, 0., 0., 10., 0., 0., 0., 10., 0.] {
        b.extend(v.to_le_bytes());
    }
    for i in [0u16, 1, 2] {
        b.extend(i.to_le_bytes());
    }
    b
}

fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(j);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(b);
    out
}

fn jpeg(w: u16, h: u16) -> Vec<u8> {
    let px: Vec<u8> = (0..w as u32 * h as u32 * 3)
        .map(|i| (i % 253) as u8)
        .collect();
    vapo_synth::dataset::rgb_jpeg::encode_rgb_jpeg(
        w as u32,
        h as u32,
        &px,
        90,
        vapo_synth::dataset::rgb_jpeg::JpegChroma::Auto,
    )
    .unwrap()
}

fn seeds() -> Vec<(Case, usize)> {
    let mug = Builtin::Mug.mesh();
    let brick = Builtin::Brick.mesh();
    let mut bin_ply = Vec::new();
    write_ply_binary(&brick, &mut bin_ply);
    let tex = png(4, 4);
    let mtl = b"newmtl red\nKd 1 0 0\nmap_Kd tex.png\n".to_vec();
    let buf = gltf_buffer();
    let gltf = gltf_json("tri.bin", "[1]");
    let hdr = vapo_synth::render::environment_map::encode_hdr(
        &vapo_synth::render::environment_map::EquirectMap {
            width: 16,
            height: 8,
            rgb: (0..128).map(|i| [i as f32 / 64.0, 0.5, 1.0]).collect(),
        },
    );
    // An RGB environment map as Poly Haven's: half floats, ZIP compression.
    let exr = {
        use exr::prelude::*;
        let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
            let v = (p.x() + 16 * p.y()) as f32 / 64.0;
            (f16::from_f32(v), f16::from_f32(0.5), f16::from_f32(2.0))
        });
        let image = Image::from_encoded_channels((16, 8), Encoding::SMALL_LOSSLESS, channels);
        let mut out = std::io::Cursor::new(Vec::new());
        image.write().to_buffered(&mut out).unwrap();
        out.into_inner()
    };
    let npz = {
        use vapo_synth::util::npz::{write_npz, Array};
        let a = Array::from_f32(&[3, 2], &[1., 2., 3., 4., 5., 6.]);
        let b = Array::from_i32(&[4], &[1, 2, 3, 4]);
        write_npz(&[("kp", &a), ("ids", &b)])
    };
    let spec = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo.json")).unwrap();
    let mut view_ply = Vec::new();
    write_ply_binary(&mug, &mut view_ply);
    let recon = br#"{"diameter": 100.0, "views": [
        {"mesh": "v0.ply", "cam_R_m2c": [1,0,0, 0,1,0, 0,0,1],
         "mesh_to_object": {"rotation": [1,0,0, 0,1,0, 0,0,1], "translation": [0,0,0], "scale": 1}},
        {"mesh": "v0.ply", "cam_R_m2c": [1,0,0, 0,-1,0, 0,0,-1],
         "mesh_to_object": {"rotation": [1,0,0, 0,1,0, 0,0,1], "translation": [0,0,0], "scale": 1}}]}"#
        .to_vec();
    let models_info = br#"{"1": {"diameter": 102.1, "min_x": -37.9, "min_y": -38.8, "min_z": -45.9,
        "size_x": 75.9, "size_y": 77.6, "size_z": 91.8,
        "symmetries_discrete": [[-1,0,0,0, 0,-1,0,0, 0,0,1,0, 0,0,0,1]]}}"#
        .to_vec();
    let mask = vapo_synth::util::png_frame::encode_gray_png(
        8,
        4,
        png::BitDepth::Eight,
        &(0..32)
            .map(|i| if i % 3 == 0 { 255 } else { 0 })
            .collect::<Vec<u8>>(),
    );
    let depth = vapo_synth::util::png_frame::encode_gray_png(
        8,
        4,
        png::BitDepth::Sixteen,
        &(0..32u16)
            .flat_map(|i| (i * 100).to_be_bytes())
            .collect::<Vec<u8>>(),
    );
    let bundle = tar_of(&[
        ("m.obj", obj_text(&brick).as_bytes()),
        ("m.mtl", &mtl),
        ("tex.png", &tex),
    ]);
    vec![
        (
            case(
                "ply-ascii",
                "mesh",
                vec![f("m.ply", ascii_ply(&brick)), f("tex.png", tex.clone())],
            ),
            24,
        ),
        (
            case("ply-bin", "mesh", vec![f("m.ply", bin_ply.clone())]),
            24,
        ),
        (
            case(
                "obj",
                "mesh",
                vec![
                    f("m.obj", obj_text(&brick)),
                    f("m.mtl", mtl.clone()),
                    f("tex.png", tex.clone()),
                ],
            ),
            24,
        ),
        (
            reading(
                "m.obj",
                case(
                    "mtl",
                    "mesh",
                    vec![
                        f("m.mtl", mtl.clone()),
                        f("m.obj", obj_text(&brick)),
                        f("tex.png", tex.clone()),
                    ],
                ),
            ),
            16,
        ),
        (
            case(
                "gltf",
                "mesh",
                vec![
                    f("m.gltf", gltf.clone()),
                    f("tri.bin", buf.clone()),
                    f("tex.png", tex.clone()),
                ],
            ),
            24,
        ),
        (
            reading(
                "m.gltf",
                case(
                    "gltf-bin",
                    "mesh",
                    vec![
                        f("tri.bin", buf.clone()),
                        f("m.gltf", gltf.clone()),
                        f("tex.png", tex.clone()),
                    ],
                ),
            ),
            16,
        ),
        (
            reading(
                "m.ply",
                case(
                    "texture",
                    "mesh",
                    vec![f("tex.png", tex.clone()), f("m.ply", ascii_ply(&brick))],
                ),
            ),
            16,
        ),
        (
            case(
                "glb",
                "mesh",
                vec![
                    f(
                        "m.glb",
                        glb(&gltf_json("", "[1]").replace(r#""uri":"","#, ""), &buf),
                    ),
                    f("tex.png", tex.clone()),
                ],
            ),
            24,
        ),
        (case("png", "image", vec![f("t.png", png(9, 7))]), 24),
        (case("jpeg", "image", vec![f("t.jpg", jpeg(9, 7))]), 24),
        (case("hdr", "hdr", vec![f("e.hdr", hdr.clone())]), 24),
        (case("exr", "exr", vec![f("e.exr", exr.clone())]), 24),
        (case("tar", "tar", vec![f("b.tar", bundle.clone())]), 24),
        (
            case("bundle", "bundle", vec![f("b.tar", bundle.clone())]),
            12,
        ),
        (case("npz", "npz", vec![f("k.npz", npz.clone())]), 24),
        (case("spec", "spec", vec![f("s.json", spec.clone())]), 24),
        (
            case(
                "recon",
                "recon",
                vec![f("set.json", recon.clone()), f("v0.ply", view_ply.clone())],
            ),
            24,
        ),
        (
            case(
                "models-info",
                "models-info",
                vec![f("models_info.json", models_info.clone())],
            ),
            24,
        ),
        (case("mask", "mask-png", vec![f("m.png", mask.clone())]), 16),
        (
            case("depth", "depth-png", vec![f("d.png", depth.clone())]),
            16,
        ),
    ]
}

/// A hostile glTF beside a good buffer and texture.
fn gltf_case(name: &str, json: String, buf: &[u8], tex: &[u8]) -> Case {
    Case {
        name: name.to_string(),
        kind: "mesh",
        read: "m.gltf".into(),
        files: vec![
            f("m.gltf", json),
            f("tri.bin", buf.to_vec()),
            f("tex.png", tex.to_vec()),
        ],
        confined: false,
        must_refuse: true,
    }
}

/// Hand-made hostile variants: inflated counts, deeper nesting, cycles, hostile references.
fn targeted() -> Vec<Case> {
    let brick = Builtin::Brick.mesh();
    let tex = png(4, 4);
    let buf = gltf_buffer();
    let mut bin_ply = Vec::new();
    write_ply_binary(&brick, &mut bin_ply);
    let obj = obj_text(&brick);
    let mtl = b"newmtl red\nKd 1 0 0\nmap_Kd tex.png\n".to_vec();
    let gltf = gltf_json("tri.bin", "[1]");
    let refuse = |name: &str, kind: &'static str, files: Vec<File>, confined: bool| Case {
        name: name.to_string(),
        kind,
        read: files[0].0.clone(),
        files,
        confined,
        must_refuse: true,
    };
    let nv = format!("element vertex {}", brick.positions.len());
    let nf = format!("element face {}", brick.triangles.len());
    let spec = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/demo.json")).unwrap();
    let deep = format!("{}{}", "[".repeat(200_000), "]".repeat(200_000));
    let hdr = vapo_synth::render::environment_map::encode_hdr(
        &vapo_synth::render::environment_map::EquirectMap {
            width: 16,
            height: 8,
            rgb: vec![[1.0, 1.0, 1.0]; 128],
        },
    );
    let npz = {
        use vapo_synth::util::npz::{write_npz, Array};
        write_npz(&[("kp", &Array::from_f32(&[3, 2], &[1., 2., 3., 4., 5., 6.]))])
    };
    let npz_text = String::from_utf8_lossy(&npz).into_owned();
    assert!(npz_text.contains("(3, 2)"));
    vec![
        refuse(
            "ply-huge-vertices",
            "mesh",
            vec![f(
                "m.ply",
                replace(&bin_ply, &nv, "element vertex 4000000000000"),
            )],
            false,
        ),
        refuse(
            "ply-vertices-under-cap",
            "mesh",
            vec![f(
                "m.ply",
                replace(&bin_ply, &nv, "element vertex 49999999"),
            )],
            false,
        ),
        refuse(
            "ply-huge-faces",
            "mesh",
            vec![f("m.ply", replace(&bin_ply, &nf, "element face 99999999"))],
            false,
        ),
        refuse(
            "ply-texture-absolute",
            "mesh",
            vec![f(
                "m.ply",
                replace(
                    &bin_ply,
                    "comment written",
                    "comment TextureFile /etc/passwd\ncomment written",
                ),
            )],
            true,
        ),
        refuse(
            "ply-texture-dotdot",
            "mesh",
            vec![f(
                "m.ply",
                replace(
                    &bin_ply,
                    "comment written",
                    "comment TextureFile ../../x.png\ncomment written",
                ),
            )],
            true,
        ),
        refuse(
            "obj-mtllib-passwd",
            "mesh",
            vec![f(
                "m.obj",
                obj.replace("mtllib m.mtl", "mtllib /etc/passwd"),
            )],
            true,
        ),
        refuse(
            "obj-mtllib-dotdot",
            "mesh",
            vec![f("m.obj", obj.replace("mtllib m.mtl", "mtllib ../../x"))],
            true,
        ),
        refuse(
            "obj-mtllib-devzero",
            "mesh",
            vec![f("m.obj", obj.replace("mtllib m.mtl", "mtllib /dev/zero"))],
            false,
        ),
        refuse(
            "obj-map-kd-absolute",
            "mesh",
            vec![
                f("m.obj", obj.clone()),
                f("m.mtl", b"newmtl red\nmap_Kd /etc/passwd\n".to_vec()),
            ],
            true,
        ),
        Case {
            name: "obj-mtllib-repeated".into(),
            kind: "mesh",
            read: "m.obj".into(),
            files: vec![
                f(
                    "m.obj",
                    format!("{}{obj}", "mtllib m.mtl\n".repeat(100_000)),
                ),
                f("m.mtl", mtl.clone()),
                f("tex.png", tex.clone()),
            ],
            confined: true,
            must_refuse: false,
        },
        refuse(
            "gltf-buffer-passwd",
            "mesh",
            vec![f("m.gltf", gltf_json("/etc/passwd", "[1]"))],
            true,
        ),
        refuse(
            "gltf-buffer-devzero",
            "mesh",
            vec![f("m.gltf", gltf_json("/dev/zero", "[1]"))],
            false,
        ),
        refuse(
            "gltf-buffer-dotdot",
            "mesh",
            vec![f("m.gltf", gltf_json("..%2F..%2Fetc%2Fpasswd", "[1]"))],
            true,
        ),
        refuse(
            "gltf-image-absolute",
            "mesh",
            vec![
                f(
                    "m.gltf",
                    gltf.replace(r#""uri":"tex.png""#, r#""uri":"/etc/passwd""#),
                ),
                f("tri.bin", buf.clone()),
            ],
            true,
        ),
        gltf_case("gltf-cycle-self", gltf_json("tri.bin", "[0]"), &buf, &tex),
        gltf_case(
            "gltf-cycle",
            gltf.replace(r#"{"children":[2]}"#, r#"{"children":[0, 2]}"#),
            &buf,
            &tex,
        ),
        gltf_case(
            "gltf-count-inflated",
            gltf.replacen(r#""count":3"#, r#""count":1000000000"#, 1),
            &buf,
            &tex,
        ),
        gltf_case(
            "gltf-bytelength-inflated",
            gltf.replace(r#""byteLength":42"#, r#""byteLength":4000000000"#),
            &buf,
            &tex,
        ),
        refuse(
            "png-2^31",
            "image",
            vec![f("t.png", png_declaring(png(4, 4), 1 << 31, 1 << 31))],
            false,
        ),
        refuse(
            "png-60000",
            "image",
            vec![f("t.png", png_declaring(png(4, 4), 60000, 60000))],
            false,
        ),
        refuse(
            "png-16384-square",
            "image",
            vec![f("t.png", png_declaring(png(4, 4), 16384, 16384))],
            false,
        ),
        refuse(
            "mask-2^31",
            "mask-png",
            vec![f("t.png", png_declaring(png(4, 4), 1 << 31, 1 << 31))],
            false,
        ),
        refuse(
            "hdr-inflated",
            "hdr",
            vec![f("e.hdr", replace(&hdr, "-Y 8 +X 16", "-Y 16384 +X 16384"))],
            false,
        ),
        refuse(
            "npz-shape-inflated",
            "npz",
            vec![f(
                "k.npz",
                npz_text
                    .replacen("(3, 2)", "(999999999999999, 2)", 1)
                    .into_bytes(),
            )],
            false,
        ),
        refuse(
            "spec-nested",
            "spec",
            vec![f("s.json", deep.clone())],
            false,
        ),
        refuse(
            "spec-nested-field",
            "spec",
            vec![f(
                "s.json",
                replace(
                    &spec,
                    "\"seed\": 7",
                    &format!("\"seed\": {}", &deep[..20000]),
                ),
            )],
            false,
        ),
        refuse(
            "models-info-nested",
            "models-info",
            vec![f("models_info.json", deep.into_bytes())],
            false,
        ),
        refuse(
            "tar-symlink",
            "tar",
            vec![f("b.tar", {
                let mut b = tar::Builder::new(Vec::new());
                let mut h = tar::Header::new_ustar();
                h.set_entry_type(tar::EntryType::Symlink);
                h.set_size(0);
                b.append_link(&mut h, "m.obj", "/etc/passwd").unwrap();
                b.into_inner().unwrap()
            })],
            false,
        ),
        refuse(
            "tar-size-inflated",
            "tar",
            vec![f("b.tar", {
                let mut t = tar_of(&[("m.obj", obj.as_bytes())]);
                t[124..136].copy_from_slice(b"77777777777\0");
                let sum: u32 = t[..512]
                    .iter()
                    .enumerate()
                    .map(|(i, &b)| {
                        if (148..156).contains(&i) {
                            32
                        } else {
                            b as u32
                        }
                    })
                    .sum();
                t[148..156].copy_from_slice(format!("{sum:06o}\0 ").as_bytes());
                t
            })],
            false,
        ),
        refuse(
            "bundle-texture-huge",
            "bundle",
            vec![f(
                "b.tar",
                tar_of(&[
                    ("m.obj", obj.as_bytes()),
                    ("m.mtl", &mtl),
                    ("tex.png", &png_declaring(png(4, 4), 1 << 31, 1 << 31)),
                ]),
            )],
            false,
        ),
        refuse(
            "bundle-texture-missing",
            "bundle",
            vec![f(
                "b.tar",
                tar_of(&[("m.obj", obj.as_bytes()), ("m.mtl", &mtl)]),
            )],
            false,
        ),
        refuse(
            "recon-mesh-dotdot",
            "recon",
            vec![f(
                "set.json",
                br#"{"views":[{"mesh":"../v.ply","cam_R_m2c":[1,0,0,0,1,0,0,0,1]}]}"#.to_vec(),
            )],
            true,
        ),
    ]
}

#[test]
fn every_reader_answers_mutated_and_hostile_files_with_an_error_in_time_and_memory() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut cases = Vec::new();
    for (seed, flips) in seeds() {
        cases.extend(mutations(&seed, &mut rng, 3 * flips));
        cases.push(seed);
    }
    cases.extend(targeted());
    if let Some(data) = common::test_data("hostile_input real models") {
        let ply = std::fs::read(data.join("lm/models/obj_000001.ply")).unwrap();
        let base = case("lm1", "mesh", vec![f("obj_000001.ply", ply)]);
        cases.extend(mutations(&base, &mut rng, 6));
        cases.push(base);
        let info = std::fs::read(data.join("lm/models/models_info.json")).unwrap();
        let base = case("lm-info", "models-info", vec![f("models_info.json", info)]);
        cases.extend(mutations(&base, &mut rng, 12));
    }
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|c| run_case(dir.path(), c))
        .collect();
    eprintln!(
        "hostile input: {} cases, {} failed",
        cases.len(),
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// The seeds themselves must be accepted, or the mutations test nothing.
#[test]
fn the_seed_files_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    for (mut seed, _) in seeds() {
        seed.must_refuse = false;
        let folder = dir.path().join(&seed.name);
        std::fs::create_dir_all(&folder).unwrap();
        for (n, b) in &seed.files {
            std::fs::write(folder.join(n), b).unwrap();
        }
        let out = Command::new(env!("CARGO_BIN_EXE_vapo-synth"))
            .args(["check-input", seed.kind])
            .arg(folder.join(&seed.read))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            seed.name,
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
