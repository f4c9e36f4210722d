//! `recon-fixture`: a reconstruction set made from a CAD mesh, for trying and testing the CAD-free path
//! without an image-based reconstructor. View i looks at the object along the i-th of m Fibonacci-sphere
//! directions; the vertices view i cannot see (back-face rule plus self-occlusion on the CAD mesh) are
//! displaced along their normals by up to `corrupt` x the diameter (a smooth deterministic field of a
//! few plane waves per view), as a reconstructor guesses the parts its image did not show. Each mesh is written in its camera's frame with
//! the transform back (`mesh_to_object`), or as Wonder3D exports (axes swapped, unit diameter, centred)
//! for the `wonder3d` preset.

use crate::geometry::pose::mat3_to_row_major;
use crate::geometry::sphere::fibonacci_sphere;
use crate::objects::error::{ObjectError, Result};
use crate::objects::mesh::{bbox_of, Mesh};
use crate::objects::model_info::exact_diameter;
use crate::objects::normals::area_weighted_vertex_normals;
use crate::objects::ply::write_ply_binary;
use crate::objects::recon_keypoints::view_camera_centre;
use crate::objects::recon_set::{MAX_VIEWS, WONDER3D_SWAP};
use crate::pipeline::recon::visible_vertices;
use crate::raytrace::mesh_bvh::MeshBvh;
use crate::util::atomic::write_atomic;
use glam::{DMat3, DVec3};
use std::path::{Path, PathBuf};

/// How the fixture writes each view's mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixtureFrame {
    /// In the input camera's frame, with `mesh_to_object` = `R_i^T`.
    Camera,
    /// As Wonder3D exports: camera frame, axes swapped (x, z, y), unit diameter, centred; the manifest
    /// uses the `wonder3d` preset with the CAD diameter.
    Wonder3d,
}

/// The object-to-camera rotation of a camera looking along `d` (object frame): its third row is `d`.
pub fn rotation_looking_along(d: DVec3) -> DMat3 {
    let z = d.normalize();
    let helper = if z.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let x = helper.cross(z).normalize();
    let y = z.cross(x);
    DMat3::from_cols(x, y, z).transpose()
}

fn hash_unit(seed: u64, a: u64, b: u64) -> f64 {
    let mut s = (a << 8) ^ b ^ 0x9e37_79b9_7f4a_7c15 ^ seed.rotate_left(40);
    s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    s ^= s >> 29;
    s = s.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    (s >> 11) as f64 / (1u64 << 53) as f64
}

/// A smooth deterministic field in [-1, 1] over the object for view `i`: the mean of three plane waves
/// with random directions and phases, about two periods across the diameter `d` (a reconstructor's
/// wrong guess is a smooth surface, not noise).
fn smooth_field(seed: u64, i: usize, p: DVec3, d: f64) -> f64 {
    (0..3u64)
        .map(|k| {
            let u = |j: u64| hash_unit(seed, i as u64, 4 * k + j);
            let dir = crate::geometry::so3::rotation_from_uniforms(u(0), u(1), u(2)) * DVec3::Z;
            (2.0 * std::f64::consts::PI * (2.0 * dir.dot(p) / d + u(3))).sin()
        })
        .sum::<f64>()
        / 3.0
}

/// Writes a set of `views` reconstructions of `cad` into `dir` (`view_{i}.ply` and `set.json`); returns
/// the manifest's path.
pub fn write_recon_fixture(
    cad: &Mesh,
    dir: &Path,
    views: usize,
    corrupt: f64,
    frame: FixtureFrame,
    seed: u64,
) -> Result<PathBuf> {
    if views == 0 || views > MAX_VIEWS {
        return Err(ObjectError::parameter(
            "views",
            format!("must be in 1..={MAX_VIEWS}, got {views}"),
        ));
    }
    if !(0.0..=1.0).contains(&corrupt) {
        return Err(ObjectError::parameter(
            "corrupt",
            format!("must be in [0, 1] (a fraction of the diameter), got {corrupt}"),
        ));
    }
    let d = exact_diameter(&cad.positions);
    let (lo, hi) = cad.bbox();
    let c = 0.5 * (lo + hi);
    let bvh = MeshBvh::new(&cad.positions, &cad.triangles);
    std::fs::create_dir_all(dir).map_err(|e| ObjectError::io(dir, e))?;
    let mut entries = Vec::new();
    for (i, dir_i) in fibonacci_sphere(views).into_iter().enumerate() {
        let r = rotation_looking_along(dir_i);
        let mut seen = vec![false; cad.positions.len()];
        for v in visible_vertices(cad, &bvh, view_camera_centre(c, d, dir_i), d) {
            seen[v] = true;
        }
        let mut mesh = cad.clone();
        for (v, p) in mesh.positions.iter_mut().enumerate() {
            if !seen[v] {
                *p += cad.normals[v] * corrupt * d * smooth_field(seed, i, *p, d);
            }
        }
        mesh.normals = area_weighted_vertex_normals(&mesh.positions, &mesh.triangles);
        mesh.normals_computed = true;
        let name = format!("view_{i}.ply");
        let entry = match frame {
            FixtureFrame::Camera => {
                for p in &mut mesh.positions {
                    *p = r * *p;
                }
                for n in &mut mesh.normals {
                    *n = r * *n;
                }
                serde_json::json!({
                    "mesh": name, "cam_R_m2c": mat3_to_row_major(&r),
                    "mesh_to_object": {"rotation": mat3_to_row_major(&r.transpose()),
                                       "translation": [0.0, 0.0, 0.0], "scale": 1.0},
                })
            }
            FixtureFrame::Wonder3d => {
                let (mlo, mhi) = bbox_of(&mesh.positions);
                let mc = 0.5 * (mlo + mhi);
                let md = exact_diameter(&mesh.positions);
                let to_w3d = WONDER3D_SWAP.inverse() * r;
                for p in &mut mesh.positions {
                    *p = to_w3d * ((*p - mc) / md);
                }
                for n in &mut mesh.normals {
                    *n = to_w3d * *n;
                }
                // The swap is a reflection: keep faces outward in the written frame.
                for t in &mut mesh.triangles {
                    t.swap(1, 2);
                }
                serde_json::json!({"mesh": name, "cam_R_m2c": mat3_to_row_major(&r)})
            }
        };
        let mut ply = Vec::new();
        write_ply_binary(&mesh, &mut ply);
        let p = dir.join(&name);
        write_atomic(&p, &ply).map_err(|e| ObjectError::io(&p, e))?;
        entries.push(entry);
    }
    let mut manifest = serde_json::json!({ "views": entries });
    if frame == FixtureFrame::Wonder3d {
        manifest["preset"] = "wonder3d".into();
        manifest["diameter"] = d.into();
    }
    let path = dir.join("set.json");
    let text = serde_json::to_string_pretty(&manifest).expect("plain data") + "\n";
    write_atomic(&path, text.as_bytes()).map_err(|e| ObjectError::io(&path, e))?;
    Ok(path)
}

/// The arguments of `recon-fixture`.
#[derive(clap::Args, Debug)]
pub struct ReconFixtureArgs {
    /// The CAD mesh (PLY, OBJ, glTF) in mm.
    #[arg(long, conflicts_with = "builtin")]
    mesh: Option<PathBuf>,
    /// A built-in object instead (mug, can, brick, sphere, rock, spool).
    #[arg(long)]
    builtin: Option<String>,
    #[arg(long, default_value_t = 8)]
    views: usize,
    /// Largest displacement of unseen vertices, as a fraction of the diameter.
    #[arg(long, default_value_t = 0.1)]
    corrupt: f64,
    /// Write the meshes as Wonder3D does (and the manifest with the wonder3d preset).
    #[arg(long)]
    wonder3d: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder for set.json and view_{i}.ply.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `recon-fixture`.
pub fn run(a: ReconFixtureArgs) -> crate::commands::error::Result<()> {
    use crate::commands::error::CommandError;
    let cad = match (&a.mesh, &a.builtin) {
        (Some(p), None) => crate::objects::source::load_mesh_file(p)?,
        (None, Some(b)) => crate::objects::Builtin::from_name(b)
            .ok_or_else(|| CommandError::invalid(format!("--builtin: unknown built-in `{b}`")))?
            .mesh(),
        _ => {
            return Err(CommandError::argument(
                "recon-fixture",
                "needs --mesh FILE or --builtin NAME",
            ))
        }
    };
    let frame = if a.wonder3d {
        FixtureFrame::Wonder3d
    } else {
        FixtureFrame::Camera
    };
    let set = write_recon_fixture(&cad, &a.out, a.views, a.corrupt, frame, a.seed)?;
    println!("{} views -> {}", a.views, set.display());
    Ok(())
}
