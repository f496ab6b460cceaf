//! The cache soak tool: a real pipeline (`graphs/mass-offline.ron` on a small synthetic scene with
//! a small CPU NeRF, run by the shipped `n2p`) under SIGKILL at random moments, several processes
//! at once, a full disk and damaged cache files, with a figure printed for each.
//!
//!   cargo run -p n2p-tests --bin soak -- [--trials N] [--only kill|concurrent|disk|damage] [--n2p PATH]
//!
//! CI runs a short version (`--trials 3`); the closing note of issue 15 reports `--trials 100`.
//! Each check exits non-zero on a failure, with what it found.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

type Fail = Box<dyn std::error::Error>;

const BASE_STEPS: u64 = 60;

struct Setup {
    n2p: PathBuf,
    graph: PathBuf,
    work: PathBuf,
    args: Vec<String>,
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A small deterministic pseudo-random sequence (no dependency; the seed is printed).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

impl Setup {
    fn command(&self, cache: &Path) -> Command {
        self.command_with(cache, BASE_STEPS)
    }

    /// With another NeRF step count: new keys from the NeRF down, so the run does real work.
    fn command_with(&self, cache: &Path, steps: u64) -> Command {
        let mut c = Command::new(&self.n2p);
        c.args(["--cache", &cache.display().to_string(), "graph", "run"]).arg(&self.graph).args(&self.args);
        c.args(["--set", &format!("steps={steps}"), "--json"]).stdin(Stdio::null());
        c
    }

    /// Runs to completion; the output digests, by output name.
    fn run(&self, cache: &Path) -> Result<(BTreeMap<String, serde_json::Value>, Vec<serde_json::Value>), Fail> {
        let o = self.command(cache).stderr(Stdio::piped()).output()?;
        let events = parse_events(&String::from_utf8_lossy(&o.stdout));
        if !o.status.success() {
            return Err(format!("run failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr)).into());
        }
        let outputs = events
            .iter()
            .find(|e| e["event"] == "run_finished")
            .and_then(|e| e["summary"]["outputs"].as_object().cloned())
            .ok_or("no run_finished event")?;
        Ok((outputs.into_iter().collect(), events))
    }
}

fn parse_events(stdout: &str) -> Vec<serde_json::Value> {
    stdout.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() { walk(&p, out) } else { out.push(p) }
    }
}

/// Every blob hashes to its name and every action record parses and names only present blobs.
/// Returns (blobs, actions).
fn audit(cache: &Path) -> Result<(usize, usize), Fail> {
    let mut blobs = Vec::new();
    walk(&cache.join("blobs"), &mut blobs);
    for b in &blobs {
        let bytes = std::fs::read(b)?;
        let name = b.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if blake3::hash(&bytes).to_hex().as_str() != name {
            return Err(format!("corrupt blob {}", b.display()).into());
        }
    }
    let present: BTreeSet<String> = blobs.iter().filter_map(|b| b.file_name()?.to_str().map(String::from)).collect();
    let mut actions = Vec::new();
    walk(&cache.join("actions"), &mut actions);
    for a in &actions {
        let key: n2p_engine::Digest = a
            .file_stem()
            .and_then(|n| n.to_str())
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| format!("an action record not named by its key: {}", a.display()))?;
        let rec = n2p_engine::store::ActionRecord::decode(&std::fs::read(a)?, &key)
            .map_err(|e| format!("unreadable action {}: {e}", a.display()))?;
        for o in rec.outputs.values() {
            let d = o.digest.hex();
            if !present.contains(&d) {
                return Err(format!("action {} names a missing blob {d}", a.display()).into());
            }
        }
    }
    Ok((blobs.len(), actions.len()))
}

fn action_names(cache: &Path) -> BTreeSet<PathBuf> {
    let mut a = Vec::new();
    walk(&cache.join("actions"), &mut a);
    a.into_iter().collect()
}

fn kill_trials(s: &Setup, trials: usize, rng: &mut Rng) -> Result<(), Fail> {
    let clean = s.work.join("kill-clean");
    let t0 = Instant::now();
    let (expected, _) = s.run(&clean)?;
    let full = t0.elapsed();
    let cache = s.work.join("kill-cache");
    let mut lost = 0;
    let mut finished_before = BTreeSet::new();
    for t in 0..trials {
        // Each trial asks for another NeRF, so the kill lands in real work (training, depth,
        // fusion, the sinks), not in a run that is already cached.
        let steps = BASE_STEPS + 1 + t as u64;
        let mut child = s.command_with(&cache, steps).stdout(Stdio::null()).stderr(Stdio::null()).spawn()?;
        let wait = Duration::from_millis(rng.below(full.as_millis() as u64 + 1));
        std::thread::sleep(wait);
        let _ = child.kill();
        let _ = child.wait();
        audit(&cache).map_err(|e| format!("trial {t} (SIGKILL after {wait:?}): {e}"))?;
        let now = action_names(&cache);
        lost += finished_before.difference(&now).count();
        finished_before = now;
    }
    let (outputs, _) = s.run(&cache)?;
    let (blobs, actions) = audit(&cache)?;
    let same = outputs == expected;
    println!(
        "kill: {trials} SIGKILLs at random moments of {trials} runs of about {:.1} s (each with new NeRF settings) on one cache, then a clean finish: 0 corrupt entries ({blobs} blobs, {actions} actions audited), {lost} finished artifacts lost, final outputs {} a clean cache's",
        full.as_secs_f64(),
        if same { "identical to" } else { "DIFFERENT from" }
    );
    if lost > 0 || !same {
        return Err("the kill soak failed".into());
    }
    Ok(())
}

fn concurrent_trials(s: &Setup, trials: usize, procs: usize) -> Result<(), Fail> {
    let mut duplicated = 0;
    for t in 0..trials {
        let cache = s.work.join(format!("concurrent-{procs}-{t}"));
        let children: Vec<_> =
            (0..procs).map(|_| s.command(&cache).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()).collect::<Result<_, _>>()?;
        let mut computed: BTreeMap<String, usize> = BTreeMap::new();
        let mut outputs = Vec::new();
        for c in children {
            let o = c.wait_with_output()?;
            if !o.status.success() {
                return Err(format!("trial {t}: a process failed: {}", String::from_utf8_lossy(&o.stderr)).into());
            }
            let events = parse_events(&String::from_utf8_lossy(&o.stdout));
            for e in events.iter().filter(|e| e["event"] == "node_finished") {
                *computed.entry(e["node"].as_str().unwrap_or_default().to_string()).or_default() += 1;
            }
            outputs.push(events.iter().find(|e| e["event"] == "run_finished").map(|e| e["summary"]["outputs"].clone()));
        }
        audit(&cache).map_err(|e| format!("trial {t}: {e}"))?;
        if outputs.windows(2).any(|w| w[0] != w[1]) {
            return Err(format!("trial {t}: the processes disagree about the outputs").into());
        }
        // Volatile readers and sinks run in every process; every other node at most once. Nodes
        // inlined from a used graph are named by path (`photos/nerf/load`): their last segment.
        let name = |n: &str| n.rsplit('/').next().unwrap_or(n).to_string();
        duplicated +=
            computed.iter().filter(|(n, c)| **c > 1 && !matches!(name(n).as_str(), "load" | "encoder" | "report" | "export")).count();
    }
    println!(
        "concurrent: {procs} processes on one cache, {trials} trials: 0 corrupt entries, {duplicated} pure or recorded nodes computed twice"
    );
    if duplicated > 0 {
        return Err("a cacheable node was computed twice".into());
    }
    Ok(())
}

fn disk_full(s: &Setup) -> Result<(), Fail> {
    let mount = s.work.join("small-disk");
    std::fs::create_dir_all(&mount)?;
    let ok = Command::new("mount").args(["-t", "tmpfs", "-o", "size=64m", "tmpfs"]).arg(&mount).status().is_ok_and(|st| st.success());
    if !ok {
        println!("disk: skipped (cannot mount a tmpfs here; needs root)");
        return Ok(());
    }
    let result = (|| -> Result<(), Fail> {
        let cache = mount.join("cache");
        // Leave about 2 MB: the scene and the first artifacts fit, the NeRF does not.
        let filler = mount.join("filler");
        let filler_bytes = 62 * 1024 * 1024;
        std::fs::write(&filler, vec![0u8; filler_bytes])?;
        let o = s.command(&cache).stdout(Stdio::piped()).stderr(Stdio::piped()).output()?;
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        let named = text.contains(&cache.display().to_string()) && text.to_lowercase().contains("no space");
        audit(&cache)?;
        std::fs::remove_file(&filler)?;
        s.run(&cache)?;
        audit(&cache)?;
        println!(
            "disk: a full disk gave exit {:?} {} the cache and the cause; nothing partial was visible; the next run with space finished",
            o.status.code(),
            if named { "with an error naming" } else { "WITHOUT naming" }
        );
        if o.status.success() || !named {
            return Err("the disk-full run did not fail clearly".into());
        }
        Ok(())
    })();
    let _ = Command::new("umount").arg(&mount).status();
    result
}

fn damage(s: &Setup, trials: usize, rng: &mut Rng) -> Result<(), Fail> {
    let clean = s.work.join("damage-clean");
    let (expected, _) = s.run(&clean)?;
    let mut detected = 0;
    let mut total = 0;
    for t in 0..trials {
        let cache = s.work.join(format!("damage-{t}"));
        let _ = Command::new("cp").arg("-a").arg(&clean).arg(&cache).status()?;
        let mut files = Vec::new();
        walk(&cache.join("blobs"), &mut files);
        walk(&cache.join("actions"), &mut files);
        let victim = files[rng.below(files.len() as u64) as usize].clone();
        let mut bytes = std::fs::read(&victim)?;
        if rng.below(2) == 0 && !bytes.is_empty() {
            let i = rng.below(bytes.len() as u64) as usize;
            bytes[i] ^= 1 << rng.below(8);
        } else {
            bytes.truncate(rng.below(bytes.len() as u64) as usize);
        }
        std::fs::write(&victim, &bytes)?;
        total += 1;
        let o = Command::new(&s.n2p).args(["--cache", &cache.display().to_string(), "cache", "verify"]).output()?;
        let report = String::from_utf8_lossy(&o.stdout).to_string();
        let found = report.contains("recomputes what was removed");
        let (outputs, _) = s.run(&cache)?;
        audit(&cache)?;
        if !found || outputs != expected {
            return Err(format!(
                "damage to {} (trial {t}) was not {}: {report}",
                victim.display(),
                if found { "repaired" } else { "detected" }
            )
            .into());
        }
        detected += 1;
    }
    println!(
        "damage: {total} random bit flips and truncations in blobs and action records: {detected} detected and recomputed, final outputs identical"
    );
    Ok(())
}

fn main() -> Result<(), Fail> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let trials: usize = get("--trials").map_or(Ok(10), |t| t.parse())?;
    let only = get("--only");
    let n2p = get("--n2p").map(PathBuf::from).unwrap_or_else(|| {
        std::env::current_exe().ok().and_then(|e| e.parent().map(|p| p.join("n2p"))).unwrap_or_else(|| PathBuf::from("n2p"))
    });
    let seed = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(1, |d| d.as_nanos() as u64) | 1;
    let mut rng = Rng(seed);
    let work = tempfile::Builder::new().prefix("n2p-soak-").tempdir()?;
    let scene = work.path().join("scene");
    let st = Command::new(&n2p)
        .args(["scene", "synth"])
        .arg(repo().join("graphs/scenes/mug.ron"))
        .args(["--out", &scene.display().to_string(), "--views", "8", "--size", "48"])
        .stdout(Stdio::null())
        .status()?;
    if !st.success() {
        return Err("could not synthesise the scene".into());
    }
    let out = work.path().join("out");
    let args = [
        format!("scene={}", scene.display()),
        format!("report_dir={}", out.join("report").display()),
        format!("export_dir={}", out.join("export").display()),
        "rays=512".into(),
        "levels=8".into(),
        "log2_table=14".into(),
        "max_res=256".into(),
        "hidden=16".into(),
        "dense_rays=6000".into(),
    ]
    .iter()
    .flat_map(|a| ["--set".to_string(), a.clone()])
    .collect();
    let s = Setup { n2p, graph: repo().join("graphs/mass-offline.ron"), work: work.path().to_path_buf(), args };
    println!("soak: {trials} trials, seed {seed}, binary {}", s.n2p.display());
    let want = |name: &str| only.as_deref().is_none_or(|o| o == name);
    if want("kill") {
        kill_trials(&s, trials, &mut rng)?;
    }
    if want("concurrent") {
        concurrent_trials(&s, trials, 2)?;
        concurrent_trials(&s, trials, 4)?;
    }
    if want("disk") {
        disk_full(&s)?;
    }
    if want("damage") {
        damage(&s, trials, &mut rng)?;
    }
    Ok(())
}
