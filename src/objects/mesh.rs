//! The CPU triangle mesh every importer produces before anything else touches it.
//!
//! Read normals of zero length are replaced by computed area-weighted ones; a vertex on no face keeps a
//! zero normal and cannot become a keypoint.

use super::error::{ObjectError, Result};
use super::normals::area_weighted_vertex_normals;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// A triangle mesh in millimetres. Positions are read in their declared type and widened to f64.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<DVec3>,
    /// Unit vertex normals (computed, area-weighted, where the file has none).
    pub normals: Vec<DVec3>,
    /// True when `normals` were computed rather than read.
    pub normals_computed: bool,
    /// Linear RGBA in [0, 1] per vertex, when the file has colours.
    pub colors: Option<Vec<[f32; 4]>>,
    /// Texture coordinates per vertex, when the file has them.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// The base-colour texture, resolved relative to the mesh file.
    pub texture: Option<PathBuf>,
    pub triangles: Vec<[u32; 3]>,
}

/// Triangles that were dropped as degenerate while finishing a mesh.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FinishStats {
    pub degenerate_dropped: usize,
    /// Vertices whose normal in the file was the zero vector, given a computed normal instead.
    pub zero_normals_replaced: usize,
    /// Vertices whose normal in the file was not finite (NaN or infinite), given a computed normal.
    pub nonfinite_normals_replaced: usize,
}

impl Mesh {
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Validates indices, drops degenerate triangles (repeated index or zero area), rejects empty meshes
    /// and computes normals if absent; `path` names the file in errors.
    pub fn finish(&mut self, path: &Path) -> Result<FinishStats> {
        if self.positions.is_empty() {
            return Err(ObjectError::unusable(path, "the mesh has no vertices"));
        }
        let n = self.positions.len() as u64;
        for (i, p) in self.positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(ObjectError::malformed(
                    path,
                    format!("vertex {i}"),
                    format!("coordinate is not finite ({}, {}, {})", p.x, p.y, p.z),
                ));
            }
        }
        for (f, tri) in self.triangles.iter().enumerate() {
            for &v in tri {
                if v as u64 >= n {
                    return Err(ObjectError::malformed(
                        path,
                        format!("face {f}"),
                        format!("vertex index {v} is out of range (the mesh has {n} vertices)"),
                    ));
                }
            }
        }
        let before = self.triangles.len();
        let pos = &self.positions;
        self.triangles.retain(|&[a, b, c]| {
            if a == b || b == c || a == c {
                return false;
            }
            let (pa, pb, pc) = (pos[a as usize], pos[b as usize], pos[c as usize]);
            (pb - pa).cross(pc - pa).length_squared() > 0.0
        });
        let dropped = before - self.triangles.len();
        if self.triangles.is_empty() {
            return Err(ObjectError::unusable(
                path,
                if before == 0 {
                    "the mesh has no faces".to_string()
                } else {
                    format!("all {before} faces are degenerate")
                },
            ));
        }
        let mut zero_normals_replaced = 0;
        let mut nonfinite_normals_replaced = 0;
        if self.normals.len() != self.positions.len() {
            self.normals = area_weighted_vertex_normals(&self.positions, &self.triangles);
            self.normals_computed = true;
        } else {
            for nrm in self.normals.iter_mut() {
                // A non-finite normal (YCB's google-16k OBJs have `vn nan nan nan`) is treated as a
                // zero one: replaced by the computed normal below.
                if !nrm.is_finite() {
                    *nrm = DVec3::ZERO;
                    nonfinite_normals_replaced += 1;
                }
                let l = nrm.length();
                if l > 0.0 {
                    *nrm /= l;
                }
            }
            if nonfinite_normals_replaced > 0 {
                tracing::warn!(
                    file = %path.display(),
                    count = nonfinite_normals_replaced,
                    "normals that are not finite in the file were recomputed from the faces"
                );
            }
            // Zero normals in the file (real BOP models have a few) are replaced by computed ones.
            if self.normals.iter().any(|n| n.length_squared() == 0.0) {
                let computed = area_weighted_vertex_normals(&self.positions, &self.triangles);
                for (n, c) in self.normals.iter_mut().zip(computed) {
                    if n.length_squared() == 0.0 {
                        *n = c;
                        zero_normals_replaced += 1;
                    }
                }
            }
        }
        Ok(FinishStats {
            degenerate_dropped: dropped,
            zero_normals_replaced: zero_normals_replaced - nonfinite_normals_replaced,
            nonfinite_normals_replaced,
        })
    }

    /// Multiplies all positions by `scale` (to millimetres).
    pub fn scale(&mut self, scale: f64) {
        for p in &mut self.positions {
            *p *= scale;
        }
    }

    /// The axis-aligned bounding box of the vertices.
    pub fn bbox(&self) -> (DVec3, DVec3) {
        bbox_of(&self.positions)
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|&[a, b, c]| {
                let (pa, pb, pc) = (
                    self.positions[a as usize],
                    self.positions[b as usize],
                    self.positions[c as usize],
                );
                0.5 * (pb - pa).cross(pc - pa).length()
            })
            .sum()
    }
}

/// The cell of a grid of 1e-4 mm that `p` (mm) falls in: vertices at one place (a mesh's vertices
/// split at seams) share it.
pub fn position_key(p: DVec3) -> [i64; 3] {
    [p.x, p.y, p.z].map(|c| (c * 1e4).round() as i64)
}

/// The axis-aligned bounding box of a point set (min, max).
pub fn bbox_of(points: &[DVec3]) -> (DVec3, DVec3) {
    points.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}
