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
    let text =
        crate::util::bounded_file::read_regular_text(path).map_err(|e| ObjectError::io(path, e))?;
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

/// The exact maximum distance between two points: the same value as the maximum over all pairs of
/// `(p - q).length_squared()` (then `sqrt`), found by a farthest-point search per point in a k-d tree.
///
/// A node is skipped when the largest squared distance from the query to its box cannot exceed the best
/// so far; that bound is computed with the same f64 operations in the same order as the pair distance, and
/// f64 subtraction, squaring and addition are monotone, so no pair that could beat it is skipped. Points
/// are queried farthest from the bbox centre first, which finds a near-final best at once; a query whose
/// bound against the whole set cannot beat the best is skipped outright. Round objects, where pruning by
/// radius alone degenerates to all pairs, take O(n log n) here.
pub fn exact_diameter(points: &[DVec3]) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let tree = FarthestTree::new(points);
    let (lo, hi) = bbox_of(points);
    let c = 0.5 * (lo + hi);
    let mut order: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| ((*p - c).length_squared(), i))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut best2 = 0.0f64;
    for &(_, i) in &order {
        tree.farthest(points[i], &mut best2);
    }
    best2.sqrt()
}

/// The largest squared distance from `p` to a point of the box `[lo, hi]`, as an upper bound of
/// `(p - q).length_squared()` for every `q` in it (same operation order: `(x*x + y*y) + z*z`).
#[inline]
fn max_dist2(p: DVec3, lo: DVec3, hi: DVec3) -> f64 {
    let d = (p - lo).abs().max((hi - p).abs());
    d.length_squared()
}

/// A k-d tree over points for farthest-point queries (leaves of at most 16 points).
struct FarthestTree<'a> {
    points: &'a [DVec3],
    /// Point indices, grouped by leaf.
    order: Vec<usize>,
    /// Nodes: box, and either children (`left`, `right`) or a leaf range of `order`.
    nodes: Vec<FarthestNode>,
}

struct FarthestNode {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: `start..end` of `order`; internal: `usize::MAX` and the children in `left`/`right`.
    start: usize,
    end: usize,
    left: usize,
    right: usize,
}

impl<'a> FarthestTree<'a> {
    fn new(points: &'a [DVec3]) -> FarthestTree<'a> {
        let mut t = FarthestTree {
            points,
            order: (0..points.len()).collect(),
            nodes: Vec::new(),
        };
        t.build(0, points.len());
        t
    }

    fn build(&mut self, start: usize, end: usize) -> usize {
        let (lo, hi) = self.order[start..end].iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l, h), &i| (l.min(self.points[i]), h.max(self.points[i])),
        );
        let id = self.nodes.len();
        self.nodes.push(FarthestNode {
            lo,
            hi,
            start,
            end,
            left: usize::MAX,
            right: usize::MAX,
        });
        if end - start > 16 {
            let ext = hi - lo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = start + (end - start) / 2;
            let pts = self.points;
            self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                pts[a][axis].total_cmp(&pts[b][axis])
            });
            let left = self.build(start, mid);
            let right = self.build(mid, end);
            let n = &mut self.nodes[id];
            (n.start, n.left, n.right) = (usize::MAX, left, right);
        }
        id
    }

    /// Raises `best2` to the largest `(p - q).length_squared()` over the points q, where that beats it.
    fn farthest(&self, p: DVec3, best2: &mut f64) {
        let mut stack = vec![0usize];
        while let Some(id) = stack.pop() {
            let n = &self.nodes[id];
            if max_dist2(p, n.lo, n.hi) <= *best2 {
                continue;
            }
            if n.start != usize::MAX {
                for &q in &self.order[n.start..n.end] {
                    let d2 = (p - self.points[q]).length_squared();
                    if d2 > *best2 {
                        *best2 = d2;
                    }
                }
            } else {
                // The child that can reach farther is searched first (pushed last).
                let (a, b) = (&self.nodes[n.left], &self.nodes[n.right]);
                if max_dist2(p, a.lo, a.hi) > max_dist2(p, b.lo, b.hi) {
                    stack.extend([n.right, n.left]);
                } else {
                    stack.extend([n.left, n.right]);
                }
            }
        }
    }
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
    fn diameter_of_a_round_set_equals_brute_force() {
        // Nearly spherical: every pair is a candidate by radius, the case the k-d tree is for.
        let pts: Vec<DVec3> = crate::geometry::sphere::fibonacci_sphere(1500)
            .iter()
            .map(|p| *p * 50.0 * (1.0 + 0.01 * (p.x * 7.0).sin()) + DVec3::new(3.0, -2.0, 1.0))
            .collect();
        let mut brute = 0.0f64;
        for a in &pts {
            for b in &pts {
                brute = brute.max((*a - *b).length_squared());
            }
        }
        assert_eq!(exact_diameter(&pts), brute.sqrt());
        assert_eq!(exact_diameter(&pts[..2]), (pts[0] - pts[1]).length());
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
