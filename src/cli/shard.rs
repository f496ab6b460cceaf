//! `--shard I/N|auto`: which shard of a batch this process runs, from the flag or from the
//! array variables Slurm and Kubernetes set.

/// Shard index and count, or why they cannot be had.
pub(crate) fn parse_shard(value: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<(usize, usize), String> {
    if value == "auto" {
        return from_env(env);
    }
    let (i, n) = value.split_once('/').ok_or_else(|| format!("--shard {value}: write I/N (for example 0/4) or auto"))?;
    let i: usize = i.trim().parse().map_err(|_| format!("--shard {value}: `{i}` is not a shard index"))?;
    let n: usize = n.trim().parse().map_err(|_| format!("--shard {value}: `{n}` is not a shard count"))?;
    check(i, n, &format!("--shard {value}"))
}

fn check(i: usize, n: usize, what: &str) -> Result<(usize, usize), String> {
    if n == 0 {
        return Err(format!("{what}: the shard count must be at least 1"));
    }
    if i >= n {
        return Err(format!("{what}: shard index {i} is not below the count {n} (indices count from 0)"));
    }
    Ok((i, n))
}

fn number(env: &dyn Fn(&str) -> Option<String>, name: &str) -> Result<Option<i64>, String> {
    match env(name) {
        None => Ok(None),
        Some(v) => v.trim().parse().map(Some).map_err(|_| format!("--shard auto: {name}={v} is not a number")),
    }
}

/// Slurm: I = (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP, N =
/// SLURM_ARRAY_TASK_COUNT. Kubernetes (Indexed Job): I = JOB_COMPLETION_INDEX, N = N2P_SHARD_COUNT.
fn from_env(env: &dyn Fn(&str) -> Option<String>) -> Result<(usize, usize), String> {
    if let Some(id) = number(env, "SLURM_ARRAY_TASK_ID")? {
        let count = number(env, "SLURM_ARRAY_TASK_COUNT")?
            .ok_or("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not (is this an array job?)")?;
        let min = number(env, "SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = number(env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        if id < min || (id - min) % step != 0 {
            return Err(format!("--shard auto: SLURM_ARRAY_TASK_ID={id} is not on the array's range (min {min}, step {step})"));
        }
        return check(((id - min) / step) as usize, count.max(0) as usize, "--shard auto (Slurm)");
    }
    if let Some(index) = number(env, "JOB_COMPLETION_INDEX")? {
        let count = number(env, "N2P_SHARD_COUNT")?
            .ok_or("--shard auto: JOB_COMPLETION_INDEX is set but N2P_SHARD_COUNT is not: set it to the Job's `completions`")?;
        return check(index.max(0) as usize, count.max(0) as usize, "--shard auto (Kubernetes)");
    }
    Err("--shard auto: neither Slurm's SLURM_ARRAY_TASK_ID nor Kubernetes' JOB_COMPLETION_INDEX is set; pass --shard I/N".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_of(pairs: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |k| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn explicit_shards_parse_and_are_checked() {
        let none = env_of(&[]);
        assert_eq!(parse_shard("2/5", &none), Ok((2, 5)));
        assert!(parse_shard("5/5", &none).expect_err("out of range").contains("not below"));
        assert!(parse_shard("0/0", &none).is_err());
        assert!(parse_shard("two", &none).is_err());
        assert!(parse_shard("auto", &none).expect_err("no variables").contains("JOB_COMPLETION_INDEX"));
    }

    #[test]
    fn slurm_arrays_with_an_offset_and_a_step_map_to_indices_from_zero() {
        // --array=10-18:4 runs tasks 10, 14, 18.
        let env = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "14"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_STEP", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert_eq!(parse_shard("auto", &env), Ok((1, 3)));
        let off = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "13"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_STEP", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert!(parse_shard("auto", &off).is_err());
    }

    #[test]
    fn kubernetes_indexed_jobs_need_the_count() {
        let env = env_of(&[("JOB_COMPLETION_INDEX", "3"), ("N2P_SHARD_COUNT", "4")]);
        assert_eq!(parse_shard("auto", &env), Ok((3, 4)));
        let no_count = env_of(&[("JOB_COMPLETION_INDEX", "3")]);
        assert!(parse_shard("auto", &no_count).expect_err("no count").contains("N2P_SHARD_COUNT"));
    }
}
