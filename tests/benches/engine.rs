//! Engine benchmarks that print figures (run with `cargo bench -p n2p-tests`):
//! - the no-change re-run of a 50-node graph, as the wall time of the whole `n2p graph run` process;
//! - scheduler overhead per node (1000 trivial nodes, in process);
//! - hashing throughput of large artifacts against this machine's memory bandwidth;
//! - cache hit latency (action lookup + blob presence, and a verified 1 MiB blob read).

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use n2p_engine::diag::SourceFile;
use n2p_engine::events::NoEvents;
use n2p_engine::exec::{ExecOptions, execute};
use n2p_engine::key::KeyComponents;
use n2p_engine::store::{ActionRecord, LocalStore, LockMode, OutputRecord, SharedStore};
use n2p_engine::{ArtifactType, Determinism, Digest, NodeSchema};

fn chain_graph(n: usize, width: usize) -> String {
    // `width` independent chains of text -> slow(0 ms) -> slow(0 ms) ..., every key distinct.
    let mut nodes = String::new();
    let per = n / width;
    for c in 0..width {
        nodes.push_str(&format!("Node(id: \"c{c}_0\", kind: \"text\", params: {{ \"text\": \"chain {c}\" }}),\n"));
        for k in 1..per {
            nodes.push_str(&format!(
                "Node(id: \"c{c}_{k}\", kind: \"slow\", params: {{ \"millis\": 0, \"text\": \"{c}/{k}\" }}, inputs: {{ \"text\": \"c{c}_{}.text\" }}),\n",
                k - 1
            ));
        }
    }
    format!("Graph(name: \"bench{n}\", nodes: [\n{nodes}], outputs: {{ \"last\": \"c0_{}.text\" }})\n", per - 1)
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn bench_rerun_process(bin: &Path, dir: &Path) {
    let graph = dir.join("g50.ron");
    std::fs::write(&graph, chain_graph(50, 5)).expect("write graph");
    let cache = dir.join("cache-proc");
    let run = || {
        let t = Instant::now();
        let out = Command::new(bin).args(["graph", "run"]).arg(&graph).env("N2P_CACHE", &cache).output().expect("run n2p-test");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (t.elapsed(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (first, _) = run();
    let mut times = Vec::new();
    for _ in 0..20 {
        let (t, err) = run();
        assert!(err.contains("nothing to do"), "re-run was not fully cached: {err}");
        times.push(t);
    }
    println!(
        "no-change re-run, 50-node graph, whole process: median {:.1} ms, min {:.1} ms (first run {:.1} ms; target < 100 ms)",
        median(times.clone()).as_secs_f64() * 1e3,
        times.iter().min().copied().unwrap_or_default().as_secs_f64() * 1e3,
        first.as_secs_f64() * 1e3
    );
}

fn bench_scheduler(dir: &Path) {
    let registry = n2p_tests::kinds::registry().expect("registry");
    let n = 1000;
    let text = chain_graph(n, 10);
    let source = SourceFile::new("g1000.ron", text);
    let mut planner = n2p_engine::plan::Planner::new(
        std::sync::Arc::new(registry.clone()),
        source,
        n2p_engine::graph::PathDirs { graph: dir.to_path_buf(), cwd: dir.to_path_buf() },
        Vec::new(),
        Vec::new(),
    );
    let t = Instant::now();
    let graph = planner.resolved().expect("resolves");
    let resolve_time = t.elapsed();
    let cancel = AtomicBool::new(false);
    for jobs in [1, 2] {
        let store = LocalStore::open(dir.join(format!("cache-sched-{jobs}")), LockMode::Shared).expect("store");
        let opts = ExecOptions { jobs, ..ExecOptions::default() };
        let t = Instant::now();
        let (s, rec) = execute(&registry, &store, &graph, None, &opts, &cancel, &NoEvents).expect("run");
        let cold = t.elapsed();
        assert_eq!(s.ran, n);
        let t = Instant::now();
        let (s, _) = execute(&registry, &store, &graph, Some(&rec), &opts, &cancel, &NoEvents).expect("rerun");
        let warm = t.elapsed();
        assert_eq!(s.cached, n);
        println!(
            "scheduler, {n} trivial nodes, --jobs {jobs}: {:.3} ms/node executed and stored (cold), {:.3} ms/node cached (warm) (target < 1 ms)",
            cold.as_secs_f64() * 1e3 / n as f64,
            warm.as_secs_f64() * 1e3 / n as f64
        );
    }
    println!("parse + resolve of the {n}-node graph: {:.1} ms", resolve_time.as_secs_f64() * 1e3);
}

fn bench_hashing() {
    let size = 256 << 20;
    let buf: Vec<u8> = (0..size).map(|i| (i as u32).wrapping_mul(2654435761) as u8).collect();
    let mut dst = vec![0u8; size];
    // Memory bandwidth: a large copy reads and writes every byte once.
    let mut copies = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        dst.copy_from_slice(black_box(&buf));
        black_box(&dst);
        copies.push(t.elapsed());
    }
    let copy = median(copies);
    let read_write_gbs = 2.0 * size as f64 / copy.as_secs_f64() / 1e9;
    let mut single = Vec::new();
    let mut multi = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        black_box(Digest::of(black_box(&buf)));
        single.push(t.elapsed());
        let t = Instant::now();
        black_box(Digest::of_large(black_box(&buf)));
        multi.push(t.elapsed());
    }
    let gbs = |d: Duration| size as f64 / d.as_secs_f64() / 1e9;
    println!(
        "hashing 256 MiB (BLAKE3): {:.2} GB/s one thread, {:.2} GB/s all cores; memory bandwidth (memcpy, read+write) {:.2} GB/s",
        gbs(median(single)),
        gbs(median(multi)),
        read_write_gbs
    );
}

fn bench_cache_hits(dir: &Path) {
    let store = LocalStore::open(dir.join("cache-hits"), LockMode::Shared).expect("store");
    let blob = vec![42u8; 1 << 20];
    let digest = store.put_blob(&blob).expect("put");
    let comps = KeyComponents::new(&NodeSchema::new("k", 1, ""), &BTreeMap::new(), BTreeMap::new());
    let rec = ActionRecord {
        key: comps.key(),
        components: comps,
        determinism: Determinism::Pure,
        outputs: BTreeMap::from([("out".to_string(), OutputRecord { digest, ty: ArtifactType::known("text"), size: blob.len() as u64 })]),
        duration_ms: 0,
        notes: Vec::new(),
    };
    store.put_action(&rec, false).expect("put action");
    let n = 2000;
    let t = Instant::now();
    for _ in 0..n {
        let r = store.get_action(&rec.key).expect("get").expect("hit");
        black_box(store.has_blob(&r.outputs["out"].digest).expect("has"));
    }
    let hit = t.elapsed() / n;
    let t = Instant::now();
    for _ in 0..200 {
        black_box(store.get_blob(&digest).expect("get").expect("hit"));
    }
    let read = t.elapsed() / 200;
    println!(
        "cache hit (action record + blob presence): {:.1} µs; verified 1 MiB blob read: {:.1} µs",
        hit.as_secs_f64() * 1e6,
        read.as_secs_f64() * 1e6
    );
}

fn main() {
    // `cargo bench` passes `--bench`; ignore arguments.
    let dir = tempfile::tempdir().expect("tempdir");
    let bin = env!("CARGO_BIN_EXE_n2p-test");
    println!("n2p engine benchmarks ({} cores)", std::thread::available_parallelism().map_or(1, |n| n.get()));
    bench_rerun_process(Path::new(bin), dir.path());
    bench_scheduler(dir.path());
    bench_cache_hits(dir.path());
    bench_hashing();
}
