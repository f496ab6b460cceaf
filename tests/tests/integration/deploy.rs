//! The batch examples users copy (deploy/slurm, deploy/k8s) run as written against the test
//! bucket: the Slurm scripts under bash with the array variables Slurm would set, the Kubernetes
//! Jobs' commands with `$(VAR)` expanded from their `env` and the completion index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use n2p_tests::harness::{Dir, Ran, TestCommand};
use n2p_tests::s3::S3Server;

use crate::{dir, repo, write_scenes};

const ITEMS: usize = 12;

fn batch_dir(name: &str) -> Dir {
    let d = dir(name);
    let names: Vec<String> = (0..ITEMS).map(|i| format!("obj{i}")).collect();
    write_scenes(&d, &names.iter().map(String::as_str).collect::<Vec<_>>());
    // The scripts call `n2p`: the binary under test, by that name, first on PATH.
    let bin = d.root.join("bin");
    std::fs::create_dir_all(&bin).expect("bin dir");
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_n2p-test"), bin.join("n2p")).expect("symlink");
    d
}

fn path_with(d: &Dir) -> String {
    format!("{}:{}", d.root.join("bin").display(), std::env::var("PATH").unwrap_or_default())
}

fn machine(s3: &S3Server, d: &Dir, cmd: TestCommand, name: &str, cache: &str) -> TestCommand {
    s3.apply(cmd).env("PATH", path_with(d)).env("N2P_CACHE", cache).env("N2P_LOCAL_CACHE", d.root.join("machines").join(name))
}

fn started_except_loaders(r: &Ran) -> Vec<String> {
    r.nodes_with("node_started").into_iter().filter(|n| !n.ends_with("/load")).collect()
}

/// Checks the shards together computed every item once, and the gather only the gathered node.
fn check_batch(shards: &[Ran], gather: &Ran) {
    let mut shouts: Vec<String> = shards.iter().flat_map(started_except_loaders).collect();
    shouts.sort();
    let mut expected: Vec<String> = (0..ITEMS).map(|i| format!("each/obj{i}/shout")).collect();
    expected.sort();
    assert_eq!(shouts, expected, "every item ran in exactly one shard");
    assert_eq!(started_except_loaders(gather), ["all"], "{}", gather.dump());
}

fn sbatch_array(script: &str) -> (i64, i64) {
    let line = script.lines().find_map(|l| l.strip_prefix("#SBATCH --array=")).expect("an #SBATCH --array line");
    let (min, max) = line.trim().split_once('-').expect("--array=MIN-MAX");
    (min.parse().expect("min"), max.parse().expect("max"))
}

#[test]
fn the_slurm_scripts_run_a_sharded_batch_and_its_gather() {
    let s3 = S3Server::start("n2p-slurm");
    let d = batch_dir("deploy-slurm");
    let scripts = repo().join("deploy/slurm");
    let array = std::fs::read_to_string(scripts.join("abo500.sbatch")).expect("abo500.sbatch");
    let (min, max) = sbatch_array(&array);
    let cache = s3.url("slurm");
    let mut shards = Vec::new();
    for task in min..=max {
        let cmd = d.cmd_with(Path::new("bash"), &[&scripts.join("abo500.sbatch").display().to_string(), "--json"]);
        let cmd = machine(&s3, &d, cmd, &format!("node{task}"), &cache)
            .env("N2P_GRAPH", "g.ron")
            .env("DATASET", "data")
            .env("SLURM_ARRAY_JOB_ID", "4242")
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_MIN", min.to_string())
            .env("SLURM_ARRAY_TASK_MAX", max.to_string())
            .env("SLURM_ARRAY_TASK_STEP", "1")
            .env("SLURM_ARRAY_TASK_COUNT", (max - min + 1).to_string());
        shards.push(cmd.ok());
    }
    let cmd = d.cmd_with(Path::new("bash"), &[&scripts.join("abo500-gather.sbatch").display().to_string(), "--json"]);
    let gather = machine(&s3, &d, cmd, "login", &cache).env("N2P_GRAPH", "g.ron").env("DATASET", "data").ok();
    check_batch(&shards, &gather);
}

/// The pieces of a Job manifest the test needs, read line by line (the files keep `command` on
/// one line as a JSON-style list, and `env` as name/value pairs).
struct Job {
    completions: Option<usize>,
    command: Vec<String>,
    env: BTreeMap<String, String>,
    exit_codes: Vec<i64>,
}

fn read_job(path: &PathBuf) -> Job {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut job = Job { completions: None, command: Vec::new(), env: BTreeMap::new(), exit_codes: Vec::new() };
    let mut name = None;
    for line in text.lines().map(str::trim) {
        if let Some(v) = line.strip_prefix("completions:") {
            job.completions = Some(v.trim().parse().expect("completions"));
        } else if let Some(v) = line.strip_prefix("command:") {
            job.command = serde_json::from_str(v.trim()).expect("command as a JSON list");
        } else if let Some(v) = line.strip_prefix("- name:") {
            name = Some(v.trim().to_string());
        } else if let (Some(v), Some(n)) = (line.strip_prefix("value:"), name.take()) {
            job.env.insert(n, v.trim().trim_matches('"').to_string());
        } else if let Some(v) = line.strip_prefix("values:") {
            job.exit_codes = serde_json::from_str(v.trim()).expect("exit codes as a list");
        }
    }
    job
}

/// `$(VAR)` expanded as Kubernetes does, from the container's env.
fn expand(arg: &str, env: &BTreeMap<String, String>) -> String {
    let mut out = arg.to_string();
    for (k, v) in env {
        out = out.replace(&format!("$({k})"), v);
    }
    out
}

fn run_job(s3: &S3Server, d: &Dir, job: &Job, machine_name: &str, index: Option<usize>) -> Ran {
    let mut env = job.env.clone();
    env.insert("N2P_GRAPH".into(), "g.ron".into());
    env.insert("DATASET".into(), "data".into());
    env.insert("N2P_CACHE".into(), s3.url("k8s"));
    assert_eq!(job.command.first().map(String::as_str), Some("n2p"), "the container runs n2p");
    let args: Vec<String> = job.command[1..].iter().map(|a| expand(a, &env)).chain(["--json".to_string()]).collect();
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut cmd = machine(s3, d, d.cmd(&refs), machine_name, &env["N2P_CACHE"]);
    for (k, v) in &env {
        cmd = cmd.env(k, v);
    }
    if let Some(i) = index {
        cmd = cmd.env("JOB_COMPLETION_INDEX", i.to_string());
    }
    cmd.ok()
}

#[test]
fn the_kubernetes_jobs_run_a_sharded_batch_and_its_gather() {
    let s3 = S3Server::start("n2p-k8s");
    let d = batch_dir("deploy-k8s");
    let shards_job = read_job(&repo().join("deploy/k8s/abo500-job.yaml"));
    let gather_job = read_job(&repo().join("deploy/k8s/abo500-gather.yaml"));
    let completions = shards_job.completions.expect("completions");
    assert_eq!(shards_job.env.get("N2P_SHARD_COUNT"), Some(&completions.to_string()), "N2P_SHARD_COUNT must equal completions");
    for job in [&shards_job, &gather_job] {
        assert_eq!(job.exit_codes, [0, 4], "only n2p's retryable exit code (4) is retried");
    }
    let shards: Vec<Ran> = (0..completions).map(|i| run_job(&s3, &d, &shards_job, &format!("pod{i}"), Some(i))).collect();
    let gather = run_job(&s3, &d, &gather_job, "gather-pod", None);
    check_batch(&shards, &gather);
}
