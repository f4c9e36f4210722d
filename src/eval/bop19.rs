//! The scores of an evaluation from the errors of its estimates: BOP19's average recalls (AR_VSD
//! over 10 τ × 10 θ, AR_MSSD and AR_MSPD over 10 θ each, AR their mean; bop_toolkit's
//! `eval_bop19_pose.py`), the ADD(-S) recall at 0.1 d and the AUCs of ADD-S and ADD(-S) up to 10 cm
//! (PoseCNN's rule, [`crate::eval::auc`]), overall, per object and per visibility band.
//!
//! Every recall is one matching ([`crate::eval::matching::match_greedy`]) per image, object, metric
//! and threshold over all the image's targets; a subset (an object, a band of `visib_fract`) counts
//! its own targets and true positives of that matching, as bop_toolkit's per-object recalls do.

use crate::eval::auc::accuracy_auc;
use crate::eval::matching::{match_greedy, Recall, ScoredEstimate};
use std::collections::BTreeMap;

/// The metrics an estimate has errors for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Metric {
    /// VSD at the misalignment tolerance of this index in [`crate::eval::vsd::bop19_fractions`].
    Vsd(usize),
    /// MSSD divided by the diameter.
    Mssd,
    /// MSPD scaled to a 640 px wide image (px).
    Mspd,
    /// ADD-S for the symmetric objects, ADD for the others, divided by the diameter.
    AddSOrAdd,
    /// ADD-S (bop_toolkit's `adi`) for every object, divided by the diameter.
    AddS,
}

/// The upper end of the AUC's thresholds (mm): 10 cm, as YCB-V papers report it.
pub const AUC_MAX_MM: f64 = 100.0;

/// One ground-truth instance of an evaluated image.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    pub obj_id: u32,
    pub visib_fract: f64,
    /// A target (one of the `inst_count` most visible instances of a target object).
    pub valid: bool,
    pub diameter: f64,
}

/// One estimate the evaluation takes, with its errors against the instances of its object.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateErrors {
    pub obj_id: u32,
    pub score: f64,
    /// Per metric, `(instance index, error)` for every instance of the same object, in order.
    pub errors: BTreeMap<Metric, Vec<(usize, f64)>>,
}

/// The instances and estimates of one evaluated image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageErrors {
    pub scene_id: u32,
    pub im_id: u32,
    pub instances: Vec<Instance>,
    pub estimates: Vec<EstimateErrors>,
}

/// The estimate matched to each instance of `image` for `metric` at `threshold`.
pub fn match_image(image: &ImageErrors, metric: Metric, threshold: f64) -> Vec<Option<usize>> {
    let valid: Vec<bool> = image.instances.iter().map(|i| i.valid).collect();
    let mut matched = vec![None; valid.len()];
    let objects: std::collections::BTreeSet<u32> =
        image.estimates.iter().map(|e| e.obj_id).collect();
    for obj in objects {
        let (ids, ests): (Vec<usize>, Vec<ScoredEstimate>) = image
            .estimates
            .iter()
            .enumerate()
            .filter(|(_, e)| e.obj_id == obj)
            .map(|(k, e)| {
                let errors = e.errors.get(&metric).cloned().unwrap_or_default();
                (
                    k,
                    ScoredEstimate {
                        score: e.score,
                        errors,
                    },
                )
            })
            .unzip();
        for (gt, m) in match_greedy(&ests, &valid, threshold)
            .into_iter()
            .enumerate()
        {
            if let Some(m) = m {
                matched[gt] = Some(ids[m]);
            }
        }
    }
    matched
}

/// Recalls of `metric` at each of `thresholds`, counting the instances `keep` accepts.
pub fn recalls(
    images: &[ImageErrors],
    metric: Metric,
    thresholds: &[f64],
    keep: &dyn Fn(&Instance) -> bool,
) -> Vec<Recall> {
    thresholds
        .iter()
        .map(|&th| {
            let mut r = Recall::default();
            for im in images {
                let matched = match_image(im, metric, th);
                let valid: Vec<bool> = im.instances.iter().map(|i| i.valid && keep(i)).collect();
                r.add(&valid, &matched);
            }
            r
        })
        .collect()
}

/// The mean of recall values (0 for none), summed as `np.mean` sums them ([`numpy_sum`]), so the
/// average recalls equal bop_toolkit's to the last bit.
pub fn mean_recall(r: &[Recall]) -> f64 {
    if r.is_empty() {
        0.0
    } else {
        numpy_sum(&r.iter().map(Recall::value).collect::<Vec<_>>()) / r.len() as f64
    }
}

/// NumPy's pairwise summation of float64 (`pairwise_sum` in its `loops_utils.h`): under 8 values
/// in order; up to 128 in eight interleaved partial sums, combined pairwise, then the rest in order;
/// above, the two halves (the first a multiple of 8 long) summed apart.
pub fn numpy_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        return a.iter().fold(0.0, |s, v| s + v);
    }
    if n <= 128 {
        let mut r = [0f64; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for v in &a[i..] {
            s += v;
        }
        return s;
    }
    let half = n / 2;
    let half = half - half % 8;
    numpy_sum(&a[..half]) + numpy_sum(&a[half..])
}

/// The error (mm) of each target `keep` accepts under `metric` with the estimate matched to it
/// without a threshold (greedy by score, the lowest error of those left), infinite when no estimate
/// is left for it: the input of the AUC. `metric` is [`Metric::AddS`] or [`Metric::AddSOrAdd`],
/// whose errors are divided by the diameter; they are scaled back here.
pub fn matched_errors_mm(
    images: &[ImageErrors],
    metric: Metric,
    keep: &dyn Fn(&Instance) -> bool,
) -> Vec<f64> {
    let mut out = Vec::new();
    for im in images {
        let matched = match_image(im, metric, f64::INFINITY);
        for (gt, (inst, m)) in im.instances.iter().zip(&matched).enumerate() {
            if !inst.valid || !keep(inst) {
                continue;
            }
            let e = m
                .and_then(|k| {
                    im.estimates[k]
                        .errors
                        .get(&metric)
                        .and_then(|errs| errs.iter().find(|(g, _)| *g == gt).map(|(_, e)| *e))
                })
                .map_or(f64::INFINITY, |e| e * inst.diameter);
            out.push(e);
        }
    }
    out
}

/// The scores of one set of targets (all, an object, a band).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scores {
    pub targets: u64,
    pub ar: f64,
    pub ar_vsd: f64,
    pub ar_mssd: f64,
    pub ar_mspd: f64,
    /// Recall at each threshold (VSD averaged over τ), for the plots.
    pub recall_vsd: Vec<f64>,
    pub recall_mssd: Vec<f64>,
    pub recall_mspd: Vec<f64>,
    #[serde(rename = "recall_add_s_or_add_0.1d")]
    pub recall_add_s_or_add_01d: f64,
    pub auc_add_s: f64,
    pub auc_add_s_or_add: f64,
}

/// The thresholds of one evaluation.
#[derive(Debug, Clone)]
pub struct Thresholds {
    /// VSD's τ (fractions of the diameter), one [`Metric::Vsd`] index each.
    pub vsd_taus: Vec<f64>,
    /// VSD's and MSSD's correctness thresholds θ (fractions of the diameter).
    pub fractions: Vec<f64>,
    /// MSPD's thresholds (px at 640 px width).
    pub mspd_px: Vec<f64>,
}

impl Thresholds {
    pub fn bop19() -> Thresholds {
        Thresholds {
            vsd_taus: crate::eval::vsd::bop19_fractions(),
            fractions: crate::eval::vsd::bop19_fractions(),
            mspd_px: crate::eval::vsd::bop19_mspd_thresholds(),
        }
    }
}

/// The scores of the targets `keep` accepts.
pub fn scores(images: &[ImageErrors], th: &Thresholds, keep: &dyn Fn(&Instance) -> bool) -> Scores {
    let per_tau: Vec<Vec<Recall>> = (0..th.vsd_taus.len())
        .map(|k| recalls(images, Metric::Vsd(k), &th.fractions, keep))
        .collect();
    let all_vsd: Vec<Recall> = per_tau.iter().flatten().copied().collect();
    let recall_vsd: Vec<f64> = (0..th.fractions.len())
        .map(|j| mean_recall(&per_tau.iter().map(|r| r[j]).collect::<Vec<_>>()))
        .collect();
    let mssd = recalls(images, Metric::Mssd, &th.fractions, keep);
    let mspd = recalls(images, Metric::Mspd, &th.mspd_px, keep);
    let (ar_vsd, ar_mssd, ar_mspd) = (
        mean_recall(&all_vsd),
        mean_recall(&mssd),
        mean_recall(&mspd),
    );
    let add = recalls(images, Metric::AddSOrAdd, &[0.1], keep)[0];
    let targets = mssd.first().map_or(0, |r| r.targets);
    Scores {
        targets,
        ar: (ar_vsd + ar_mssd + ar_mspd) / 3.0,
        ar_vsd,
        ar_mssd,
        ar_mspd,
        recall_vsd,
        recall_mssd: mssd.iter().map(Recall::value).collect(),
        recall_mspd: mspd.iter().map(Recall::value).collect(),
        recall_add_s_or_add_01d: add.value(),
        auc_add_s: accuracy_auc(&matched_errors_mm(images, Metric::AddS, keep), AUC_MAX_MM),
        auc_add_s_or_add: accuracy_auc(
            &matched_errors_mm(images, Metric::AddSOrAdd, keep),
            AUC_MAX_MM,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inst(obj_id: u32, visib_fract: f64) -> Instance {
        Instance {
            obj_id,
            visib_fract,
            valid: true,
            diameter: 100.0,
        }
    }

    /// One estimate per instance with the same error `e` under every metric.
    fn image(errors: &[f64]) -> ImageErrors {
        let instances: Vec<Instance> = errors.iter().map(|_| inst(1, 0.5)).collect();
        let estimates = errors
            .iter()
            .enumerate()
            .map(|(gt, &e)| {
                let mut m = BTreeMap::new();
                for metric in
                    (0..10)
                        .map(Metric::Vsd)
                        .chain([Metric::Mssd, Metric::AddS, Metric::AddSOrAdd])
                {
                    m.insert(metric, vec![(gt, e)]);
                }
                m.insert(Metric::Mspd, vec![(gt, e * 100.0)]);
                EstimateErrors {
                    obj_id: 1,
                    score: 1.0 - gt as f64 * 0.01,
                    errors: m,
                }
            })
            .collect();
        ImageErrors {
            scene_id: 0,
            im_id: 0,
            instances,
            estimates,
        }
    }

    /// Errors of 0.12 d: correct at the eight thresholds above 0.12 of MSSD and VSD (0.15 … 0.5)
    /// and at the MSPD thresholds above 12 px (15 … 50), wrong at 0.1 d for ADD; its AUC is the
    /// area of a step at 12 mm.
    #[test]
    fn recalls_average_over_thresholds() {
        let images = [image(&[0.12, 0.12])];
        let s = scores(&images, &Thresholds::bop19(), &|_| true);
        assert_eq!(s.targets, 2);
        assert!((s.ar_mssd - 0.8).abs() < 1e-12, "{s:?}");
        assert!((s.ar_vsd - 0.8).abs() < 1e-12);
        assert!((s.ar_mspd - 0.8).abs() < 1e-12);
        assert_eq!(s.recall_add_s_or_add_01d, 0.0);
        // PoseCNN's rule: 1 - 12/100 plus the right-end excess 12 / (2 · 100).
        assert!(
            (s.auc_add_s - (1.0 - 0.12 + 0.06)).abs() < 1e-12,
            "{}",
            s.auc_add_s
        );
    }

    /// The pairwise order gives another last bit than a plain left-to-right sum on values chosen
    /// for it, and the same value where the order cannot matter.
    #[test]
    fn sums_in_numpys_pairwise_order() {
        let v: Vec<f64> = (0..100).map(|i| 0.1 + (i % 7) as f64 * 0.037).collect();
        let plain = v.iter().fold(0.0, |s, x| s + x);
        let mut r = [0f64; 8];
        for (k, x) in v[..96].iter().enumerate() {
            r[k % 8] += x;
        }
        let by_hand = ((r[0] + r[1]) + (r[2] + r[3]))
            + ((r[4] + r[5]) + (r[6] + r[7]))
            + v[96]
            + v[97]
            + v[98]
            + v[99];
        assert_eq!(numpy_sum(&v), by_hand);
        assert_ne!(
            numpy_sum(&v),
            plain,
            "the values should tell the orders apart"
        );
        assert_eq!(numpy_sum(&[1.0, 2.0, 3.0]), 6.0);
        let big: Vec<f64> = (0..300).map(|i| i as f64).collect();
        assert_eq!(numpy_sum(&big), 44850.0);
    }

    /// A band counts only its targets; an instance without an estimate is a miss, and its AUC error
    /// is infinite.
    #[test]
    fn subsets_count_their_own_targets() {
        let mut im = image(&[0.01, 0.3]);
        im.instances.push(inst(1, 0.05));
        let th = Thresholds::bop19();
        let all = scores(std::slice::from_ref(&im), &th, &|_| true);
        assert_eq!(all.targets, 3);
        let low = scores(std::slice::from_ref(&im), &th, &|i| i.visib_fract < 0.1);
        assert_eq!((low.targets, low.ar_mssd), (1, 0.0));
        let errs = matched_errors_mm(std::slice::from_ref(&im), Metric::AddS, &|_| true);
        assert_eq!(errs, vec![1.0, 30.0, f64::INFINITY]);
        assert_eq!(all.recall_add_s_or_add_01d, 1.0 / 3.0);
    }
}
