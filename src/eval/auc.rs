//! The AUC of ADD-S and ADD(-S) as YCB-V papers report it: PoseCNN's rule (Xiang et al., RSS 2018,
//! its YCB toolbox), which DenseFusion, PVN3D and FFB6D reuse.

/// The AUC of `errors` up to `max` (same unit) by PoseCNN's rule, a fraction in [0, 1]: errors above
/// `max` (and NaN) count as failures; the accuracy (the share of the `n` errors at most a threshold)
/// is taken at the sorted errors `e_1 <= … <= e_K` that count and integrated with VOC's
/// average-precision rule (PoseCNN's `VOCap`), which gives each interval `(e_{k-1}, e_k]` the
/// accuracy `k / n` reached at its right end and `(e_K, max]` the accuracy `K / n`, then divides by
/// `max`. The right ends make it exceed the area under the accuracy curve by exactly
/// `e_K / (n max)`: nothing for BOP-sized test sets, but a single error of 5 cm scores 1.0. 0 for
/// no errors.
///
/// PoseCNN's Python copy (`cal_auc` in DenseFusion and later repositories) accumulates the accuracies
/// in float32; this is the same rule in f64, so the two differ by about 1e-7.
pub fn accuracy_auc(errors: &[f64], max: f64) -> f64 {
    let n = errors.len();
    let mut kept: Vec<f64> = errors.iter().copied().filter(|e| *e <= max).collect();
    if n == 0 || kept.is_empty() || max <= 0.0 {
        return 0.0;
    }
    kept.sort_by(f64::total_cmp);
    let mut area = 0.0;
    let mut previous = 0.0;
    for (k, &e) in kept.iter().enumerate() {
        // The step from the previous threshold to this one is at the accuracy reached here; ties
        // add no width.
        area += (e - previous) * (k + 1) as f64 / n as f64;
        previous = e;
    }
    area += (max - previous) * kept.len() as f64 / n as f64;
    area / max
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the accuracy curve integrated by brute force (the share of errors below each finely
    /// sampled threshold), plus the right-end rule's excess, `e_K / (n max)`.
    #[test]
    fn equals_the_integral_of_the_accuracy_curve_plus_the_right_end_excess() {
        let errors = [0.004, 0.02, 0.02, 0.05, 0.099, 0.2, f64::NAN, 0.0];
        let max = 0.1;
        let steps = 1_000_000;
        let mut brute = 0.0;
        for i in 0..steps {
            let t = (i as f64 + 0.5) / steps as f64 * max;
            let below = errors.iter().filter(|e| **e < t).count();
            brute += below as f64 / errors.len() as f64 / steps as f64;
        }
        let excess = 0.099 / (errors.len() as f64 * max);
        let auc = accuracy_auc(&errors, max);
        assert!(
            (auc - brute - excess).abs() < 1e-5,
            "{auc} vs {brute} + {excess}"
        );
    }

    /// PoseCNN's `VOCap` on one error of 5 cm: `mrec = [0, 0.05, 0.1]`, `mpre = [0, 1, 1]`, so
    /// `(0.05 · 1 + 0.05 · 1) · 10 = 1`.
    #[test]
    fn one_error_under_the_limit_scores_one_as_in_posecnn() {
        assert_eq!(accuracy_auc(&[0.05], 0.1), 1.0);
    }

    #[test]
    fn all_perfect_is_one_and_all_failed_is_zero() {
        assert_eq!(accuracy_auc(&[0.0; 5], 0.1), 1.0);
        assert_eq!(accuracy_auc(&[0.5; 5], 0.1), 0.0);
        assert_eq!(accuracy_auc(&[], 0.1), 0.0);
    }
}
