//! Metrics for models that predict VAPO's outputs: per keypoint a pixel position and a visibility
//! score, scored against the labels (`kp/{im:06d}.npz`: `uv`, `v`, `v_ex`, `v_in`, `importance`).
//!
//! - **2D error** (px): `|uv_pred - uv|` over the keypoints that are truly visible (`v = 1`).
//! - **Visibility**: the score against each of `v`, `v_ex` and `v_in` as a binary classifier:
//!   precision and recall at score ≥ 0.5, and the average precision over the score ranking (VOC's
//!   rule with COCO's 101 recall points, bop_toolkit's `score.calc_ap`).
//! - **Top-k error**: the 2D error over each instance's k most important keypoints (stable order of
//!   decreasing `importance`, the order `selected` comes from; paper Eq. of the PPR importance), for k
//!   = half the instance's visible keypoints, k = N' (the number the labels select, N / 2) and k = 128
//!   (each at most N).

/// One labelled instance and its prediction (N keypoints each).
#[derive(Debug, Clone)]
pub struct KeypointCase<'a> {
    pub uv: &'a [[f32; 2]],
    pub v: &'a [u8],
    pub v_ex: &'a [u8],
    pub v_in: &'a [u8],
    pub importance: &'a [f32],
    pub selected: usize,
    pub uv_pred: &'a [[f64; 2]],
    pub vis_score: &'a [f64],
}

/// The visibility label sets scored.
pub const LABELS: [&str; 3] = ["v", "v_ex", "v_in"];

/// Accumulates keypoint cases; [`KeypointAccumulator::finish`] gives the scores.
#[derive(Debug, Clone, Default)]
pub struct KeypointAccumulator {
    instances: u64,
    visible_errors: Vec<f64>,
    /// Per label set, `(score, label)` of every keypoint.
    ranked: [Vec<(f64, bool)>; 3],
    /// Per k rule, the errors of the top-k keypoints (with a finite labelled position).
    top_k: [Vec<f64>; 3],
}

/// Precision, recall and AP of one label set.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VisibilityScores {
    pub positives: u64,
    pub precision_at_0_5: f64,
    pub recall_at_0_5: f64,
    pub ap: f64,
}

/// The keypoint scores of a set of instances.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct KeypointScores {
    pub instances: u64,
    pub visible_keypoints: u64,
    pub error_px_mean: f64,
    pub error_px_median: f64,
    /// `v`, `v_ex`, `v_in`.
    pub visibility: Vec<(String, VisibilityScores)>,
    /// Mean 2D error of the top-k keypoints by importance: k = N_vis / 2, k = N', k = 128.
    pub top_k_error_px: Vec<(String, f64)>,
}

fn error(a: [f32; 2], b: [f64; 2]) -> f64 {
    ((a[0] as f64 - b[0]).powi(2) + (a[1] as f64 - b[1]).powi(2)).sqrt()
}

impl KeypointAccumulator {
    pub fn add(&mut self, c: &KeypointCase) {
        let n = c.uv.len();
        self.instances += 1;
        for i in 0..n {
            if c.v[i] == 1 && c.uv[i][0].is_finite() {
                self.visible_errors.push(error(c.uv[i], c.uv_pred[i]));
            }
        }
        for (r, labels) in self.ranked.iter_mut().zip([c.v, c.v_ex, c.v_in]) {
            r.extend((0..n).map(|i| (c.vis_score[i], labels[i] == 1)));
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| c.importance[b].total_cmp(&c.importance[a]));
        let n_vis = c.v.iter().filter(|&&x| x == 1).count();
        for (acc, k) in self.top_k.iter_mut().zip([n_vis / 2, c.selected, 128]) {
            acc.extend(
                order
                    .iter()
                    .take(k.min(n))
                    .filter(|&&i| c.uv[i][0].is_finite())
                    .map(|&i| error(c.uv[i], c.uv_pred[i])),
            );
        }
    }

    pub fn finish(&self) -> KeypointScores {
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let mut sorted = self.visible_errors.clone();
        sorted.sort_by(f64::total_cmp);
        let median = match sorted.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => sorted[n / 2],
            n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
        };
        KeypointScores {
            instances: self.instances,
            visible_keypoints: self.visible_errors.len() as u64,
            error_px_mean: mean(&self.visible_errors),
            error_px_median: median,
            visibility: LABELS
                .iter()
                .zip(&self.ranked)
                .map(|(name, r)| (name.to_string(), visibility_scores(r)))
                .collect(),
            top_k_error_px: ["n_vis_half", "n_selected", "128"]
                .iter()
                .zip(&self.top_k)
                .map(|(name, e)| (name.to_string(), mean(e)))
                .collect(),
        }
    }
}

/// Precision and recall at score ≥ 0.5 and the AP of a ranking (`(score, positive)` per item).
pub fn visibility_scores(items: &[(f64, bool)]) -> VisibilityScores {
    let positives = items.iter().filter(|x| x.1).count() as u64;
    let predicted: Vec<&(f64, bool)> = items.iter().filter(|x| x.0 >= 0.5).collect();
    let tp = predicted.iter().filter(|x| x.1).count() as f64;
    let ratio = |a: f64, b: f64| if b == 0.0 { 0.0 } else { a / b };
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by(|&a, &b| items[b].0.total_cmp(&items[a].0));
    let (mut rec, mut pre) = (
        Vec::with_capacity(items.len()),
        Vec::with_capacity(items.len()),
    );
    let (mut t, mut f) = (0.0, 0.0);
    for i in order {
        if items[i].1 {
            t += 1.0;
        } else {
            f += 1.0;
        }
        rec.push(ratio(t, positives as f64));
        pre.push(t / (t + f));
    }
    VisibilityScores {
        positives,
        precision_at_0_5: ratio(tp, predicted.len() as f64),
        recall_at_0_5: ratio(tp, positives as f64),
        ap: average_precision(&rec, &pre),
    }
}

/// VOC's average precision with COCO's 101 recall points (bop_toolkit's `score.calc_ap`): the
/// points sorted by recall between (0, 0) and (1, 0), at each of the recalls 0, 0.01, …, 1 the largest
/// precision at that recall or above, averaged.
pub fn average_precision(rec: &[f64], pre: &[f64]) -> f64 {
    let mut pts: Vec<(f64, f64)> = rec.iter().copied().zip(pre.iter().copied()).collect();
    // np.argsort's default sort is not stable, but which of equal recalls comes first does not change
    // the largest precision at or above a recall.
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut m: Vec<(f64, f64)> = Vec::with_capacity(pts.len() + 2);
    m.push((0.0, 0.0));
    m.extend(pts);
    m.push((1.0, 0.0));
    // The largest precision at each recall or above, from the right.
    let mut best = vec![0f64; m.len()];
    let mut run = f64::NEG_INFINITY;
    for i in (0..m.len()).rev() {
        run = run.max(m[i].1);
        best[i] = run;
    }
    let total: f64 = (0..=100)
        .map(|k| {
            let rt = k as f64 / 100.0;
            // The first point (by recall) at or above rt; the largest precision from there on.
            m.iter().position(|p| p.0 >= rt).map_or(0.0, |i| best[i])
        })
        .sum();
    total / 101.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A perfect ranking has AP 1; a ranking with every negative first has the precision of its
    /// positives at each recall.
    #[test]
    fn average_precision_of_known_rankings() {
        let perfect: Vec<(f64, bool)> = (0..10).map(|i| (1.0 - i as f64 / 10.0, i < 4)).collect();
        assert_eq!(visibility_scores(&perfect).ap, 1.0);
        // One negative, then one positive: precision 1/2 at recall 1; AP = 0.5 over all 101 points.
        let worst = [(0.9, false), (0.1, true)];
        let s = visibility_scores(&worst);
        assert!((s.ap - 0.5).abs() < 1e-12, "{s:?}");
        assert_eq!((s.precision_at_0_5, s.recall_at_0_5), (0.0, 0.0));
    }

    /// Predictions shifted by (3, 4) px are 5 px off everywhere; top-k follows the importance.
    #[test]
    fn errors_of_a_shifted_prediction() {
        let uv: Vec<[f32; 2]> = (0..8).map(|i| [i as f32 * 10.0, 5.0]).collect();
        let mut pred: Vec<[f64; 2]> = uv
            .iter()
            .map(|p| [p[0] as f64 + 3.0, p[1] as f64 + 4.0])
            .collect();
        // The least important keypoint is 100 px off.
        pred[7] = [uv[7][0] as f64 + 100.0, uv[7][1] as f64];
        let v = [1, 1, 1, 1, 1, 1, 0, 1];
        let importance: Vec<f32> = (0..8).map(|i| 1.0 - i as f32 / 8.0).collect();
        let scores: Vec<f64> = v.iter().map(|&x| x as f64).collect();
        let mut acc = KeypointAccumulator::default();
        acc.add(&KeypointCase {
            uv: &uv,
            v: &v,
            v_ex: &v,
            v_in: &[1; 8],
            importance: &importance,
            selected: 4,
            uv_pred: &pred,
            vis_score: &scores,
        });
        let s = acc.finish();
        assert_eq!(s.visible_keypoints, 7);
        assert!((s.error_px_mean - (6.0 * 5.0 + 100.0) / 7.0).abs() < 1e-9);
        assert!((s.error_px_median - 5.0).abs() < 1e-9);
        // Top 3 (7 visible / 2) and top 4 (N') are 5 px off; the top 128 (all 8) include the outlier.
        assert!((s.top_k_error_px[0].1 - 5.0).abs() < 1e-9);
        assert!((s.top_k_error_px[1].1 - 5.0).abs() < 1e-9);
        assert!((s.top_k_error_px[2].1 - (7.0 * 5.0 + 100.0) / 8.0).abs() < 1e-9);
        assert_eq!(s.visibility[0].1.ap, 1.0);
        // Against v_in (all visible) the score 0 of keypoint 6 is a miss.
        assert!((s.visibility[2].1.recall_at_0_5 - 7.0 / 8.0).abs() < 1e-12);
    }
}
