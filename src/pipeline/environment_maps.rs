//! The job's environment maps (`lights.environment_map`): the maps built into the binary (`"bundled"`),
//! every `.exr`/`.hdr` of a folder (sorted by name), or one file. Each is normalised to
//! [`MEAN_LUMINANCE`] (so that `lights.environment` means the same for every map), split into its
//! dominant light and the rest ([`crate::render::sun_extraction`]), and hashed (sha256 of the file's
//! bytes, recorded in every manifest). Its GPU-ready lighting is computed on first use.

use crate::assets::bundled::BUNDLED_HDRIS;
use crate::objects::source::sha256_hex;
use crate::pipeline::error::{PipelineError, Result};
use crate::render::environment::EnvironmentLighting;
use crate::render::environment_map::{decode_environment_map, EquirectMap};
use crate::render::sun_extraction::{extract_dominant_light, ExtractedLight, SplitMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The mean luminance (solid-angle weighted over the sphere, Rec. 709 weights) every map is scaled to
/// before `lights.environment` multiplies it: about the procedural sky's (0.46 for its mean colours).
pub const MEAN_LUMINANCE: f64 = 0.5;

/// The value of `lights.environment_map` that names the bundled maps.
pub const BUNDLED: &str = "bundled";

const FIELD: &str = "lights.environment_map";

/// One map of a job, ready to light scenes.
#[derive(Debug)]
pub struct PreparedMap {
    /// The file name (bundled maps: their name in `assets/hdri`).
    pub name: String,
    /// sha256 of the file's bytes.
    pub sha256: String,
    /// The normalised map (what the camera sees behind the scene).
    pub map: EquirectMap,
    /// The normalised map split into its dominant light and the rest.
    pub split: SplitMap,
    lighting: OnceLock<Arc<EnvironmentLighting>>,
}

/// Why a map's bytes cannot light a scene.
#[derive(Debug, thiserror::Error)]
pub enum UnusableMap {
    #[error(transparent)]
    Decode(#[from] crate::render::environment_map::MapDecodeError),
    #[error("the map is black (no positive radiance)")]
    Black,
}

impl PreparedMap {
    /// Decodes, normalises and splits a map's bytes.
    pub fn new(name: &str, bytes: &[u8]) -> std::result::Result<PreparedMap, UnusableMap> {
        let map = decode_environment_map(bytes)?.normalised(MEAN_LUMINANCE);
        if map.mean_luminance() <= 0.0 {
            return Err(UnusableMap::Black);
        }
        let split = extract_dominant_light(&map);
        Ok(PreparedMap {
            name: name.to_string(),
            sha256: sha256_hex(bytes),
            map,
            split,
            lighting: OnceLock::new(),
        })
    }

    /// The map's dominant light, if it has one (map frame, before the scene's yaw).
    pub fn light(&self) -> Option<ExtractedLight> {
        self.split.light
    }

    /// The SH, prefiltered map and background mips the renderer uploads (computed once).
    pub fn lighting(&self) -> Arc<EnvironmentLighting> {
        self.lighting
            .get_or_init(|| {
                Arc::new(EnvironmentLighting::from_map(
                    &self.split.lighting,
                    &self.map,
                ))
            })
            .clone()
    }
}

/// Whether `p` (the spec's value) names the bundled maps.
pub fn is_bundled(p: &Path) -> bool {
    p.as_os_str() == BUNDLED
}

/// The `.exr` and `.hdr` files of `dir`, sorted (under `serve`, not those that resolve outside it:
/// [`crate::util::folder_entries`]).
pub fn map_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let confine = crate::util::read_limits::ReadPolicy::current().confine_references;
    let (files, _) = crate::util::folder_entries::folder_entries(dir, confine)?;
    Ok(files
        .into_iter()
        .filter(|p| {
            let name = p.to_string_lossy().to_lowercase();
            name.ends_with(".exr") || name.ends_with(".hdr")
        })
        .collect())
}

/// Loads the maps `value` names (relative paths from `base`).
pub fn load_environment_maps(value: &Path, base: &Path) -> Result<Vec<Arc<PreparedMap>>> {
    let prepare = |name: &str, bytes: &[u8], shown: &str| {
        PreparedMap::new(name, bytes)
            .map(Arc::new)
            .map_err(|e| PipelineError::input(FIELD, format!("{shown}: {e}")))
    };
    if is_bundled(value) {
        return BUNDLED_HDRIS
            .iter()
            .map(|m| prepare(m.name, m.bytes, &format!("bundled map {}", m.name)))
            .collect();
    }
    let path = base.join(value);
    let files = if path.is_dir() {
        let files = map_files(&path)
            .map_err(|e| PipelineError::input(FIELD, format!("{}: {e}", path.display())))?;
        if files.is_empty() {
            return Err(PipelineError::input(
                FIELD,
                format!(
                    "{} has no .exr or .hdr maps (or use \"bundled\" for the built-in ones)",
                    path.display()
                ),
            ));
        }
        files
    } else {
        vec![path]
    };
    files
        .iter()
        .map(|f| {
            let bytes = crate::util::bounded_file::read_regular(f).map_err(|e| {
                PipelineError::input(FIELD, format!("{}: cannot read: {e}", f.display()))
            })?;
            let name = f
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            prepare(&name, &bytes, &f.display().to_string())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_maps_load_normalised_and_sunny_ones_have_a_light() {
        let maps = load_environment_maps(Path::new(BUNDLED), Path::new("/nonexistent")).unwrap();
        assert_eq!(maps.len(), BUNDLED_HDRIS.len());
        for m in &maps {
            assert!(
                (m.map.mean_luminance() - MEAN_LUMINANCE).abs() < 1e-3,
                "{}",
                m.name
            );
            assert_eq!(m.sha256.len(), 64);
        }
        let by_name = |n: &str| maps.iter().find(|m| m.name == n).unwrap();
        // The sun of esplanade and park and the studio's softbox are lights; the overcast street,
        // the forest's and the sunset's diffuse light are not.
        for sunny in ["esplanade.exr", "park.exr", "studio.exr"] {
            let l = by_name(sunny)
                .light()
                .unwrap_or_else(|| panic!("{sunny}: no light"));
            assert!(l.direction.z > 0.0, "{sunny}: the sun is above the horizon");
            assert!(l.share > 0.1, "{sunny}: {}", l.share);
        }
        for diffuse in ["city.exr", "forest.exr", "sunset.exr"] {
            assert!(by_name(diffuse).light().is_none(), "{diffuse}");
        }
        for m in &maps {
            if let Some(l) = m.light() {
                let lum = crate::render::environment_map::luminance(l.irradiance) as f32;
                eprintln!(
                    "{}: direction {:.2} colour {:?} irradiance {lum:.2} share {:.2} solid angle {:.4}",
                    m.name,
                    l.direction,
                    l.irradiance.map(|c| c / lum),
                    l.share,
                    l.solid_angle
                );
            } else {
                eprintln!("{}: no light", m.name);
            }
        }
    }
}
