//! The accuracy of the back-face rule (Eq. visib_inner) against ray-traced self-occlusion (DESIGN
//! section 9), per object and overall, next to the paper's Table "non_convex" for Linemod objects.

use super::chart::{BarChart, BarGroup};
use crate::geometry::sphere::fibonacci_sphere;
use crate::geometry::Pose;
use crate::labels::ppr::PprColumns;
use crate::labels::selection::select_keypoints;
use crate::labels::visibility::internal_visibility;
use crate::objects::ObjectCard;
use crate::raytrace::visibility::raytraced_visibility;
use crate::raytrace::MeshBvh;
use glam::DVec3;
use serde::Serialize;

/// BOP Linemod object names and the paper's Table "non_convex" (Binary, PPR) in percent.
pub fn linemod_reference(obj_id: u32) -> Option<(&'static str, f64, f64)> {
    Some(match obj_id {
        1 => ("ape", 87.6, 93.4),
        2 => ("benchvise", 66.0, 82.8),
        4 => ("camera", 83.5, 92.0),
        5 => ("can", 83.5, 93.0),
        6 => ("cat", 80.6, 88.0),
        8 => ("driller", 86.8, 89.5),
        9 => ("duck", 89.0, 91.9),
        10 => ("eggbox", 82.0, 91.6),
        11 => ("glue", 94.4, 96.9),
        12 => ("holepuncher", 60.4, 67.3),
        13 => ("iron", 87.7, 91.9),
        14 => ("lamp", 80.4, 84.5),
        15 => ("phone", 83.2, 91.4),
        _ => return None,
    })
}

/// Report options.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct VisibilityReportOptions {
    pub views: usize,
    /// End-of-segment tolerance as a fraction of the diameter.
    pub eps_fraction: f64,
}

impl Default for VisibilityReportOptions {
    fn default() -> Self {
        VisibilityReportOptions {
            views: 8,
            eps_fraction: crate::raytrace::visibility::DEFAULT_EPS_FRACTION,
        }
    }
}

/// Counts of one top-k precision.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TopK {
    pub k: String,
    pub selected: usize,
    pub truly_visible: usize,
    pub precision: f64,
}

/// Statistics of one object (or of all objects together).
#[derive(Debug, Clone, Default, Serialize)]
pub struct VisibilityStats {
    pub obj_id: Option<u32>,
    pub name: Option<String>,
    pub views: usize,
    pub keypoints: usize,
    pub true_positive: usize,
    pub false_positive: usize,
    pub true_negative: usize,
    pub false_negative: usize,
    /// Fraction of V_in = 1 keypoints that are truly visible (the paper's "Binary").
    pub binary_precision: f64,
    pub binary_accuracy: f64,
    pub binary_recall: f64,
    /// Precision of the top-k keypoints by PPR importance from V_in, k in {N_in/2, N', 128}.
    pub ppr_top_k: Vec<TopK>,
    pub paper_binary: Option<f64>,
    pub paper_ppr: Option<f64>,
}

impl VisibilityStats {
    fn finish(&mut self) {
        let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let (tp, fp, tn, fn_) = (
            self.true_positive,
            self.false_positive,
            self.true_negative,
            self.false_negative,
        );
        self.binary_precision = ratio(tp, tp + fp);
        self.binary_accuracy = ratio(tp + tn, tp + fp + tn + fn_);
        self.binary_recall = ratio(tp, tp + fn_);
        for t in &mut self.ppr_top_k {
            t.precision = ratio(t.truly_visible, t.selected);
        }
    }

    fn add(&mut self, o: &VisibilityStats) {
        self.views += o.views;
        self.keypoints += o.keypoints;
        self.true_positive += o.true_positive;
        self.false_positive += o.false_positive;
        self.true_negative += o.true_negative;
        self.false_negative += o.false_negative;
        if self.ppr_top_k.is_empty() {
            self.ppr_top_k = o
                .ppr_top_k
                .iter()
                .map(|t| TopK {
                    k: t.k.clone(),
                    ..TopK::default()
                })
                .collect();
        }
        for (a, b) in self.ppr_top_k.iter_mut().zip(&o.ppr_top_k) {
            a.selected += b.selected;
            a.truly_visible += b.truly_visible;
        }
    }
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct VisibilityReport {
    pub options: VisibilityReportOptions,
    pub objects: Vec<VisibilityStats>,
    pub overall: VisibilityStats,
}

/// The view poses: camera centres `2 x diameter x f_i` (Fibonacci sphere of `views` points, model
/// coordinates) looking at the model origin.
pub fn report_views(diameter: f64, views: usize) -> Vec<(DVec3, Pose)> {
    fibonacci_sphere(views)
        .into_iter()
        .map(|f| {
            let eye = 2.0 * diameter * f;
            let up = if f.z.abs() > 0.99 { DVec3::Y } else { DVec3::Z };
            (eye, Pose::look_at(eye, DVec3::ZERO, up))
        })
        .collect()
}

/// Evaluates one object: back-face `V_in` against ray-traced truth over the views.
pub fn object_stats(
    card: &ObjectCard,
    bvh: &MeshBvh,
    opts: &VisibilityReportOptions,
) -> VisibilityStats {
    let n = card.n();
    let ppr = PprColumns::from_row_major(&card.t_ppr, n);
    let eps = opts.eps_fraction * card.info.diameter;
    let mut s = VisibilityStats {
        obj_id: Some(card.obj_id),
        ppr_top_k: ["N_in/2", "N'", "128"]
            .iter()
            .map(|k| TopK {
                k: k.to_string(),
                ..TopK::default()
            })
            .collect(),
        ..VisibilityStats::default()
    };
    if let Some((name, b, p)) = linemod_reference(card.obj_id) {
        s.name = Some(name.to_string());
        s.paper_binary = Some(b);
        s.paper_ppr = Some(p);
    }
    for (eye, pose) in report_views(card.info.diameter, opts.views) {
        let truth = raytraced_visibility(bvh, &card.keypoints, eye, eps);
        let v_in: Vec<u8> = card
            .keypoints
            .iter()
            .zip(&card.normals)
            .map(|(p, nr)| internal_visibility(&pose, *p, *nr) as u8)
            .collect();
        s.views += 1;
        s.keypoints += n;
        for (a, t) in v_in.iter().zip(&truth) {
            match (*a != 0, *t != 0) {
                (true, true) => s.true_positive += 1,
                (true, false) => s.false_positive += 1,
                (false, false) => s.true_negative += 1,
                (false, true) => s.false_negative += 1,
            }
        }
        let n_in = v_in.iter().filter(|&&x| x != 0).count();
        if n_in == 0 {
            continue;
        }
        let importance: Vec<f32> = ppr
            .importance(&v_in)
            .into_iter()
            .map(|x| x as f32)
            .collect();
        for (slot, k) in [n_in / 2, n / 2, 128.min(n)].into_iter().enumerate() {
            let (sel, _) = select_keypoints(&importance, n_in, k, 0.0);
            s.ppr_top_k[slot].selected += sel.len();
            s.ppr_top_k[slot].truly_visible +=
                sel.iter().filter(|&&i| truth[i as usize] != 0).count();
        }
    }
    s.finish();
    s
}

/// Combines per-object statistics into the report.
pub fn assemble(
    objects: Vec<VisibilityStats>,
    options: VisibilityReportOptions,
) -> VisibilityReport {
    let mut overall = VisibilityStats::default();
    for o in &objects {
        overall.add(o);
    }
    overall.finish();
    VisibilityReport {
        options,
        objects,
        overall,
    }
}

fn pct(x: f64) -> String {
    format!("{:.1}", 100.0 * x)
}

impl VisibilityReport {
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("# Back-face visibility vs ray tracing\n\n");
        s.push_str(&format!(
            "{} views per object (camera centres 2 x diameter x Fibonacci directions), segment tolerance {} x diameter.\n\
             Binary precision = fraction of V_in = 1 keypoints that ray tracing confirms (the paper's \"Binary\");\n\
             PPR@k = precision of the k keypoints of highest importance computed from V_in.\n\n",
            self.options.views, self.options.eps_fraction
        ));
        s.push_str("| object | views | keypoints | binary precision % | paper Binary % | accuracy % | recall % | PPR@N_in/2 % | PPR@N' % | PPR@128 % | paper PPR % |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
        let opt = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.1}"));
        for o in self.objects.iter().chain(std::iter::once(&self.overall)) {
            let name = match (o.obj_id, &o.name) {
                (Some(id), Some(n)) => format!("{id} {n}"),
                (Some(id), None) => id.to_string(),
                _ => "**overall**".to_string(),
            };
            s.push_str(&format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                o.views,
                o.keypoints,
                pct(o.binary_precision),
                opt(o.paper_binary),
                pct(o.binary_accuracy),
                pct(o.binary_recall),
                pct(o.ppr_top_k[0].precision),
                pct(o.ppr_top_k[1].precision),
                pct(o.ppr_top_k[2].precision),
                opt(o.paper_ppr),
            ));
        }
        s
    }

    pub fn chart(&self) -> BarChart {
        BarChart {
            title: "back-face rule vs ray tracing".to_string(),
            series: vec![
                ("binary precision".to_string(), [66, 133, 244]),
                ("paper binary".to_string(), [160, 190, 240]),
                ("ppr@n'".to_string(), [52, 168, 83]),
                ("paper ppr".to_string(), [150, 210, 160]),
            ],
            groups: self
                .objects
                .iter()
                .map(|o| BarGroup {
                    label: o
                        .name
                        .clone()
                        .unwrap_or_else(|| o.obj_id.unwrap_or(0).to_string()),
                    values: vec![
                        Some(100.0 * o.binary_precision),
                        o.paper_binary,
                        Some(100.0 * o.ppr_top_k[1].precision),
                        o.paper_ppr,
                    ],
                })
                .collect(),
        }
    }
}
