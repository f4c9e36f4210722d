//! PBR material sets for the ground plane and the room walls, read from a folder of downloaded texture
//! sets (CPU side: the renderer uploads what [`MaterialSetFiles::load`] returns).
//!
//! # Layout
//!
//! Each subfolder of the folder is one material set, named after the subfolder; the folder itself is
//! a single set instead when it directly holds at least one recognised map (its subfolders are then not
//! looked at). Subfolders without any recognised map, hidden entries (names starting with `.`, which
//! includes macOS `._*` resource forks) and files that are not PNG or JPEG are ignored. Sets are listed
//! sorted by name, so the same folder always gives the same list.
//!
//! # File names
//!
//! A file's map is recognised from the end of its stem, case-insensitively, in either naming scheme
//! ([`NamingScheme`]); extensions `.png`, `.jpg`, `.jpeg`:
//!
//! | map | ambientCG `<Id>_<Res>-<FMT>_…` | Poly Haven `<name>_…_<res>` (`<res>` such as `2k`, optional) |
//! | --- | --- | --- |
//! | colour (required) | `_Color` | `_diff`, `_diffuse`, `_col`, `_albedo`, `_basecolor` |
//! | normal, OpenGL | `_NormalGL` | `_nor_gl` |
//! | normal, DirectX | `_NormalDX` (used only without a GL one) | `_nor_dx` (likewise) |
//! | roughness | `_Roughness` | `_rough` |
//! | ambient occlusion | `_AmbientOcclusion` | `_ao` |
//! | metalness | `_Metalness` | `_metal` |
//! | packed AO/roughness/metallic | | `_arm` (R = AO, G = roughness, B = metallic) |
//! | ignored | `_Displacement` | `_disp` |
//!
//! An ARM map, where present, is used instead of separate AO, roughness and metalness maps (those are
//! then neither read nor listed in [`MaterialSetFiles::files`]). Two files for the same map in one set
//! (say `_diff_1k.jpg` and `_diff_2k.jpg`) are an error rather than a silent pick.
//!
//! # What a loaded set holds
//!
//! [`MaterialSet`]: the colour map (sRGB, alpha as in the file), the normal map in the OpenGL convention
//! (+G points to the top of the image; a DirectX map has its green channel flipped, `G' = 255 - G`, when
//! it is loaded), and one linear ORM map packed like glTF's (R = occlusion, G = roughness, B = metallic)
//! built from the ARM map or from the separate maps (their R channel: they are grey). Without a map the
//! renderer uses the defaults: a flat normal (128, 128, 255), the draw's own roughness and
//! metallic, occlusion 1. [`OrmChannels`] tells which ORM channels came from files; the others hold
//! 255 (occlusion, roughness) or 0 (metallic).
//!
//! Every map is read through [`crate::util::image_file::read_rgba_with`], so the read limits (side,
//! pixel count, the bytes present against the size a header declares, regular files only) hold before
//! any pixel is decoded. A colour map larger than [`MAX_MATERIAL_SIDE`] on its longer side is
//! downscaled to it (aspect kept), and every other map of the set is resized to the colour map's size
//! if it differs (the `image` crate's resize, Triangle filter; resized normals are not renormalised:
//! the shader normalises).
//!
//! [`test_sets`] writes synthetic sets in both naming schemes, for tests and demos.

pub mod test_sets;

use crate::util::image_file::{read_rgba_with, ImageFileError, Rgba8};
use crate::util::read_limits::ReadLimits;
use std::path::{Path, PathBuf};

/// Longest side of a loaded colour map (larger ones are downscaled when loaded): the renderer uploads
/// each set, and 2048 px is more than a plane in a training image shows.
pub const MAX_MATERIAL_SIDE: u32 = 2048;

/// The two naming schemes of downloaded PBR texture sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NamingScheme {
    /// ambientCG: `<Id>_<Res>-<FMT>_<Map>.<ext>`, e.g. `Bricks059_1K-JPG_Color.jpg`.
    AmbientCg,
    /// Poly Haven: `<name>_<map>_<res>.<ext>`, e.g. `brick_wall_001_diff_1k.jpg`.
    PolyHaven,
}

/// What a recognised file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MapKind {
    Colour,
    NormalGl,
    NormalDx,
    Roughness,
    Occlusion,
    Metalness,
    /// Packed: R = ambient occlusion, G = roughness, B = metallic.
    Arm,
    /// Recognised and not used (displacement).
    Ignored,
}

impl MapKind {
    /// The map's name in messages.
    pub fn label(self) -> &'static str {
        match self {
            MapKind::Colour => "colour",
            MapKind::NormalGl => "OpenGL normal",
            MapKind::NormalDx => "DirectX normal",
            MapKind::Roughness => "roughness",
            MapKind::Occlusion => "ambient occlusion",
            MapKind::Metalness => "metalness",
            MapKind::Arm => "ARM (AO/roughness/metallic)",
            MapKind::Ignored => "displacement",
        }
    }
}

/// The stem suffixes (lower case, after an optional Poly Haven `_<digits>k`) of each map and scheme.
const SUFFIXES: &[(&str, MapKind, NamingScheme)] = &[
    ("_color", MapKind::Colour, NamingScheme::AmbientCg),
    ("_normalgl", MapKind::NormalGl, NamingScheme::AmbientCg),
    ("_normaldx", MapKind::NormalDx, NamingScheme::AmbientCg),
    ("_roughness", MapKind::Roughness, NamingScheme::AmbientCg),
    (
        "_ambientocclusion",
        MapKind::Occlusion,
        NamingScheme::AmbientCg,
    ),
    ("_metalness", MapKind::Metalness, NamingScheme::AmbientCg),
    ("_displacement", MapKind::Ignored, NamingScheme::AmbientCg),
    ("_diff", MapKind::Colour, NamingScheme::PolyHaven),
    ("_diffuse", MapKind::Colour, NamingScheme::PolyHaven),
    ("_col", MapKind::Colour, NamingScheme::PolyHaven),
    ("_albedo", MapKind::Colour, NamingScheme::PolyHaven),
    ("_basecolor", MapKind::Colour, NamingScheme::PolyHaven),
    ("_nor_gl", MapKind::NormalGl, NamingScheme::PolyHaven),
    ("_nor_dx", MapKind::NormalDx, NamingScheme::PolyHaven),
    ("_rough", MapKind::Roughness, NamingScheme::PolyHaven),
    ("_ao", MapKind::Occlusion, NamingScheme::PolyHaven),
    ("_metal", MapKind::Metalness, NamingScheme::PolyHaven),
    ("_arm", MapKind::Arm, NamingScheme::PolyHaven),
    ("_disp", MapKind::Ignored, NamingScheme::PolyHaven),
];

/// The names a set's colour map may have, for messages.
const EXPECTED_NAMES: &str = "a colour map named like `<Id>_<Res>-<FMT>_Color.jpg|png` (ambientCG) or \
     `<name>_diff_<res>.jpg|png` (Poly Haven; also `_diffuse`, `_col`, `_albedo`, `_basecolor`), with \
     optional `_NormalGL`/`_nor_gl`, `_Roughness`/`_rough`, `_AmbientOcclusion`/`_ao`, `_arm` maps";

/// The map a file name denotes, and its scheme; `None` for any other file (also hidden files and
/// extensions other than `.png`, `.jpg`, `.jpeg`).
pub fn classify_file_name(file_name: &str) -> Option<(MapKind, NamingScheme)> {
    if file_name.starts_with('.') {
        return None;
    }
    let lower = file_name.to_lowercase();
    let (stem, ext) = lower.rsplit_once('.')?;
    if !matches!(ext, "png" | "jpg" | "jpeg") {
        return None;
    }
    // A Poly Haven resolution token at the end: `_1k`, `_2k`, `_16k`.
    let stem = match stem.rsplit_once('_') {
        Some((head, res))
            if res.len() >= 2
                && res.ends_with('k')
                && res[..res.len() - 1].bytes().all(|b| b.is_ascii_digit()) =>
        {
            head
        }
        _ => stem,
    };
    SUFFIXES
        .iter()
        .find(|(suffix, ..)| stem.len() > suffix.len() && stem.ends_with(suffix))
        .map(|&(_, kind, scheme)| (kind, scheme))
}

/// The normal map file of a set and its convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NormalConvention {
    /// +G points to the top of the image (ambientCG `NormalGL`, Poly Haven `nor_gl`, Blender, glTF).
    OpenGl,
    /// +G points to the bottom of the image (`NormalDX`, `nor_dx`); flipped when loaded.
    DirectX,
}

/// A material set's files, found by [`list_material_sets`] without decoding anything.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaterialSetFiles {
    /// The set's name: its folder's name.
    pub name: String,
    /// The folder holding the files.
    pub folder: PathBuf,
    /// The scheme of the colour map's name.
    pub scheme: NamingScheme,
    pub colour: PathBuf,
    pub normal: Option<(PathBuf, NormalConvention)>,
    /// The packed AO/roughness/metallic map; when present, the three below are `None`.
    pub arm: Option<PathBuf>,
    pub roughness: Option<PathBuf>,
    pub occlusion: Option<PathBuf>,
    pub metalness: Option<PathBuf>,
}

/// Which channels of [`MaterialSet::orm`] come from files (the others hold 255 for occlusion and
/// roughness and 0 for metallic; the renderer uses the draw's own roughness and metallic there: 0.85 and 0 for the ground plane).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OrmChannels {
    pub occlusion: bool,
    pub roughness: bool,
    pub metallic: bool,
}

/// A decoded material set, every map the size of `colour`.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialSet {
    pub name: String,
    /// Base colour, sRGB.
    pub colour: Rgba8,
    /// Tangent-space normal, linear, OpenGL convention (+G up); `None`: flat (128, 128, 255).
    pub normal: Option<Rgba8>,
    /// Linear, packed R = occlusion, G = roughness, B = metallic, A = 255; `None`: no such map.
    pub orm: Option<Rgba8>,
    /// Which channels of `orm` came from files (all false when `orm` is `None`).
    pub orm_channels: OrmChannels,
}

/// Why material sets cannot be listed or loaded; messages name the folder or file.
#[derive(Debug, thiserror::Error)]
pub enum MaterialSetError {
    /// The folder (or an entry in it) cannot be read.
    #[error("{folder}: cannot read the material folder: {error}")]
    ReadFolder {
        folder: PathBuf,
        error: std::io::Error,
    },
    /// Neither the folder nor any subfolder holds a recognised map.
    #[error(
        "{folder}: no material set: expected subfolders (or the folder itself) holding {EXPECTED_NAMES}"
    )]
    NoSets { folder: PathBuf },
    /// A folder holds maps but no colour map (`found`: the recognised files).
    #[error(
        "{folder}: material set without a colour map (found {found}); expected {EXPECTED_NAMES}"
    )]
    NoColourMap { folder: PathBuf, found: String },
    /// Two files of one set for the same map.
    #[error("{folder}: two {} maps, {first} and {second}: keep one per set", .kind.label())]
    Duplicate {
        folder: PathBuf,
        kind: MapKind,
        first: PathBuf,
        second: PathBuf,
    },
    /// A map cannot be read or decoded (the message starts with the file's path).
    #[error(
        "{} (the {} map of material set {set:?}; expected a PNG or JPEG image)",
        .error.to_string().trim_end(),
        .kind.label()
    )]
    Image {
        set: String,
        kind: MapKind,
        error: ImageFileError,
    },
}

impl MaterialSetError {
    /// The folder or file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            MaterialSetError::ReadFolder { folder, .. }
            | MaterialSetError::NoSets { folder }
            | MaterialSetError::NoColourMap { folder, .. }
            | MaterialSetError::Duplicate { folder, .. } => folder,
            MaterialSetError::Image { error, .. } => error.path(),
        }
    }
}

/// The regular files and the subfolders of `folder`, each sorted by name (hidden entries left out;
/// under `serve`, links that resolve outside the folder too: [`crate::util::folder_entries`]).
fn folder_entries(folder: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), MaterialSetError> {
    let confine = crate::util::read_limits::ReadPolicy::current().confine_references;
    crate::util::folder_entries::folder_entries(folder, confine).map_err(|error| {
        MaterialSetError::ReadFolder {
            folder: folder.to_path_buf(),
            error,
        }
    })
}

/// The recognised maps among `files` (displacement left out).
fn recognised(files: &[PathBuf]) -> Vec<(PathBuf, MapKind, NamingScheme)> {
    files
        .iter()
        .filter_map(|p| {
            let name = p.file_name()?.to_string_lossy();
            let (kind, scheme) = classify_file_name(&name)?;
            (kind != MapKind::Ignored).then(|| (p.clone(), kind, scheme))
        })
        .collect()
}

/// The set in `folder` named `name` from its recognised maps (at least one).
fn assemble(
    name: String,
    folder: &Path,
    maps: Vec<(PathBuf, MapKind, NamingScheme)>,
) -> Result<MaterialSetFiles, MaterialSetError> {
    let mut slots: Vec<(MapKind, PathBuf, NamingScheme)> = Vec::new();
    for (path, kind, scheme) in maps {
        if let Some((_, first, _)) = slots.iter().find(|(k, ..)| *k == kind) {
            return Err(MaterialSetError::Duplicate {
                folder: folder.to_path_buf(),
                kind,
                first: first.clone(),
                second: path,
            });
        }
        slots.push((kind, path, scheme));
    }
    let take = |kind: MapKind| {
        slots
            .iter()
            .find(|(k, ..)| *k == kind)
            .map(|(_, p, s)| (p.clone(), *s))
    };
    let Some((colour, scheme)) = take(MapKind::Colour) else {
        let found: Vec<String> = slots
            .iter()
            .filter_map(|(_, p, _)| Some(p.file_name()?.to_string_lossy().into_owned()))
            .collect();
        return Err(MaterialSetError::NoColourMap {
            folder: folder.to_path_buf(),
            found: found.join(", "),
        });
    };
    let normal = match (take(MapKind::NormalGl), take(MapKind::NormalDx)) {
        (Some((p, _)), _) => Some((p, NormalConvention::OpenGl)),
        (None, Some((p, _))) => Some((p, NormalConvention::DirectX)),
        (None, None) => None,
    };
    let arm = take(MapKind::Arm).map(|(p, _)| p);
    let separate = |kind| take(kind).filter(|_| arm.is_none()).map(|(p, _)| p);
    Ok(MaterialSetFiles {
        name,
        folder: folder.to_path_buf(),
        scheme,
        colour,
        normal,
        roughness: separate(MapKind::Roughness),
        occlusion: separate(MapKind::Occlusion),
        metalness: separate(MapKind::Metalness),
        arm,
    })
}

/// The name of a set in `folder`: the folder's last component (the whole path when it has none).
fn set_name(folder: &Path) -> String {
    folder.file_name().map_or_else(
        || folder.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The material sets in `folder` (see the module documentation for the layout), sorted by name; only
/// names are looked at, nothing is decoded.
pub fn list_material_sets(folder: &Path) -> Result<Vec<MaterialSetFiles>, MaterialSetError> {
    let (files, dirs) = folder_entries(folder)?;
    let own = recognised(&files);
    if !own.is_empty() {
        return Ok(vec![assemble(set_name(folder), folder, own)?]);
    }
    let mut sets = Vec::new();
    for dir in dirs {
        let (files, _) = folder_entries(&dir)?;
        let maps = recognised(&files);
        if !maps.is_empty() {
            sets.push(assemble(set_name(&dir), &dir, maps)?);
        }
    }
    if sets.is_empty() {
        return Err(MaterialSetError::NoSets {
            folder: folder.to_path_buf(),
        });
    }
    sets.sort_by(|a, b| (&a.name, &a.folder).cmp(&(&b.name, &b.folder)));
    Ok(sets)
}

/// `img` as an `image` buffer.
fn buffer(img: Rgba8) -> image::RgbaImage {
    image::RgbaImage::from_raw(img.width, img.height, img.data)
        .expect("read_rgba_with returns width x height x 4 bytes")
}

/// `img` resized to `width x height` (Triangle filter); unchanged when it has that size.
fn resized(img: Rgba8, width: u32, height: u32) -> Rgba8 {
    if img.width == width && img.height == height {
        return img;
    }
    let out = image::imageops::resize(
        &buffer(img),
        width,
        height,
        image::imageops::FilterType::Triangle,
    );
    Rgba8 {
        width,
        height,
        data: out.into_raw(),
    }
}

/// The size of a `width x height` image whose longer side is capped at `max_side` (aspect kept).
fn capped_size(width: u32, height: u32, max_side: u32) -> (u32, u32) {
    let max_side = max_side.max(1);
    let long = width.max(height);
    if long <= max_side {
        return (width, height);
    }
    let scale =
        |v: u32| ((v as u64 * max_side as u64 + long as u64 / 2) / long as u64).max(1) as u32;
    (scale(width), scale(height))
}

impl MaterialSetFiles {
    /// The files [`MaterialSetFiles::load`] reads, in a fixed order (colour, normal, ARM or roughness,
    /// occlusion, metalness): what a job hashes for its manifest.
    pub fn files(&self) -> Vec<&Path> {
        let mut out = vec![self.colour.as_path()];
        out.extend(self.normal.as_ref().map(|(p, _)| p.as_path()));
        for p in [&self.arm, &self.roughness, &self.occlusion, &self.metalness] {
            out.extend(p.as_deref());
        }
        out
    }

    /// Decodes the set within `limits`, the colour map capped at [`MAX_MATERIAL_SIDE`].
    pub fn load(&self, limits: &ReadLimits) -> Result<MaterialSet, MaterialSetError> {
        self.load_with_max_side(limits, MAX_MATERIAL_SIDE)
    }

    /// Decodes the set within `limits`, the colour map downscaled when its longer side exceeds
    /// `max_side` and every other map resized to the colour map's size.
    pub fn load_with_max_side(
        &self,
        limits: &ReadLimits,
        max_side: u32,
    ) -> Result<MaterialSet, MaterialSetError> {
        let read = |path: &Path, kind: MapKind| {
            read_rgba_with(path, limits).map_err(|error| MaterialSetError::Image {
                set: self.name.clone(),
                kind,
                error,
            })
        };
        let colour = read(&self.colour, MapKind::Colour)?;
        let (w, h) = capped_size(colour.width, colour.height, max_side);
        let colour = resized(colour, w, h);
        let read_sized = |path: &Option<PathBuf>, kind: MapKind| -> Result<_, MaterialSetError> {
            path.as_deref()
                .map(|p| Ok(resized(read(p, kind)?, w, h)))
                .transpose()
        };
        let normal = match &self.normal {
            Some((p, convention)) => {
                let kind = match convention {
                    NormalConvention::OpenGl => MapKind::NormalGl,
                    NormalConvention::DirectX => MapKind::NormalDx,
                };
                let mut n = resized(read(p, kind)?, w, h);
                if *convention == NormalConvention::DirectX {
                    n.data
                        .chunks_exact_mut(4)
                        .for_each(|px| px[1] = 255 - px[1]);
                }
                Some(n)
            }
            None => None,
        };
        let (orm, orm_channels) = if let Some(arm) = read_sized(&self.arm, MapKind::Arm)? {
            let mut orm = arm;
            orm.data.chunks_exact_mut(4).for_each(|px| px[3] = 255);
            let all = OrmChannels {
                occlusion: true,
                roughness: true,
                metallic: true,
            };
            (Some(orm), all)
        } else {
            let ao = read_sized(&self.occlusion, MapKind::Occlusion)?;
            let rough = read_sized(&self.roughness, MapKind::Roughness)?;
            let metal = read_sized(&self.metalness, MapKind::Metalness)?;
            pack_orm(w, h, ao.as_ref(), rough.as_ref(), metal.as_ref())
        };
        Ok(MaterialSet {
            name: self.name.clone(),
            colour,
            normal,
            orm,
            orm_channels,
        })
    }
}

/// The ORM map of `w x h` from separate grey maps of that size (their R channel), `None` without any.
fn pack_orm(
    w: u32,
    h: u32,
    ao: Option<&Rgba8>,
    rough: Option<&Rgba8>,
    metal: Option<&Rgba8>,
) -> (Option<Rgba8>, OrmChannels) {
    let channels = OrmChannels {
        occlusion: ao.is_some(),
        roughness: rough.is_some(),
        metallic: metal.is_some(),
    };
    if channels == OrmChannels::default() {
        return (None, channels);
    }
    let n = w as usize * h as usize;
    let red = |m: Option<&Rgba8>, i: usize, default: u8| m.map_or(default, |m| m.data[4 * i]);
    let mut data = Vec::with_capacity(4 * n);
    for i in 0..n {
        data.extend([red(ao, i, 255), red(rough, i, 255), red(metal, i, 0), 255]);
    }
    let orm = Rgba8 {
        width: w,
        height: h,
        data,
    };
    (Some(orm), channels)
}

#[cfg(test)]
mod tests;
