//! `check-input KIND FILE` (a hidden command, for the hostile-input suite and for users who want to know
//! whether a file would be accepted): runs one reader of untrusted bytes on one file, under the process's
//! read policy, and says what it read or why it refused the file. The suite runs it in a child process
//! per case, with a time limit and a cap on live heap bytes (`VAPO_MAX_LIVE_BYTES`): a reader must
//! answer with an error, never panic, abort or hang.

use crate::util::bounded_file::read_regular;
use crate::util::read_limits::ReadPolicy;
use std::path::Path;

/// The readers `check-input` can run.
pub const KINDS: [&str; 12] = [
    "mesh",
    "image",
    "hdr",
    "exr",
    "tar",
    "npz",
    "spec",
    "recon",
    "models-info",
    "depth-png",
    "mask-png",
    "bundle",
];

/// Why `check-input` refused a file: the reader's own error (each reader has its own type).
pub type Refusal = Box<dyn std::error::Error + Send + Sync>;

/// A refusal of `check-input` itself, before a reader runs.
#[derive(Debug, thiserror::Error)]
pub enum CheckInputError {
    #[error("{}: cannot read: {error}", path.display())]
    Read {
        path: std::path::PathBuf,
        error: std::io::Error,
    },
    #[error("unknown kind `{0}` (expected one of {kinds})", kinds = KINDS.join(", "))]
    UnknownKind(String),
}

/// Whether a mesh is closed, and if not what the rigid-body drop makes of its holes: the drop's own
/// decision ([`crate::scene::solid_mesh::SolidMesh::of`]).
fn surface_summary(m: crate::objects::Mesh) -> String {
    use std::sync::Arc;
    let bvh = Arc::new(crate::raytrace::MeshBvh::new(&m.positions, &m.triangles));
    let solid = crate::scene::solid_mesh::SolidMesh::of(&Arc::new(m), &bvh);
    match (solid.closed, solid.holes_capped, solid.not_capped) {
        (true, 0, _) => "closed".to_string(),
        (true, n, _) => format!(
            "{n} hole{}, capped for the drop",
            if n == 1 { "" } else { "s" }
        ),
        (false, _, Some(why)) => format!("holes the drop cannot cap: {why}"),
        (false, _, None) => "not closed (no triangle has area)".to_string(),
    }
}

/// What a decoded environment map holds, for comparison with another decoder: per-channel mean and
/// maximum, and the pixels at four fixed places (x, y, r, g, b), as JSON.
fn map_stats(m: &crate::render::environment_map::EquirectMap) -> String {
    let n = m.rgb.len().max(1) as f64;
    let mean = [0, 1, 2].map(|k| m.rgb.iter().map(|c| c[k] as f64).sum::<f64>() / n);
    let max = [0, 1, 2].map(|k| m.rgb.iter().map(|c| c[k]).fold(0f32, f32::max));
    let probe: Vec<[f64; 5]> = [
        (0, 0),
        (m.width / 3, m.height / 2),
        (m.width - 1, m.height / 4),
        (m.width / 2, m.height - 1),
    ]
    .iter()
    .map(|&(x, y)| {
        let c = m.rgb[(y * m.width + x) as usize];
        [x as f64, y as f64, c[0] as f64, c[1] as f64, c[2] as f64]
    })
    .collect();
    serde_json::json!({"mean": mean, "max": max, "probe": probe}).to_string()
}

/// Runs reader `kind` on `path` under `policy`; `Ok` holds a one-line summary, `Err` the reader's error.
pub fn check_input(kind: &str, path: &Path, policy: &ReadPolicy) -> Result<String, Refusal> {
    let bytes = || {
        read_regular(path).map_err(|error| CheckInputError::Read {
            path: path.to_path_buf(),
            error,
        })
    };
    match kind {
        "mesh" => crate::objects::source::load_mesh_file_with(path, policy)
            .map(|m| {
                format!(
                    "mesh: {} vertices, {} triangles, {}",
                    m.positions.len(),
                    m.triangles.len(),
                    surface_summary(m)
                )
            })
            .map_err(Refusal::from),
        "image" => crate::util::image_file::read_rgba_with(path, &policy.limits)
            .map(|i| format!("image: {}x{}", i.width, i.height))
            .map_err(Refusal::from),
        // Environment maps (`lights.environment_map`): OpenEXR or Radiance HDR, by their magic bytes.
        "hdr" | "exr" => crate::render::environment_map::read_environment_map(path)
            .map(|m| format!("{kind}: {}x{} {}", m.width, m.height, map_stats(&m)))
            .map_err(Refusal::from),
        "tar" => crate::util::upload_tar::read_bundle_tar(&bytes()?, 64)
            .map(|f| format!("tar: {} files", f.len()))
            .map_err(Refusal::from),
        "npz" => crate::util::npz::read_npz(&bytes()?)
            .map(|m| format!("npz: {} arrays", m.len()))
            .map_err(Refusal::from),
        // `from_json` validates as it reads.
        "spec" => crate::pipeline::spec::JobSpec::from_json(&bytes()?)
            .map(|spec| format!("spec: {} images", spec.counts.images))
            .map_err(Refusal::from),
        "recon" => crate::objects::recon_set::load_recon_set_with(path, policy)
            .map(|s| format!("recon: {} views", s.views.len()))
            .map_err(Refusal::from),
        "models-info" => crate::objects::model_info::read_models_info(path)
            .map(|m| format!("models_info: {} objects", m.len()))
            .map_err(Refusal::from),
        "depth-png" => crate::dataset::depth_png::read_depth_png(path, 1.0)
            .map(|d| format!("depth: {}x{}", d.width, d.height))
            .map_err(Refusal::from),
        "mask-png" => crate::dataset::mask_png::read_mask_png(path)
            .map(|m| format!("mask: {}x{}", m.width, m.height))
            .map_err(Refusal::from),
        "bundle" => {
            // An upload as `serve` takes it: the tar's members stored and checked in a scratch folder.
            let files =
                crate::util::upload_tar::read_bundle_tar(&bytes()?, 64).map_err(Refusal::from)?;
            let scratch = std::env::temp_dir().join(format!("vapo-check-{}", std::process::id()));
            let r = crate::objects::bundle::store_bundle(&scratch, &files, &policy.limits);
            let _ = std::fs::remove_dir_all(&scratch);
            r.map(|(id, mesh, _)| format!("bundle: {id} ({mesh})"))
                .map_err(Refusal::from)
        }
        other => Err(CheckInputError::UnknownKind(other.to_string()).into()),
    }
}

/// The arguments of `check-input`.
#[derive(clap::Args, Debug)]
pub struct CheckInputArgs {
    /// mesh, image, hdr, exr, tar, npz, spec, recon, models-info, depth-png, mask-png or bundle.
    kind: String,
    file: std::path::PathBuf,
    /// Confine the files a mesh refers to its folder, as `serve` does.
    #[arg(long)]
    confined: bool,
}

/// Runs `check-input`: prints what the reader read, or fails with [`CommandError::Refused`] (exit 3).
pub fn run(
    a: CheckInputArgs,
    limits: crate::util::read_limits::ReadLimits,
) -> crate::commands::error::Result<()> {
    let policy = ReadPolicy {
        limits,
        confine_references: a.confined,
    };
    match check_input(&a.kind, &a.file, &policy) {
        Ok(summary) => {
            println!("{summary}");
            Ok(())
        }
        Err(e) => Err(crate::commands::error::CommandError::Refused(e)),
    }
}
