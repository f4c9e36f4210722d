//! Which estimates count for which ground-truth instances, as bop_toolkit decides it: the targets of
//! an image (its `inst_count` most visible instances of each target object, `eval_calc_scores.py`
//! with `visib_gt_min = -1`), the greedy one-to-one matching by decreasing score with a strict
//! threshold (`pose_matching.match_poses`), and the recall of the localisation task
//! (`score.calc_localization_scores`).

use std::collections::BTreeMap;

/// One estimate of an object in an image: its score, and its error against each ground-truth
/// instance of the same object (`(instance index in the image, error)`, in instance order).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredEstimate {
    pub score: f64,
    pub errors: Vec<(usize, f64)>,
}

/// The instances of an image that are targets: for each object of `inst_count`, its `inst_count`
/// most visible instances (by `visib_fract`, the lower instance index first on ties, as Python's
/// stable sort). `instances` holds `(obj_id, visib_fract)` per instance.
pub fn valid_instances(instances: &[(u32, f64)], inst_count: &BTreeMap<u32, usize>) -> Vec<bool> {
    let mut order: Vec<usize> = (0..instances.len()).collect();
    order.sort_by(|&a, &b| instances[b].1.total_cmp(&instances[a].1));
    let mut left = inst_count.clone();
    let mut valid = vec![false; instances.len()];
    for i in order {
        if let Some(n) = left.get_mut(&instances[i].0) {
            if *n > 0 {
                valid[i] = true;
                *n -= 1;
            }
        }
    }
    valid
}

/// The targets of an image when the dataset has no `test_targets_bop19.json`: every object's
/// instances with `visib_fract` at least `min_visib_fract` (0.1 for BOP19), counted per object.
pub fn default_inst_count(instances: &[(u32, f64)], min_visib_fract: f64) -> BTreeMap<u32, usize> {
    let mut count = BTreeMap::new();
    for &(obj, v) in instances {
        if v >= min_visib_fract {
            *count.entry(obj).or_insert(0) += 1;
        }
    }
    count
}

/// The estimates the evaluation takes of one object in one image: the `n` with the highest score
/// (bop_toolkit's `n_top = -1`, `n` the target's `inst_count`), in decreasing score, ties in input
/// order. Returns their indices into `scores`.
pub fn top_estimates(scores: &[f64], n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    order.truncate(n);
    order
}

/// Greedy matching of the estimates of one object in one image (bop_toolkit's `match_poses`): in
/// decreasing score (ties in input order), each estimate takes the unmatched valid instance with
/// the lowest error below `threshold` (strictly; the first such instance on equal errors). Returns,
/// per instance of the image (`valid.len()`), the index of the estimate matched to it.
pub fn match_greedy(
    estimates: &[ScoredEstimate],
    valid: &[bool],
    threshold: f64,
) -> Vec<Option<usize>> {
    let mut order: Vec<usize> = (0..estimates.len()).collect();
    order.sort_by(|&a, &b| estimates[b].score.total_cmp(&estimates[a].score));
    let mut matched: Vec<Option<usize>> = vec![None; valid.len()];
    for e in order {
        let mut best: Option<(usize, f64)> = None;
        for &(gt, error) in &estimates[e].errors {
            let bound = best.map_or(threshold, |b| b.1);
            if valid.get(gt) == Some(&true) && matched[gt].is_none() && error < bound {
                best = Some((gt, error));
            }
        }
        if let Some((gt, _)) = best {
            matched[gt] = Some(e);
        }
    }
    matched
}

/// A localisation recall: true positives (valid instances with a matched estimate) over targets
/// (valid instances), 0 with no targets (bop_toolkit's `calc_recall`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recall {
    pub targets: u64,
    pub true_positives: u64,
}

impl Recall {
    /// Adds an image's instances: `valid` and `matched` per instance.
    pub fn add(&mut self, valid: &[bool], matched: &[Option<usize>]) {
        for (v, m) in valid.iter().zip(matched) {
            if *v {
                self.targets += 1;
                self.true_positives += m.is_some() as u64;
            }
        }
    }

    pub fn value(&self) -> f64 {
        if self.targets == 0 {
            0.0
        } else {
            self.true_positives as f64 / self.targets as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(score: f64, errors: &[(usize, f64)]) -> ScoredEstimate {
        ScoredEstimate {
            score,
            errors: errors.to_vec(),
        }
    }

    /// The higher score chooses first, even when a lower-scored estimate fits the instance better;
    /// the threshold is strict; invalid and taken instances are skipped.
    #[test]
    fn greedy_matching_goes_by_score_and_strict_thresholds() {
        let ests = [
            est(0.5, &[(0, 0.01), (1, 0.3)]),
            est(0.9, &[(0, 0.05), (1, 0.2)]),
        ];
        // The 0.9 estimate takes instance 0 (0.05 < 0.2), the 0.5 estimate is left instance 1 at 0.3.
        assert_eq!(
            match_greedy(&ests, &[true, true], 0.35),
            vec![Some(1), Some(0)]
        );
        // At threshold 0.3 (strict), 0.3 does not count.
        assert_eq!(match_greedy(&ests, &[true, true], 0.3), vec![Some(1), None]);
        // Instance 0 not a target: the 0.9 estimate takes instance 1, the 0.5 one finds nothing.
        assert_eq!(
            match_greedy(&ests, &[false, true], 0.35),
            vec![None, Some(1)]
        );
    }

    /// Targets are the most visible instances of each object; with the default rule, those at
    /// least 10% visible.
    #[test]
    fn targets_are_the_most_visible_instances() {
        let inst = [(1, 0.05), (1, 0.8), (2, 0.3), (1, 0.8), (1, 0.5)];
        let counts = default_inst_count(&inst, 0.1);
        assert_eq!(counts, BTreeMap::from([(1, 3), (2, 1)]));
        assert_eq!(
            valid_instances(&inst, &counts),
            vec![false, true, true, true, true]
        );
        let two = BTreeMap::from([(1, 2)]);
        // Of the two 0.8 instances and the 0.5 one, the two 0.8 ones (in index order).
        assert_eq!(
            valid_instances(&inst, &two),
            vec![false, true, false, true, false]
        );
        assert_eq!(top_estimates(&[0.2, 0.9, 0.9, 0.1], 2), vec![1, 2]);
    }
}
