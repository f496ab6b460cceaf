//! The cache under stress: corrupt blobs, a process killed with SIGKILL, Ctrl-C, two processes
//! sharing one cache, garbage collection, and watch mode.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use n2p_tests::harness::{Dir, Ran, finish};

use crate::dir;

const SLOW_CHAIN: &str = r#"Graph(name: "slowchain", nodes: [
    Node(id: "a", kind: "text", params: { "text": "quick" }),
    Node(id: "b", kind: "upper", inputs: { "text": "a.text" }),
    Node(id: "s", kind: "slow", params: { "millis": 3000 }, inputs: { "text": "b.text" }),
    Node(id: "t", kind: "lower", inputs: { "text": "s.text" }),
], outputs: { "out": "t.text" })"#;

/// Reads the child's NDJSON stdout until an event matches, returning the lines read.
fn wait_for(child: &mut Child, pred: impl Fn(&serde_json::Value) -> bool) -> Vec<String> {
    let stdout = child.stdout.as_mut().expect("piped stdout");
    let mut reader = BufReader::new(stdout);
    let mut lines = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mut line = String::new();
        let n = reader.read_line(&mut line).expect("reading child stdout");
        assert!(n > 0, "child ended before the awaited event; saw:\n{}", lines.join(""));
        assert!(Instant::now() < deadline, "timed out waiting for an event");
        let v: serde_json::Value = serde_json::from_str(&line).expect("NDJSON");
        lines.push(line);
        if pred(&v) {
            return lines;
        }
    }
}

fn started(node: &'static str) -> impl Fn(&serde_json::Value) -> bool {
    move |v| v["event"] == "node_started" && v["node"] == node
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill").args([sig, &child.id().to_string()]).status().expect("running kill").success();
    assert!(ok, "kill {sig} failed");
}

fn assert_cache_sound(d: &Dir) {
    for b in d.blobs() {
        let bytes = std::fs::read(&b).expect("read blob");
        let name = b.file_name().and_then(|n| n.to_str()).expect("name").to_string();
        assert_eq!(n2p_engine::Digest::of(&bytes).hex(), name, "blob {} does not match its name", b.display());
    }
}

#[test]
fn a_corrupt_blob_is_detected_and_recomputed() {
    let d = dir("corrupt");
    d.create(
        "g.ron",
        r#"Graph(name: "g", params: { "x": Str(default: "1") }, nodes: [
        Node(id: "a", kind: "text", params: { "text": "payload" }),
        Node(id: "b", kind: "concat", params: { "sep": Param("x") }, inputs: { "parts": ["a.text", "a.text"] }),
    ], outputs: { "out": "b.text" })"#,
    );
    d.cmd(&["graph", "run", "g.ron"]).ok();
    let a_blob = d.blobs().into_iter().find(|b| std::fs::read(b).ok().as_deref() == Some(b"payload")).expect("a's blob");
    std::fs::write(&a_blob, b"paYload").expect("corrupt");
    // b must re-run (new separator) and reads a's corrupt output: a is recomputed.
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "--set", "x=2"]).ok();
    r.assert_stderr_has("corrupt blob");
    assert_eq!(r.nodes_with("node_started"), ["a", "b"]);
    let started_a = r.events().into_iter().find(|e| e["event"] == "node_started" && e["node"] == "a").expect("a");
    assert!(started_a["reason"].as_str().expect("reason").contains("missing or corrupt"), "{}", r.dump());
    let digest = r.summary()["outputs"]["out"][0].as_str().expect("out").to_string();
    assert_eq!(d.cmd(&["cache", "cat", &digest]).ok().stdout, "payload2payload");
    assert_cache_sound(&d);
}

#[test]
fn a_deleted_blob_of_a_cached_node_makes_it_run_again() {
    let d = dir("deleted");
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "a", kind: "text", params: { "text": "v" })], outputs: { "out": "a.text" })"#);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    for b in d.blobs() {
        std::fs::remove_file(b).expect("rm");
    }
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["a"]);
}

#[test]
fn sigkill_mid_run_leaves_a_cache_the_next_run_uses() {
    let d = dir("sigkill");
    d.create("g.ron", SLOW_CHAIN);
    let (mut child, desc) = d.cmd(&["graph", "run", "g.ron", "--json"]).spawn();
    wait_for(&mut child, started("s"));
    child.kill().expect("SIGKILL");
    let killed = finish(child, desc);
    assert_eq!(killed.code, None, "killed by a signal{}", killed.dump());
    assert_cache_sound(&d);
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_cached"), ["a", "b"], "work finished before the kill is kept");
    assert_eq!(r.nodes_with("node_started"), ["s", "t"]);
    d.cmd(&["graph", "run", "g.ron"]).ok().assert_stderr_has("nothing to do");
}

#[test]
fn ctrl_c_cancels_running_nodes_and_keeps_finished_ones() {
    let d = dir("ctrlc");
    d.create("g.ron", SLOW_CHAIN);
    let (mut child, desc) = d.cmd(&["graph", "run", "g.ron", "--json"]).spawn();
    wait_for(&mut child, started("s"));
    let t = Instant::now();
    signal(&child, "-INT");
    let r: Ran = finish(child, desc);
    assert_eq!(r.code, Some(130), "{}", r.dump());
    assert!(t.elapsed() < Duration::from_millis(2500), "cancellation took {:?}", t.elapsed());
    r.assert_stderr_has("interrupted");
    assert_cache_sound(&d);
    let again = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(again.nodes_with("node_cached"), ["a", "b"]);
    assert_eq!(again.nodes_with("node_started"), ["s", "t"], "the cancelled node left nothing behind");
}

#[test]
fn two_processes_share_one_cache_without_duplicate_work() {
    let d = dir("concurrent");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [
        Node(id: "a", kind: "slow", params: { "millis": 600, "text": "a" }),
        Node(id: "b", kind: "slow", params: { "millis": 600, "text": "b" }),
        Node(id: "c", kind: "concat", inputs: { "parts": ["a.text", "b.text"] }),
    ], outputs: { "out": "c.text" })"#,
    );
    let (p1, d1) = d.cmd(&["graph", "run", "g.ron", "--json"]).spawn();
    let (p2, d2) = d.cmd(&["graph", "run", "g.ron", "--json"]).spawn();
    let (r1, r2) = (finish(p1, d1), finish(p2, d2));
    assert_eq!(r1.code, Some(0), "{}", r1.dump());
    assert_eq!(r2.code, Some(0), "{}", r2.dump());
    let mut ran: Vec<String> = r1.nodes_with("node_finished");
    ran.extend(r2.nodes_with("node_finished"));
    ran.sort();
    assert_eq!(ran, ["a", "b", "c"], "each node computed exactly once across both processes");
    assert_eq!(r1.summary()["outputs"]["out"], r2.summary()["outputs"]["out"]);
    assert_cache_sound(&d);
    d.cmd(&["graph", "run", "g.ron"]).ok().assert_stderr_has("nothing to do");
}

#[test]
fn gc_trims_to_size_but_keeps_the_latest_run() {
    let d = dir("gc");
    let big = "x".repeat(50_000);
    for v in ["one", "two", "three"] {
        d.create("g.ron", &format!(r#"Graph(name: "g", nodes: [Node(id: "a", kind: "text", params: {{ "text": "{v}{big}" }})], outputs: {{ "out": "a.text" }})"#));
        d.cmd(&["graph", "run", "g.ron"]).ok();
    }
    let stats = d.cmd(&["cache", "stats", "--json"]).ok();
    let s: serde_json::Value = serde_json::from_str(&stats.stdout).expect("json");
    assert_eq!(s["blobs"], 3);
    d.cmd(&["cache", "gc", "--max-size", "10K"]).ok().assert_stdout_has("protected by the latest runs");
    let s: serde_json::Value = serde_json::from_str(&d.cmd(&["cache", "stats", "--json"]).ok().stdout).expect("json");
    assert_eq!(s["blobs"], 1, "only the latest run's blob is left");
    d.cmd(&["graph", "run", "g.ron"]).ok().assert_stderr_has("nothing to do");
    d.cmd(&["cache", "gc", "--max-size", "lots"]).expect_code(2).assert_stderr_has("is not a size");
}

#[test]
fn watch_reruns_only_what_an_edit_changed() {
    let d = dir("watch");
    let g = |sep: &str| {
        format!(
            r#"Graph(name: "w", nodes: [
        Node(id: "a", kind: "text", params: {{ "text": "hi" }}),
        Node(id: "j", kind: "concat", params: {{ "sep": "{sep}" }}, inputs: {{ "parts": ["a.text", "a.text"] }}),
    ])"#
        )
    };
    d.create("g.ron", &g("+"));
    let (mut child, desc) = d.cmd(&["graph", "watch", "g.ron", "--json"]).spawn();
    wait_for(&mut child, |v| v["event"] == "run_finished");
    // Make sure the edit lands with a different mtime or size.
    std::thread::sleep(Duration::from_millis(300));
    d.create("g.ron", &g("--"));
    let lines = wait_for(&mut child, |v| v["event"] == "run_finished");
    signal(&child, "-INT");
    let r = finish(child, desc);
    assert_eq!(r.code, Some(130), "{}", r.dump());
    let second: Vec<serde_json::Value> = lines.iter().map(|l| serde_json::from_str(l).expect("json")).collect();
    let started: Vec<&str> = second.iter().filter(|e| e["event"] == "node_started").filter_map(|e| e["node"].as_str()).collect();
    assert_eq!(started, ["j"], "only the edited node re-ran");
}
