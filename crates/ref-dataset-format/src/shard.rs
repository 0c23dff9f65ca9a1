//! Shards: one of `N` parts of a heavy stage (render, extract, eval), so that `N` machines or
//! array tasks share the work and a merge puts it back together.
//!
//! Shard `I` of `N` takes the items whose position `k` (in the stage's own fixed order: pose
//! index, image list, query list) has `k % N == I`, so every item belongs to exactly one shard
//! whatever `N` is, and the shards of one run are balanced to within one item.
//!
//! On the command line a shard is `I/N`, or `auto`, read from the scheduler's environment:
//!
//! | scheduler | index | count |
//! |---|---|---|
//! | Slurm array job, `auto` | `SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN` | `SLURM_ARRAY_TASK_COUNT` |
//! | Slurm array job, `auto/N` | `SLURM_ARRAY_TASK_ID` | `N` |
//! | Kubernetes Indexed Job, `auto/N` | `JOB_COMPLETION_INDEX` | `N` (the Job's `completions`) |
//!
//! `auto` suits a whole array (`--array=0-3` or `1-4`). `auto/N` takes the task id as the
//! shard itself, so one failed shard can be rerun alone: `sbatch --array=1 ...` with
//! `--shard auto/4` is shard 1 of 4. Under `auto`, arrays with a step (`--array=0-6:2`) or a
//! list (`--array=1,5`) do not number their tasks contiguously and are refused with a message
//! saying so.

use std::fmt;

/// One of `count` shards, from 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// This shard, from 0.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Why a `--shard` value could not be resolved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--shard '{arg}': {problem}")]
pub struct ShardError {
    /// The value given.
    pub arg: String,
    /// What is wrong with it.
    pub problem: String,
}

impl Shard {
    /// Parses `I/N` (0 <= I < N).
    pub fn parse(s: &str) -> Option<Shard> {
        let (i, n) = s.split_once('/')?;
        let (index, count) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (count > 0 && index < count).then_some(Shard { index, count })
    }

    /// Whether the item at position `k` belongs to this shard.
    pub fn owns(&self, k: usize) -> bool {
        k as u64 % u64::from(self.count) == u64::from(self.index)
    }

    /// The part of file and lock names that tells this shard: `shard0of4`.
    pub fn tag(&self) -> String {
        format!("shard{}of{}", self.index, self.count)
    }

    /// Resolves a `--shard` value (`I/N`, `auto` or `auto/N`) with the process environment.
    pub fn resolve(arg: &str) -> Result<Shard, ShardError> {
        Shard::resolve_with(arg, |k| std::env::var(k).ok())
    }

    /// [`Shard::resolve`] with the environment given as a lookup (for tests).
    pub fn resolve_with(arg: &str, env: impl Fn(&str) -> Option<String>) -> Result<Shard, ShardError> {
        let fail = |problem: String| ShardError { arg: arg.to_owned(), problem };
        let trimmed = arg.trim();
        let stated = match trimmed.strip_prefix("auto") {
            None => {
                return Shard::parse(trimmed)
                    .ok_or_else(|| fail("expected I/N with 0 <= I < N, `auto` or `auto/N`".into()));
            }
            Some("") => None,
            Some(rest) => match rest.strip_prefix('/').and_then(|n| n.trim().parse::<u32>().ok()) {
                Some(n) if n > 0 => Some(n),
                _ => return Err(fail("expected `auto/N` with N >= 1".into())),
            },
        };
        let number = |key: &str| -> Result<Option<u32>, ShardError> {
            match env(key) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<u32>()
                    .map(Some)
                    .map_err(|_| fail(format!("{key}={v:?} is not a non-negative integer"))),
            }
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            if let Some(count) = stated {
                return Shard::parse(&format!("{id}/{count}")).ok_or_else(|| {
                    fail(format!(
                        "SLURM_ARRAY_TASK_ID {id} is not a shard of {count}: submit --array with ids 0 to {}",
                        count - 1
                    ))
                });
            }
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            let Some(count) = number("SLURM_ARRAY_TASK_COUNT")? else {
                return Err(fail("SLURM_ARRAY_TASK_COUNT is not set; give auto/N".into()));
            };
            if let Some(max) = max
                && max.checked_sub(min).and_then(|d| d.checked_add(1)) != Some(count)
            {
                return Err(fail(format!(
                    "the Slurm array {min}-{max} has {count} tasks: not numbered {min}..{min}+{count}-1 (a step or a \
                     list of indices); submit --array={min}-{} or use auto/N with ids 0..N-1",
                    u64::from(min) + u64::from(count) - 1
                )));
            }
            let index = id
                .checked_sub(min)
                .ok_or_else(|| fail(format!("SLURM_ARRAY_TASK_ID {id} is below its minimum {min}")))?;
            return Shard::parse(&format!("{index}/{count}")).ok_or_else(|| {
                fail(format!("SLURM_ARRAY_TASK_ID {id} (from {min}) is not below SLURM_ARRAY_TASK_COUNT {count}"))
            });
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let Some(count) = stated else {
                return Err(fail(
                    "JOB_COMPLETION_INDEX is set but Kubernetes does not give the count: use auto/N with the Job's \
                     completions"
                        .into(),
                ));
            };
            return Shard::parse(&format!("{index}/{count}"))
                .ok_or_else(|| fail(format!("JOB_COMPLETION_INDEX {index} is not below the stated count {count}")));
        }
        Err(fail(
            "not inside a Slurm array job (SLURM_ARRAY_TASK_ID) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX)"
                .into(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| (*v).to_owned())
    }

    #[test]
    fn explicit_shards_parse_and_own_every_item_once() {
        assert_eq!(Shard::resolve_with("1/4", env(&[])), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "0/0", "x", "1/", "-1/3", "auto/0", "auto4", "auto/x"] {
            assert!(Shard::resolve_with(bad, env(&[])).is_err(), "{bad}");
        }
        for n in 1..6u32 {
            for k in 0..40usize {
                let owners = (0..n).filter(|&i| Shard { index: i, count: n }.owns(k)).count();
                assert_eq!(owners, 1, "item {k} of {n} shards");
            }
        }
        assert_eq!(Shard { index: 2, count: 5 }.tag(), "shard2of5");
    }

    #[test]
    fn auto_reads_slurm_arrays_relative_to_their_first_index() {
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(Shard::resolve_with("auto", env(&slurm)), Ok(Shard { index: 2, count: 4 }));
        // auto/N: the task id is the shard, so one shard reruns alone (`sbatch --array=1`).
        assert_eq!(Shard::resolve_with("auto/5", env(&slurm)), Ok(Shard { index: 3, count: 5 }));
        let rerun = [
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
        ];
        assert_eq!(Shard::resolve_with("auto/4", env(&rerun)), Ok(Shard { index: 1, count: 4 }));
        let e = Shard::resolve_with("auto/3", env(&slurm)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("not a shard of 3"), "{e}");
        // A stepped array (0-6:2: tasks 0, 2, 4, 6) is refused rather than leaving holes.
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "6"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        let e = Shard::resolve_with("auto", env(&stepped)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("--array=0-3"), "{e}");
        let e = Shard::resolve_with("auto", env(&[])).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("not inside a Slurm array job"), "{e}");
    }

    #[test]
    fn auto_reads_kubernetes_indexed_jobs_with_a_stated_count() {
        let k8s = [("JOB_COMPLETION_INDEX", "5")];
        assert_eq!(Shard::resolve_with("auto/8", env(&k8s)), Ok(Shard { index: 5, count: 8 }));
        let e = Shard::resolve_with("auto", env(&k8s)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("auto/N"), "{e}");
        assert!(Shard::resolve_with("auto/5", env(&k8s)).is_err());
        assert!(Shard::resolve_with("auto/8", env(&[("JOB_COMPLETION_INDEX", "five")])).is_err());
    }
}
