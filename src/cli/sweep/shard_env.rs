//! Which runs a shard holds (`--shard K/N`), and `--shard auto`: K and N from the
//! environment a cluster engine gives a job, a Slurm job array (`SLURM_ARRAY_TASK_*`) or a
//! Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` and the manifest's [`K8S_SHARD_COUNT_VAR`]),
//! docs/cluster.md.

use anyhow::bail;
use serde::{Deserialize, Serialize};

/// What `--shard` asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `--shard K/N`.
    Explicit(Shard),
    /// `--shard auto`: from the cluster engine's environment.
    Auto,
}

/// Shard `number` of `count`: the runs whose index is `number − 1` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based, as in `--shard K/N`.
    pub(super) number: usize,
    pub(super) count: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    pub(super) const WHOLE: Shard = Shard {
        number: 1,
        count: 1,
    };

    pub(super) fn new(number: usize, count: usize) -> Result<Shard, String> {
        if count == 0 {
            return Err(format!("{number}/{count}: N must be at least 1"));
        }
        if number == 0 || number > count {
            return Err(format!(
                "{number}/{count}: K counts from 1 to N (the first of 4 shards is 1/4)"
            ));
        }
        Ok(Shard { number, count })
    }

    pub(super) fn holds(&self, index: usize) -> bool {
        index % self.count == self.number - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.number, self.count)
    }
}

pub(super) fn parse_shard_arg(text: &str) -> Result<ShardArg, String> {
    if text == "auto" {
        return Ok(ShardArg::Auto);
    }
    let parse = |part: &str| part.trim().parse::<usize>().ok();
    match text.split_once('/').map(|(k, n)| (parse(k), parse(n))) {
        Some((Some(k), Some(n))) => Shard::new(k, n).map(ShardArg::Explicit),
        _ => Err(format!(
            "{text:?}: expected K/N with whole numbers 1 ≤ K ≤ N (e.g. 2/4), or auto"
        )),
    }
}

/// Environment variable of a Kubernetes Indexed Job that carries the completion count: the
/// control plane sets only the index (`JOB_COMPLETION_INDEX`), so the manifest must pass
/// `spec.completions` itself (deploy/k8s/sweep-job.yaml, docs/cluster.md).
pub const K8S_SHARD_COUNT_VAR: &str = "PEGHOLE_SHARD_COUNT";

/// `--shard auto`: K and N from a Slurm job array or a Kubernetes Indexed Job, read through
/// `var` (the process environment in use, a map in the tests). The error names the variable
/// that is missing or wrong. Returns the shard and where it came from, for the report.
pub(super) fn shard_from_env(
    var: &dyn Fn(&str) -> Option<String>,
) -> anyhow::Result<(Shard, String)> {
    let number = |name: &str| -> anyhow::Result<usize> {
        let Some(value) = var(name) else {
            bail!("--shard auto: {name} is not set");
        };
        value.trim().parse::<usize>().map_err(|_| {
            anyhow::anyhow!("--shard auto: {name}={value:?} is not a whole number >= 0")
        })
    };
    match (var("SLURM_ARRAY_TASK_ID"), var("JOB_COMPLETION_INDEX")) {
        (Some(_), Some(_)) => bail!(
            "--shard auto: both SLURM_ARRAY_TASK_ID (Slurm) and JOB_COMPLETION_INDEX \
             (Kubernetes) are set; pass --shard K/N"
        ),
        (None, None) => bail!(
            "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor \
             JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; pass --shard K/N"
        ),
        (Some(_), None) => {
            // An array `--array=MIN-MAX:STEP` numbers its tasks MIN, MIN+STEP, …, MAX; the
            // shard is the task's position in that progression. A list such as `1,3,7` is no
            // progression, and its count gives it away (docs/cluster.md).
            let id = number("SLURM_ARRAY_TASK_ID")?;
            let min = number("SLURM_ARRAY_TASK_MIN")?;
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            let step = number("SLURM_ARRAY_TASK_STEP")?;
            let count = number("SLURM_ARRAY_TASK_COUNT")?;
            if step == 0 {
                bail!("--shard auto: SLURM_ARRAY_TASK_STEP=0 is not a step");
            }
            if min > max {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_MIN={min} is above SLURM_ARRAY_TASK_MAX={max}"
                );
            }
            if id < min || id > max || (id - min) % step != 0 {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is not one of the tasks \
                     {min}..={max} in steps of {step} (SLURM_ARRAY_TASK_MIN/MAX/STEP)"
                );
            }
            let in_range = (max - min) / step + 1;
            if count != in_range {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_COUNT={count}, but {min}..={max} in steps of \
                     {step} holds {in_range} tasks: the array is not one evenly stepped range \
                     (e.g. --array=1,3,7); submit --array=A-B[:S] or pass --shard K/N"
                );
            }
            let shard = Shard::new((id - min) / step + 1, count)
                .map_err(|e| anyhow::anyhow!("--shard auto from Slurm: {e}"))?;
            Ok((
                shard,
                format!("Slurm array task {id} of {min}..={max} step {step}"),
            ))
        }
        (None, Some(_)) => {
            let index = number("JOB_COMPLETION_INDEX")?;
            if var(K8S_SHARD_COUNT_VAR).is_none() {
                bail!(
                    "--shard auto: JOB_COMPLETION_INDEX is set but {K8S_SHARD_COUNT_VAR} is not: \
                     Kubernetes does not tell a pod its Job's completion count; set \
                     {K8S_SHARD_COUNT_VAR} to spec.completions in the Job's manifest \
                     (deploy/k8s/sweep-job.yaml)"
                );
            }
            let count = number(K8S_SHARD_COUNT_VAR)?;
            if count == 0 || index >= count {
                bail!(
                    "--shard auto: JOB_COMPLETION_INDEX={index} is not below \
                     {K8S_SHARD_COUNT_VAR}={count} (the index counts from 0 to \
                     spec.completions − 1)"
                );
            }
            let shard = Shard::new(index + 1, count)
                .map_err(|e| anyhow::anyhow!("--shard auto from Kubernetes: {e}"))?;
            Ok((shard, format!("Kubernetes completion index {index}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn from(vars: &[(&str, &str)]) -> anyhow::Result<Shard> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        shard_from_env(&|name| map.get(name).cloned()).map(|(shard, _)| shard)
    }

    fn slurm(id: &str, count: &str, min: &str, max: &str, step: &str) -> anyhow::Result<Shard> {
        from(&[
            ("SLURM_ARRAY_TASK_ID", id),
            ("SLURM_ARRAY_TASK_COUNT", count),
            ("SLURM_ARRAY_TASK_MIN", min),
            ("SLURM_ARRAY_TASK_MAX", max),
            ("SLURM_ARRAY_TASK_STEP", step),
        ])
    }

    #[test]
    fn slurm_tasks_are_numbered_by_their_place_in_the_range() {
        // --array=0-3
        for id in 0..4 {
            let s = slurm(&id.to_string(), "4", "0", "3", "1").expect("shard");
            assert_eq!((s.number, s.count), (id + 1, 4));
        }
        // --array=5-8: an array that does not start at 0.
        assert_eq!(slurm("5", "4", "5", "8", "1").expect("shard").number, 1);
        assert_eq!(slurm("8", "4", "5", "8", "1").expect("shard").number, 4);
        // --array=1-7:2 → 1, 3, 5, 7.
        assert_eq!(slurm("5", "4", "1", "7", "2").expect("shard").number, 3);
        // --array=0-15:4 → 0, 4, 8, 12 (MAX is the highest task, 12).
        assert_eq!(slurm("12", "4", "0", "12", "4").expect("shard").number, 4);
        // A one-task array.
        let s = slurm("9", "1", "9", "9", "1").expect("shard");
        assert_eq!((s.number, s.count), (1, 1));
    }

    #[test]
    fn slurm_arrays_that_are_no_even_range_are_refused() {
        // --array=1,3,7 (COUNT 3; what Slurm puts in STEP for a list is not relied on).
        for step in ["1", "2"] {
            let e = slurm("3", "3", "1", "7", step).expect_err("a list");
            assert!(e.to_string().contains("SLURM_ARRAY_TASK_COUNT=3"), "{e}");
        }
        let e = slurm("4", "4", "1", "7", "2").expect_err("off the progression");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID=4"), "{e}");
        let e = slurm("1", "4", "1", "7", "0").expect_err("no step");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_STEP=0"), "{e}");
        let e = slurm("1", "4", "8", "7", "1").expect_err("min above max");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_MIN=8"), "{e}");
        let e = slurm("1", "-4", "0", "3", "1").expect_err("negative");
        assert!(
            e.to_string().contains("SLURM_ARRAY_TASK_COUNT=\"-4\""),
            "{e}"
        );
    }

    #[test]
    fn kubernetes_index_counts_from_zero_against_the_passed_count() {
        let s = from(&[("JOB_COMPLETION_INDEX", "3"), (K8S_SHARD_COUNT_VAR, "4")]).expect("shard");
        assert_eq!((s.number, s.count), (4, 4));
        let e = from(&[("JOB_COMPLETION_INDEX", "0"), (K8S_SHARD_COUNT_VAR, "0")])
            .expect_err("no completions");
        assert!(e.to_string().contains("PEGHOLE_SHARD_COUNT=0"), "{e}");
    }

    #[test]
    fn shards_partition_the_indices() {
        let shards: Vec<Shard> = (1..=3).map(|k| Shard::new(k, 3).expect("shard")).collect();
        for index in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.holds(index)).count(), 1);
            assert!(shards[index % 3].holds(index));
        }
        assert!(Shard::WHOLE.holds(17));
    }
}
