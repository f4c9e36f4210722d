//! BOP `models_info.json`: diameter, bounding box and symmetries; computed when absent.

use super::error::{ObjectError, Result};
use super::mesh::bbox_of;
use crate::geometry::pose::{mat3_from_row_major, orthonormality_error};
use crate::geometry::{ContinuousSymmetry, DiscreteSymmetry, Symmetries};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Model info of one object (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    pub diameter: f64,
    pub min: DVec3,
    pub size: DVec3,
    pub symmetries: Symmetries,
}

impl ModelInfo {
    /// Computes diameter (exact maximum vertex distance) and bbox from vertices; no symmetries.
    pub fn compute(points: &[DVec3]) -> ModelInfo {
        let (lo, hi) = bbox_of(points);
        ModelInfo {
            diameter: exact_diameter(points),
            min: lo,
            size: hi - lo,
            symmetries: Symmetries::none(),
        }
    }

    /// The bbox centre.
    pub fn centre(&self) -> DVec3 {
        self.min + 0.5 * self.size
    }
}

/// One entry of `models_info.json` as BOP writes it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RawModelInfo {
    pub diameter: f64,
    pub min_x: f64,
    pub min_y: f64,
    pub min_z: f64,
    pub size_x: f64,
    pub size_y: f64,
    pub size_z: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetries_discrete: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetries_continuous: Option<Vec<RawContinuous>>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RawContinuous {
    pub axis: Vec<f64>,
    pub offset: Vec<f64>,
}

/// Tolerance on `R^T R - I` for BOP's discrete symmetries (they are rounded; ~1e-6 in practice).
pub const ROTATION_TOLERANCE: f64 = 1e-3;

impl RawModelInfo {
    /// Validates an entry; `where_` is the JSON path prefix for errors (e.g. `"10"`).
    pub fn to_info(&self, path: &Path, where_: &str) -> Result<ModelInfo> {
        let bad = |field: String, msg: String| ObjectError::malformed(path, field, msg);
        if !(self.diameter.is_finite() && self.diameter > 0.0) {
            return Err(bad(
                format!("{where_}.diameter"),
                format!("must be a positive number, got {}", self.diameter),
            ));
        }
        let symmetries = parse_symmetries(
            self.symmetries_discrete.as_deref(),
            self.symmetries_continuous.as_deref(),
            path,
            where_,
        )?;
        Ok(ModelInfo {
            diameter: self.diameter,
            min: DVec3::new(self.min_x, self.min_y, self.min_z),
            size: DVec3::new(self.size_x, self.size_y, self.size_z),
            symmetries,
        })
    }

    pub fn from_info(info: &ModelInfo) -> RawModelInfo {
        let s = &info.symmetries;
        RawModelInfo {
            diameter: info.diameter,
            min_x: info.min.x,
            min_y: info.min.y,
            min_z: info.min.z,
            size_x: info.size.x,
            size_y: info.size.y,
            size_z: info.size.z,
            symmetries_discrete: (!s.discrete.is_empty()).then(|| {
                s.discrete
                    .iter()
                    .map(|d| {
                        let r = crate::geometry::pose::mat3_to_row_major(&d.r);
                        vec![
                            r[0], r[1], r[2], d.t.x, r[3], r[4], r[5], d.t.y, r[6], r[7], r[8],
                            d.t.z, 0.0, 0.0, 0.0, 1.0,
                        ]
                    })
                    .collect()
            }),
            symmetries_continuous: (!s.continuous.is_empty()).then(|| {
                s.continuous
                    .iter()
                    .map(|c| RawContinuous {
                        axis: c.axis.to_array().to_vec(),
                        offset: c.offset.to_array().to_vec(),
                    })
                    .collect()
            }),
        }
    }
}

/// Validates BOP symmetry entries (`symmetries_discrete` row-major 4x4 with mm translation,
/// `symmetries_continuous` `{axis, offset}`); `where_` prefixes the JSON path in errors.
pub fn parse_symmetries(
    discrete: Option<&[Vec<f64>]>,
    continuous: Option<&[RawContinuous]>,
    path: &Path,
    where_: &str,
) -> Result<Symmetries> {
    let bad = |field: String, msg: String| ObjectError::malformed(path, field, msg);
    let mut sym = Symmetries::none();
    for (i, m) in discrete.unwrap_or_default().iter().enumerate() {
        let field = format!("{where_}.symmetries_discrete[{i}]");
        if m.len() != 16 || m.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                field,
                format!(
                    "expected 16 finite numbers (row-major 4x4), got {}",
                    m.len()
                ),
            ));
        }
        let r = mat3_from_row_major(&[m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]]);
        if orthonormality_error(&r) > ROTATION_TOLERANCE || r.determinant() < 0.0 {
            return Err(bad(
                field,
                "the 3x3 part is not a rotation (within 1e-3)".to_string(),
            ));
        }
        sym.discrete.push(DiscreteSymmetry {
            r,
            t: DVec3::new(m[3], m[7], m[11]),
        });
    }
    for (i, c) in continuous.unwrap_or_default().iter().enumerate() {
        let field = format!("{where_}.symmetries_continuous[{i}]");
        if c.axis.len() != 3 || c.offset.len() != 3 {
            return Err(bad(
                field,
                "axis and offset need 3 numbers each".to_string(),
            ));
        }
        let axis = DVec3::new(c.axis[0], c.axis[1], c.axis[2]);
        if !axis.is_finite() || axis.length() < 1e-9 {
            return Err(bad(
                format!("{field}.axis"),
                "must be a non-zero vector".to_string(),
            ));
        }
        sym.continuous.push(ContinuousSymmetry {
            axis: axis.normalize(),
            offset: DVec3::new(c.offset[0], c.offset[1], c.offset[2]),
        });
    }
    Ok(sym)
}

/// Reads a BOP `models_info.json` (object id → info).
pub fn read_models_info(path: &Path) -> Result<BTreeMap<u32, ModelInfo>> {
    let text = std::fs::read_to_string(path).map_err(|e| ObjectError::io(path, e))?;
    parse_models_info(path, &text)
}

pub fn parse_models_info(path: &Path, text: &str) -> Result<BTreeMap<u32, ModelInfo>> {
    let raw: BTreeMap<String, RawModelInfo> = serde_json::from_str(text).map_err(|e| {
        ObjectError::malformed(
            path,
            format!("line {} column {}", e.line(), e.column()),
            e.to_string(),
        )
    })?;
    let mut out = BTreeMap::new();
    for (k, v) in &raw {
        let id: u32 = k.parse().map_err(|_| {
            ObjectError::malformed(path, format!("key \"{k}\""), "object ids must be integers")
        })?;
        out.insert(id, v.to_info(path, &format!("\"{k}\""))?);
    }
    Ok(out)
}

/// Serialises model infos as BOP's `models_info.json`.
pub fn models_info_json(infos: &BTreeMap<u32, ModelInfo>) -> String {
    let raw: BTreeMap<String, RawModelInfo> = infos
        .iter()
        .map(|(k, v)| (k.to_string(), RawModelInfo::from_info(v)))
        .collect();
    // Keys in numeric order, as BOP writes them.
    let mut keys: Vec<&u32> = infos.keys().collect();
    keys.sort();
    let mut s = String::from("{\n");
    for (i, k) in keys.iter().enumerate() {
        let v = serde_json::to_string(&raw[&k.to_string()]).expect("plain data serialises");
        s.push_str(&format!("  \"{k}\": {v}"));
        s.push_str(if i + 1 < keys.len() { ",\n" } else { "\n" });
    }
    s.push_str("}\n");
    s
}

/// The exact maximum distance between two points.
///
/// Points are sorted by distance `r` from the bbox centre; the pair (i, j) can only beat the best `D` if
/// `r_i + r_j > D`, which prunes almost all pairs while keeping the result exact.
pub fn exact_diameter(points: &[DVec3]) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let (lo, hi) = bbox_of(points);
    let c = 0.5 * (lo + hi);
    let mut order: Vec<(f64, DVec3)> = points.iter().map(|p| ((*p - c).length(), *p)).collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best2 = 0.0f64;
    for i in 0..order.len() {
        let (ri, pi) = order[i];
        let best = best2.sqrt();
        if ri + order[0].0 <= best {
            break;
        }
        for &(rj, pj) in &order[i + 1..] {
            if ri + rj <= best {
                break;
            }
            best2 = best2.max((pi - pj).length_squared());
        }
    }
    best2.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diameter_equals_brute_force() {
        // A deterministic scatter with a clear but non-axis-aligned diameter.
        let mut pts = Vec::new();
        let mut s = 12345u64;
        for _ in 0..600 {
            let mut r = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            };
            pts.push(DVec3::new(r() * 30.0, r() * 20.0, r() * 50.0));
        }
        let mut brute = 0.0f64;
        for a in &pts {
            for b in &pts {
                brute = brute.max((*a - *b).length());
            }
        }
        assert_eq!(exact_diameter(&pts), brute);
    }

    #[test]
    fn bad_symmetry_is_named() {
        let text = r#"{"10": {"diameter": 1.0, "min_x": 0, "min_y": 0, "min_z": 0, "size_x": 1, "size_y": 1, "size_z": 1,
            "symmetries_discrete": [[2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]]}}"#;
        let e = parse_models_info(Path::new("m.json"), text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"10\".symmetries_discrete[0]"), "{e}");
    }
}
