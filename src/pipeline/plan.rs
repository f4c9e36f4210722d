//! The plan of a job (DESIGN section 10): a job is a list of shards, shard n holds images
//! `n * S .. min((n + 1) * S, images)` with `S = output.chunk_size`, and image g is view `g % views` of
//! scene `g / views`. Every random draw derives from `(seed, scene index)`, so any subset of shards can
//! be rendered by any process in any order and give the same bytes.

use std::ops::Range;

/// The shard structure of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Plan {
    pub images: u64,
    pub shard_size: u64,
    pub views_per_scene: u64,
}

/// A shard selection or worker index that does not fit the plan.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    #[error("--shards: '{part}' is not a shard index or a range like 5-9")]
    NotAShard { part: String },
    #[error("--shards: range '{part}' is descending")]
    Descending { part: String },
    #[error("--shards: shard {shard} does not exist; the job has {shards} shards (0-{})", shards.saturating_sub(1))]
    NoSuchShard { shard: u64, shards: u64 },
    /// A shard index given to the library (not through `--shards`).
    #[error("shard {shard} does not exist; the job has {shards} shards")]
    ShardOutOfRange { shard: u64, shards: u64 },
    #[error("--workers: must be at least 1")]
    NoWorkers,
    #[error("worker index {index} is out of range for {count} workers (0-{})", count - 1)]
    WorkerOutOfRange { index: u64, count: u64 },
    #[error("{name}: '{value}' is not a non-negative integer")]
    NotAnIndex { name: &'static str, value: String },
    #[error("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}")]
    BelowArrayMin { id: u64, min: u64 },
}

impl Plan {
    pub fn new(images: u64, shard_size: u64, views_per_scene: u64) -> Plan {
        Plan {
            images,
            shard_size: shard_size.max(1),
            views_per_scene: views_per_scene.max(1),
        }
    }

    /// The plan of a job spec.
    pub fn for_spec(spec: &crate::pipeline::spec::JobSpec) -> Plan {
        Plan::new(
            spec.counts.images,
            spec.output.chunk_size as u64,
            spec.counts.views_per_scene as u64,
        )
    }

    /// The number of shards.
    pub fn shards(&self) -> u64 {
        self.images.div_ceil(self.shard_size)
    }

    /// The job-wide image indices of shard `n`.
    pub fn shard_images(&self, n: u64) -> Range<u64> {
        let start = (n * self.shard_size).min(self.images);
        start..((n + 1) * self.shard_size).min(self.images)
    }

    /// The scenes with at least one view in shard `n` (a scene may straddle two shards: both sample it).
    pub fn shard_scenes(&self, n: u64) -> Range<u64> {
        let r = self.shard_images(n);
        if r.is_empty() {
            return 0..0;
        }
        r.start / self.views_per_scene..(r.end - 1) / self.views_per_scene + 1
    }

    /// Parses `0,5-9` (ascending or not, duplicates allowed) into sorted, distinct shard indices.
    pub fn parse_shards(&self, text: &str) -> Result<Vec<u64>, PlanError> {
        let n = self.shards();
        let mut out = Vec::new();
        for part in text.split(',').map(str::trim) {
            let num = |s: &str| {
                s.trim().parse::<u64>().map_err(|_| PlanError::NotAShard {
                    part: part.to_string(),
                })
            };
            let (a, b) = match part.split_once('-') {
                Some((a, b)) => (num(a)?, num(b)?),
                None => {
                    let a = num(part)?;
                    (a, a)
                }
            };
            if a > b {
                return Err(PlanError::Descending {
                    part: part.to_string(),
                });
            }
            if b >= n {
                return Err(PlanError::NoSuchShard {
                    shard: b,
                    shards: n,
                });
            }
            out.extend(a..=b);
        }
        out.sort_unstable();
        out.dedup();
        Ok(out)
    }

    /// The shards of worker `index` of `count`: every `count`-th shard starting at `index`.
    pub fn worker_shards(&self, index: u64, count: u64) -> Result<Vec<u64>, PlanError> {
        if count == 0 {
            return Err(PlanError::NoWorkers);
        }
        if index >= count {
            return Err(PlanError::WorkerOutOfRange { index, count });
        }
        Ok((index..self.shards()).step_by(count as usize).collect())
    }
}

/// The worker index when `--worker` is not given: Kubernetes' `JOB_COMPLETION_INDEX` (0-based), else
/// Slurm's `SLURM_ARRAY_TASK_ID` minus `SLURM_ARRAY_TASK_MIN` (so `--array=1-4` also counts from 0).
/// `env` looks a variable up (the process environment in the binary, a map in tests).
pub fn worker_index_from_env(
    env: impl Fn(&str) -> Option<String>,
) -> Result<Option<u64>, PlanError> {
    let parse = |name: &'static str, v: String| {
        v.trim()
            .parse::<u64>()
            .map_err(|_| PlanError::NotAnIndex { name, value: v })
    };
    if let Some(v) = env("JOB_COMPLETION_INDEX") {
        return parse("JOB_COMPLETION_INDEX", v).map(Some);
    }
    if let Some(v) = env("SLURM_ARRAY_TASK_ID") {
        let id = parse("SLURM_ARRAY_TASK_ID", v)?;
        let min = match env("SLURM_ARRAY_TASK_MIN") {
            Some(m) => parse("SLURM_ARRAY_TASK_MIN", m)?,
            None => 0,
        };
        return id
            .checked_sub(min)
            .map(Some)
            .ok_or(PlanError::BelowArrayMin { id, min });
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn shards_cover_every_image_once_and_scenes_straddle_boundaries() {
        let p = Plan::new(23, 5, 3);
        assert_eq!(p.shards(), 5);
        let all: Vec<u64> = (0..p.shards()).flat_map(|n| p.shard_images(n)).collect();
        assert_eq!(all, (0..23).collect::<Vec<_>>());
        assert_eq!(p.shard_images(4), 20..23);
        // Shard 1 = images 5..10 = scenes 1 (images 3-5), 2 (6-8) and 3 (9-11).
        assert_eq!(p.shard_scenes(1), 1..4);
        for n in 0..p.shards() {
            for g in p.shard_images(n) {
                assert!(p.shard_scenes(n).contains(&(g / 3)));
            }
        }
    }

    #[test]
    fn shard_lists_and_worker_splits() {
        let p = Plan::new(100, 10, 1);
        assert_eq!(p.parse_shards("0,5-7, 5").unwrap(), vec![0, 5, 6, 7]);
        assert_eq!(
            p.parse_shards("3-12").unwrap_err().to_string(),
            "--shards: shard 12 does not exist; the job has 10 shards (0-9)"
        );
        assert!(p.parse_shards("a").is_err());
        assert!(p.parse_shards("5-3").is_err());
        let mut seen = Vec::new();
        for i in 0..3 {
            seen.extend(p.worker_shards(i, 3).unwrap());
        }
        seen.sort_unstable();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
        assert_eq!(p.worker_shards(1, 3).unwrap(), vec![1, 4, 7]);
        assert!(p.worker_shards(3, 3).is_err());
    }

    #[test]
    fn worker_index_comes_from_kubernetes_or_slurm() {
        let env = |pairs: &[(&str, &str)]| {
            let m: BTreeMap<String, String> = pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            move |k: &str| m.get(k).cloned()
        };
        assert_eq!(worker_index_from_env(env(&[])).unwrap(), None);
        assert_eq!(
            worker_index_from_env(env(&[("JOB_COMPLETION_INDEX", "4")])).unwrap(),
            Some(4)
        );
        assert_eq!(
            worker_index_from_env(env(&[
                ("SLURM_ARRAY_TASK_ID", "3"),
                ("SLURM_ARRAY_TASK_MIN", "1")
            ]))
            .unwrap(),
            Some(2)
        );
        assert!(worker_index_from_env(env(&[("JOB_COMPLETION_INDEX", "x")])).is_err());
    }
}
