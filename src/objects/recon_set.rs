//! Reconstruction sets (DESIGN section 11; paper: "Extension for CAD-Free Object Pose Estimation"): m
//! meshes of one object, each reconstructed from one input image whose object-to-camera rotation `R_i`
//! is known, each with a similarity transform into the object frame.
//!
//! The manifest (JSON, unknown fields rejected; mesh paths relative to the manifest's folder, without
//! `..`):
//!
//! ```json
//! { "preset": "wonder3d", "diameter": 102.1,
//!   "views": [ { "mesh": "view_0.ply", "cam_R_m2c": [1,0,0, 0,1,0, 0,0,1] }, ... ],
//!   "symmetries_discrete": [...], "symmetries_continuous": [...] }
//! ```
//!
//! Without a preset each view gives `"mesh_to_object": {"rotation": [9, row-major], "translation": [3, mm],
//! "scale": s}` (x_obj = s R x + t), and `diameter` (optional) overrides the computed one. The `wonder3d`
//! preset derives the transform: Wonder3D exports its mesh in the input camera's frame with axes swapped
//! (x, z, y) and normalised scale, so the swap is applied, then `R_i^T`, then a scale about the bbox
//! centre to `diameter` (or by `scale`). A transform with a reflection (the swap has one) also reverses
//! the triangle winding, so faces keep facing outwards. Without symmetry info the object is asymmetric.

use super::error::{ObjectError, Result};
use super::mesh::{bbox_of, Mesh};
use super::model_info::{exact_diameter, parse_symmetries, RawContinuous, ROTATION_TOLERANCE};
use super::source::sha256_hex;
use crate::geometry::nearest_view::view_direction;
use crate::geometry::pose::{mat3_from_row_major, orthonormality_error};
use crate::geometry::Symmetries;
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::path::{Component, Path, PathBuf};

/// The most meshes a set may hold.
pub const MAX_VIEWS: usize = 64;

/// A similarity transform `x_obj = scale * rotation * x + translation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimilarity {
    pub rotation: Vec<f64>,
    pub translation: Vec<f64>,
    #[serde(default = "one")]
    pub scale: f64,
}

fn one() -> f64 {
    1.0
}

/// One view of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawReconView {
    pub mesh: PathBuf,
    /// Object-to-camera rotation of the input image, row-major.
    #[serde(rename = "cam_R_m2c")]
    pub cam_r_m2c: Vec<f64>,
    #[serde(default)]
    pub mesh_to_object: Option<RawSimilarity>,
}

/// The manifest as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawReconSet {
    #[serde(default)]
    pub preset: Option<String>,
    #[serde(default)]
    pub diameter: Option<f64>,
    #[serde(default)]
    pub scale: Option<f64>,
    pub views: Vec<RawReconView>,
    #[serde(default)]
    pub symmetries_discrete: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub symmetries_continuous: Option<Vec<RawContinuous>>,
}

/// One reconstruction, in the object frame.
#[derive(Debug, Clone)]
pub struct ReconView {
    pub file: PathBuf,
    pub sha256: String,
    pub mesh: Mesh,
    pub cam_r_m2c: DMat3,
}

impl ReconView {
    /// The direction the input image saw the object along, in the object frame: `R_i^T e_z`.
    pub fn direction(&self) -> DVec3 {
        view_direction(&self.cam_r_m2c)
    }
}

/// A loaded reconstruction set.
#[derive(Debug, Clone)]
pub struct ReconSet {
    pub path: PathBuf,
    /// sha256 over the manifest's bytes and each mesh's sha256: the set's identity.
    pub sha256: String,
    pub views: Vec<ReconView>,
    /// The object's diameter when the manifest gives one (mm).
    pub diameter: Option<f64>,
    pub symmetries: Symmetries,
}

impl ReconSet {
    /// The view directions, in view order.
    pub fn directions(&self) -> Vec<DVec3> {
        self.views.iter().map(ReconView::direction).collect()
    }

    /// The mesh files of the set (resolved), in view order.
    pub fn mesh_files(&self) -> Vec<PathBuf> {
        self.views.iter().map(|v| v.file.clone()).collect()
    }
}

/// The axis swap of the `wonder3d` preset: (x, y, z) -> (x, z, y).
pub const WONDER3D_SWAP: DMat3 = DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::Y);

/// Applies `x -> scale * m * x + t` to a mesh (m orthogonal, det +-1): normals turn with `m`, and a
/// reflection reverses each triangle's winding so that faces keep facing outwards.
pub fn transform_mesh(mesh: &mut Mesh, m: DMat3, scale: f64, t: DVec3) {
    for p in &mut mesh.positions {
        *p = scale * (m * *p) + t;
    }
    for n in &mut mesh.normals {
        *n = (m * *n).normalize_or_zero();
    }
    if m.determinant() < 0.0 {
        for tri in &mut mesh.triangles {
            tri.swap(1, 2);
        }
    }
}

/// The `wonder3d` preset's transform of one mesh (DESIGN section 11): `y = R_i^T P x` (P the axis swap),
/// then `x_obj = c + s (y - c)` with c the bbox centre of y and `s = diameter / diam(y)` (or `s = scale`).
/// Returns (linear part, scale, translation) for [`transform_mesh`].
pub fn wonder3d_transform(
    positions: &[DVec3],
    cam_r_m2c: &DMat3,
    target: Target,
) -> (DMat3, f64, DVec3) {
    let m = cam_r_m2c.transpose() * WONDER3D_SWAP;
    let y: Vec<DVec3> = positions.iter().map(|p| m * *p).collect();
    let (lo, hi) = bbox_of(&y);
    let c = 0.5 * (lo + hi);
    let s = match target {
        Target::Diameter(d) => d / exact_diameter(&y),
        Target::Scale(s) => s,
    };
    // c + s (m x - c) = s m x + (1 - s) c
    (m, s, (1.0 - s) * c)
}

/// How the `wonder3d` preset scales a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    Diameter(f64),
    Scale(f64),
}

fn rotation_from(path: &Path, field: &str, v: &[f64], proper: bool) -> Result<DMat3> {
    if v.len() != 9 {
        return Err(ObjectError::malformed(
            path,
            field,
            format!("expected 9 numbers (row-major 3x3), got {}", v.len()),
        ));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(ObjectError::malformed(
            path,
            format!("{field}[{k}]"),
            "must be a finite number",
        ));
    }
    let r = mat3_from_row_major(&v.try_into().expect("9 numbers"));
    if orthonormality_error(&r) > ROTATION_TOLERANCE || (proper && r.determinant() < 0.0) {
        return Err(ObjectError::malformed(
            path,
            field,
            if proper {
                "is not a rotation (orthonormal within 1e-3, determinant +1)"
            } else {
                "is not orthonormal within 1e-3"
            },
        ));
    }
    Ok(r)
}

fn positive(path: &Path, field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ObjectError::malformed(
            path,
            field,
            format!("must be a positive number, got {v}"),
        ))
    }
}

/// A mesh path of the manifest: relative, inside the manifest's folder.
fn mesh_path(set: &Path, field: &str, p: &Path) -> Result<PathBuf> {
    let inside = p
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if !inside || p.as_os_str().is_empty() {
        return Err(ObjectError::malformed(
            set,
            field,
            format!(
                "`{}` must be a path relative to the manifest's folder, without `..`",
                p.display()
            ),
        ));
    }
    Ok(set.parent().unwrap_or(Path::new(".")).join(p))
}

/// The mesh paths a manifest names, as written (for path checks before loading); errors name the JSON
/// path.
pub fn manifest_meshes(
    bytes: &[u8],
) -> std::result::Result<Vec<PathBuf>, serde_path_to_error::Error<serde_json::Error>> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let raw: RawReconSet = serde_path_to_error::deserialize(de)?;
    Ok(raw.views.into_iter().map(|v| v.mesh).collect())
}

/// Reads and validates a reconstruction set manifest and its meshes (transformed into the object frame),
/// under the process's read policy.
pub fn load_recon_set(path: &Path) -> Result<ReconSet> {
    load_recon_set_with(path, &crate::util::read_limits::ReadPolicy::current())
}

/// [`load_recon_set`] under `policy`: confined, each mesh must resolve (after symlinks) inside the
/// manifest's folder, as the files a mesh refers to must.
pub fn load_recon_set_with(
    path: &Path,
    policy: &crate::util::read_limits::ReadPolicy,
) -> Result<ReconSet> {
    load_recon_set_checked(path, policy, |_| Ok(()))
}

/// [`load_recon_set_with`], calling `check` with each mesh's path (the manifest's folder joined with its
/// entry) before it is opened: a checked job spec compares it with the file recorded at its check.
pub fn load_recon_set_checked(
    path: &Path,
    policy: &crate::util::read_limits::ReadPolicy,
    check: impl Fn(&Path) -> Result<()>,
) -> Result<ReconSet> {
    use crate::util::bounded_file::read_regular;
    let bytes = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse_recon_set(path, &bytes, |p| {
        check(p)?;
        let file = if policy.confine_references {
            let rel = p.strip_prefix(dir).unwrap_or(p).to_string_lossy();
            crate::util::file_reference::resolve_reference(path, &rel, true)
                .map_err(|e| ObjectError::malformed(path, "views", e.to_string()))?
        } else {
            p.to_path_buf()
        };
        let bytes = read_regular(&file).map_err(|e| ObjectError::io(p, e))?;
        Ok((
            crate::objects::source::load_mesh_file_with(&file, policy)?,
            sha256_hex(&bytes),
        ))
    })
}

/// [`load_recon_set`] with the manifest's bytes given and meshes read by `read_mesh` (mesh, sha256).
pub fn parse_recon_set(
    path: &Path,
    bytes: &[u8],
    read_mesh: impl Fn(&Path) -> Result<(Mesh, String)>,
) -> Result<ReconSet> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let raw: RawReconSet = serde_path_to_error::deserialize(de).map_err(|e| {
        let inner = e.inner();
        ObjectError::malformed(
            path,
            format!(
                "{} (line {} column {})",
                e.path(),
                inner.line(),
                inner.column()
            ),
            inner.to_string(),
        )
    })?;
    let m = raw.views.len();
    if m == 0 || m > MAX_VIEWS {
        return Err(ObjectError::malformed(
            path,
            "views",
            format!("must hold 1 to {MAX_VIEWS} views, got {m}"),
        ));
    }
    let wonder3d = match raw.preset.as_deref() {
        None => false,
        Some("wonder3d") => true,
        Some(other) => {
            return Err(ObjectError::malformed(
                path,
                "preset",
                format!("unknown preset `{other}` (known: wonder3d)"),
            ))
        }
    };
    if let Some(d) = raw.diameter {
        positive(path, "diameter", d)?;
    }
    let target = if wonder3d {
        match (raw.diameter, raw.scale) {
            (Some(d), None) => Target::Diameter(d),
            (None, Some(s)) => Target::Scale(positive(path, "scale", s)?),
            _ => {
                return Err(ObjectError::malformed(
                    path,
                    "diameter",
                    "the wonder3d preset needs exactly one of `diameter` (mm) and `scale`",
                ))
            }
        }
    } else {
        if raw.scale.is_some() {
            return Err(ObjectError::malformed(
                path,
                "scale",
                "only with the wonder3d preset; give each view's mesh_to_object.scale",
            ));
        }
        Target::Scale(1.0)
    };
    let symmetries = parse_symmetries(
        raw.symmetries_discrete.as_deref(),
        raw.symmetries_continuous.as_deref(),
        path,
        "",
    )?;
    let mut hasher_input = sha256_hex(bytes);
    let mut views = Vec::with_capacity(m);
    for (i, v) in raw.views.iter().enumerate() {
        let at = format!("views[{i}]");
        let file = mesh_path(path, &format!("{at}.mesh"), &v.mesh)?;
        let r = rotation_from(path, &format!("{at}.cam_R_m2c"), &v.cam_r_m2c, true)?;
        let (mut mesh, sha) = read_mesh(&file)?;
        let (lin, s, t) = match (&v.mesh_to_object, wonder3d) {
            (Some(_), true) => {
                return Err(ObjectError::malformed(
                    path,
                    format!("{at}.mesh_to_object"),
                    "is derived by the wonder3d preset; remove it or the preset",
                ))
            }
            (None, true) => wonder3d_transform(&mesh.positions, &r, target),
            (None, false) => {
                return Err(ObjectError::malformed(
                    path,
                    format!("{at}.mesh_to_object"),
                    "is missing (or set \"preset\": \"wonder3d\")",
                ))
            }
            (Some(x), false) => {
                let f = format!("{at}.mesh_to_object");
                let lin = rotation_from(path, &format!("{f}.rotation"), &x.rotation, false)?;
                if x.translation.len() != 3 || x.translation.iter().any(|v| !v.is_finite()) {
                    return Err(ObjectError::malformed(
                        path,
                        format!("{f}.translation"),
                        "expected 3 finite numbers (mm)",
                    ));
                }
                let s = positive(path, &format!("{f}.scale"), x.scale)?;
                (
                    lin,
                    s,
                    DVec3::new(x.translation[0], x.translation[1], x.translation[2]),
                )
            }
        };
        transform_mesh(&mut mesh, lin, s, t);
        if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(ObjectError::malformed(
                path,
                format!("{at}.mesh"),
                format!(
                    "vertex {v} of {} is not finite in the object frame (a mesh of zero extent, or a \
                     transform that overflows)",
                    file.display()
                ),
            ));
        }
        hasher_input.push_str(&sha);
        views.push(ReconView {
            file,
            sha256: sha,
            mesh,
            cam_r_m2c: r,
        });
    }
    Ok(ReconSet {
        path: path.to_path_buf(),
        sha256: sha256_hex(hasher_input.as_bytes()),
        views,
        diameter: raw.diameter,
        symmetries,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    fn rot(ax: DVec3, deg: f64) -> DMat3 {
        DMat3::from_axis_angle(ax.normalize(), deg.to_radians())
    }

    /// A mesh in the object frame, written as Wonder3D would (camera frame, swapped axes, unit
    /// diameter, centred), comes back through the preset with the same vertices and outward normals.
    #[test]
    fn wonder3d_preset_round_trips_a_known_similarity() {
        let obj = Builtin::Rock.mesh();
        let d = exact_diameter(&obj.positions);
        let (lo, hi) = obj.bbox();
        let c = 0.5 * (lo + hi);
        let r = rot(DVec3::new(0.3, -1.0, 0.4), 73.0);
        // y = c + (x - c) / s' has bbox centre c and diameter d / s'; Wonder3D's mesh is P^-1 R y.
        let s_prime = d / 0.9;
        let mut w3d = obj.clone();
        let inv = WONDER3D_SWAP.inverse() * r;
        let shift = c - c / s_prime;
        for p in &mut w3d.positions {
            *p = inv * (*p / s_prime + shift);
        }
        for n in &mut w3d.normals {
            *n = inv * *n;
        }
        for t in &mut w3d.triangles {
            t.swap(1, 2);
        }
        let manifest = serde_json::json!({
            "preset": "wonder3d", "diameter": d,
            "views": [{"mesh": "v0.ply", "cam_R_m2c": crate::geometry::pose::mat3_to_row_major(&r)}],
        });
        let set = parse_recon_set(
            Path::new("/sets/rock.json"),
            manifest.to_string().as_bytes(),
            |p| {
                assert_eq!(p, Path::new("/sets/v0.ply"));
                Ok((w3d.clone(), "x".into()))
            },
        )
        .unwrap();
        let back = &set.views[0].mesh;
        for (a, b) in back.positions.iter().zip(&obj.positions) {
            assert!((*a - *b).length() < 1e-9 * d, "{a} vs {b}");
        }
        for (a, b) in back.normals.iter().zip(&obj.normals) {
            assert!((*a - *b).length() < 1e-9);
        }
        assert_eq!(back.triangles, obj.triangles);
        assert!((set.views[0].direction() - r.transpose() * DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn explicit_transform_is_applied() {
        let obj = Builtin::Brick.mesh();
        let r = rot(DVec3::Y, 90.0);
        let manifest = serde_json::json!({
            "views": [{"mesh": "a.ply", "cam_R_m2c": [1,0,0, 0,1,0, 0,0,1],
                       "mesh_to_object": {"rotation": crate::geometry::pose::mat3_to_row_major(&r),
                                          "translation": [1, 2, 3], "scale": 2.0}}],
        });
        let set = parse_recon_set(Path::new("s.json"), manifest.to_string().as_bytes(), |_| {
            Ok((obj.clone(), "x".into()))
        })
        .unwrap();
        let p = set.views[0].mesh.positions[5];
        let want = 2.0 * (r * obj.positions[5]) + DVec3::new(1.0, 2.0, 3.0);
        assert!((p - want).length() < 1e-12);
        assert!(set.symmetries.discrete.is_empty() && set.symmetries.continuous.is_empty());
    }

    #[test]
    fn bad_manifests_name_the_field() {
        let cases = [
            (r#"{"views": []}"#, "views: must hold 1 to 64"),
            (
                r#"{"views": [{"mesh": "../x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1]}], "preset": "wonder3d", "diameter": 1}"#,
                "views[0].mesh: `../x.ply` must be a path relative",
            ),
            (
                r#"{"views": [{"mesh": "x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,-1]}], "preset": "wonder3d", "diameter": 1}"#,
                "views[0].cam_R_m2c: is not a rotation",
            ),
            (
                r#"{"views": [{"mesh": "x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1]}], "preset": "wonder3d"}"#,
                "diameter: the wonder3d preset needs exactly one",
            ),
            (
                r#"{"views": [{"mesh": "x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1]}]}"#,
                "views[0].mesh_to_object: is missing",
            ),
            (
                r#"{"views": [{"mesh": "x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1]}], "preset": "nerf", "diameter": 1}"#,
                "preset: unknown preset `nerf`",
            ),
            (
                r#"{"views": [{"mesh": "x.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1], "pose": 1}]}"#,
                "views[0]",
            ),
        ];
        for (text, want) in cases {
            let e = parse_recon_set(Path::new("set.json"), text.as_bytes(), |_| {
                Ok((Builtin::Brick.mesh(), "x".into()))
            })
            .unwrap_err()
            .to_string();
            assert!(e.starts_with("set.json: "), "{e}");
            assert!(e.contains(want), "{text}\n  gave: {e}\n  want: {want}");
        }
    }
}
