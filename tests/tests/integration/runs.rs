//! Running graphs: caching, re-runs after edits, early cutoff, --refresh, explain, foreach,
//! failures, exit codes, determinism classes and resource classes.

use crate::{SCENES, dir, output_digest, write_scenes};

const CHAIN: &str = r#"Graph(
    name: "chain",
    params: {
        "greeting": Str(default: "hello", doc: "what the first node says"),
        "sep": Str(default: "+"),
    },
    nodes: [
        Node(id: "a", kind: "text", params: { "text": Param("greeting") }),
        Node(id: "b", kind: "upper", inputs: { "text": "a.text" }),
        Node(id: "c", kind: "lower", inputs: { "text": "b.text" }),
        Node(id: "d", kind: "concat", params: { "sep": Param("sep") }, inputs: { "parts": ["c.text", "a.text"] }),
        Node(id: "side", kind: "text", params: { "text": "independent" }),
    ],
    outputs: { "joined": "d.text" },
)"#;

#[test]
fn second_run_does_nothing_and_says_so() {
    let d = dir("rerun");
    d.create("g.ron", CHAIN);
    let first = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(first.nodes_with("node_started"), ["a", "b", "c", "d", "side"]);
    for e in first.events() {
        assert_eq!(e["schema"], 1, "every event carries the schema version");
    }
    let digest = output_digest(&first, "joined");
    let cat = d.cmd(&["cache", "cat", &digest]).ok();
    assert_eq!(cat.stdout, "hello+hello");

    let second = d.cmd(&["graph", "run", "g.ron"]).ok();
    second.assert_stderr_has("nothing to do: all 5 nodes cached").assert_stderr_lacks("running");
    assert!(second.stdout.contains(&digest), "{}", second.dump());
}

#[test]
fn editing_one_parameter_reruns_only_its_node_and_dependents() {
    let d = dir("edit");
    d.create("g.ron", CHAIN);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "--set", "sep=-"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["d"]);
    assert_eq!(r.nodes_with("node_cached"), ["a", "b", "c", "side"]);
    let started = r.events().into_iter().find(|e| e["event"] == "node_started").expect("started");
    assert_eq!(started["reason"], "parameter `sep` changed: \"+\" -> \"-\"");

    // The same edit in the file itself, not through --set.
    d.create("g.ron", &CHAIN.replace(r#""greeting": Str(default: "hello""#, r#""greeting": Str(default: "bye""#));
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["a", "b", "c", "d"]);
    assert_eq!(r.nodes_with("node_cached"), ["side"]);
}

#[test]
fn identical_upstream_output_stops_reruns_early_cutoff() {
    let d = dir("cutoff");
    d.create("g.ron", CHAIN);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    // "HELLO" upper-cases to the same bytes as "hello": b re-runs, c and the rest are cut off.
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "--set", "greeting=HELLO"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["a", "b", "d"], "d reads a directly, so it re-runs");
    assert_eq!(r.nodes_with("node_cached"), ["c", "side"]);
}

#[test]
fn refresh_forces_a_node_and_dependents_follow_content() {
    let d = dir("refresh");
    d.create("g.ron", CHAIN);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "--refresh", "b"]).ok();
    // b reproduces its bytes, so nothing downstream runs.
    assert_eq!(r.nodes_with("node_started"), ["b"]);
    let started = r.events().into_iter().find(|e| e["event"] == "node_started").expect("started");
    assert_eq!(started["reason"], "forced by --refresh");
    d.cmd(&["graph", "run", "g.ron", "--refresh", "bb"]).expect_code(2).assert_stderr_has("did you mean `b`?");
}

#[test]
fn explain_names_what_changed() {
    let d = dir("explain");
    d.create("g.ron", CHAIN);
    d.cmd(&["graph", "explain", "g.ron"])
        .ok()
        .assert_stdout_has("has not run with this cache yet")
        .assert_stdout_has("will run: no earlier run");
    d.cmd(&["graph", "run", "g.ron"]).ok();
    d.cmd(&["graph", "run", "g.ron", "--set", "sep=-"]).ok();
    let r = d.cmd(&["graph", "explain", "g.ron", "d", "--set", "sep=-"]).ok();
    r.assert_stdout_has("d (concat)")
        .assert_stdout_has("last run: ran: parameter `sep` changed: \"+\" -> \"-\"")
        .assert_stdout_has("next run: cached");
    // Without the override the file's value differs from the last run.
    let r = d.cmd(&["graph", "explain", "g.ron", "d"]).ok();
    r.assert_stdout_has("next run: cached");
    let r = d.cmd(&["graph", "explain", "g.ron", "a", "--set", "greeting=yo"]).ok();
    r.assert_stdout_has("will run: parameter `text` changed: \"hello\" -> \"yo\"");
    let plan = d.cmd(&["graph", "plan", "g.ron", "--set", "greeting=yo"]).ok();
    plan.assert_stdout_has("will run unless `a` reproduces its previous output").assert_stdout_has("4 of 5 nodes to run");
}

#[test]
fn float_spelling_and_key_order_do_not_change_keys() {
    let d = dir("canon");
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "e", kind: "evaluate", params: { "clamp_low": 0.01, "clamp_high": 100.0 }, inputs: { "predictions": ["m.value"], "truths": ["m.value"] }), Node(id: "m", kind: "measured", params: { "value": 2.0, "unit": "kg" })])"#);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "m", kind: "measured", params: { "unit": "kg", "value": 2 }), Node(id: "e", kind: "evaluate", params: { "clamp_high": 1e2, "clamp_low": 1.0e-2 }, inputs: { "truths": ["m.value"], "predictions": ["m.value"] })])"#);
    d.cmd(&["graph", "run", "g.ron"]).ok().assert_stderr_has("nothing to do");
}

fn scenes_dir(name: &str) -> n2p_tests::harness::Dir {
    let d = dir(name);
    write_scenes(&d, &["a", "b", "c"]);
    d
}

#[test]
fn foreach_runs_every_scene_of_a_split() {
    let d = scenes_dir("foreach");
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_finished").len(), 7);
    let out = d.cmd(&["cache", "cat", &output_digest(&r, "all")]).ok();
    assert_eq!(out.stdout, "SCENE A|SCENE B|SCENE C");
    // Volatile loaders run again, but unchanged content keeps everything downstream cached.
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["each/a/load", "each/b/load", "each/c/load"]);
    assert_eq!(r.nodes_with("node_cached"), ["all", "each/a/shout", "each/b/shout", "each/c/shout"]);
    // Change one scene's data: only that scene and the gather re-run.
    d.create("data/scenes/b.txt", "scene B2");
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    let started: Vec<String> = r.nodes_with("node_started").into_iter().filter(|n| !n.ends_with("/load")).collect();
    assert_eq!(started, ["all", "each/b/shout"]);
    // A split that does not exist is a graph error naming the file's splits.
    d.cmd(&["graph", "check", "g.ron"]).ok().assert_stdout_has("3 foreach items");
    d.create("g2.ron", &SCENES.replace("split: \"test\"", "split: \"tset\""));
    d.cmd(&["graph", "check", "g2.ron"])
        .expect_code(2)
        .assert_stderr_has("has no split `tset`")
        .assert_stderr_has("its splits are: test, train");
}

#[test]
fn a_failing_scene_does_not_stop_the_others() {
    let d = scenes_dir("scenefail");
    std::fs::remove_file(d.root.join("data/scenes/b.txt")).expect("rm");
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).expect_code(3);
    assert_eq!(r.nodes_with("node_failed"), ["each/b/load"]);
    assert!(r.nodes_with("node_finished").contains(&"each/c/shout".to_string()), "{}", r.dump());
    let skipped = r.nodes_with("node_skipped");
    assert_eq!(skipped, ["all", "each/b/shout"]);
    let s = r.summary();
    assert_eq!(s["failed"], 1);
    assert!(s["failures"][0]["error"].as_str().expect("error").contains("cannot read"), "{}", r.dump());
}

#[test]
fn keep_going_runs_everything_independent_of_a_failure() {
    let g = r#"Graph(name: "g", nodes: [
        Node(id: "bad", kind: "fail", params: { "message": "boom" }),
        Node(id: "after", kind: "upper", inputs: { "text": "bad.text" }),
        Node(id: "slowpoke", kind: "slow", params: { "millis": 300 }),
        Node(id: "next", kind: "upper", inputs: { "text": "slowpoke.text" }),
    ])"#;
    let d = dir("keepgoing");
    d.create("g.ron", g);
    // Without --keep-going the failure halts what had not started yet.
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "-j", "1"]).expect_code(3);
    assert!(r.nodes_with("node_skipped").contains(&"after".to_string()), "{}", r.dump());
    assert!(r.nodes_with("node_skipped").contains(&"next".to_string()), "{}", r.dump());
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "-j", "1", "--keep-going"]).expect_code(3);
    assert_eq!(r.nodes_with("node_skipped"), ["after"]);
    assert_eq!(r.nodes_with("node_finished"), ["next", "slowpoke"]);
    let human = d.cmd(&["graph", "run", "g.ron", "--keep-going"]).expect_code(3);
    human.assert_stderr_has("error: node `bad` failed: boom").assert_stderr_has("help: this node always fails");
}

#[test]
fn exit_codes_distinguish_retryable_failures_and_panics() {
    let d = dir("codes");
    d.create(
        "r.ron",
        r#"Graph(name: "r", nodes: [Node(id: "net", kind: "fail", params: { "message": "503 from provider", "retryable": true })])"#,
    );
    d.cmd(&["graph", "run", "r.ron"]).expect_code(4).assert_stderr_has("503 from provider");
    d.create("p.ron", r#"Graph(name: "p", nodes: [Node(id: "oops", kind: "panic")])"#);
    d.cmd(&["graph", "run", "p.ron"]).expect_code(3).assert_stderr_has("panicked: deliberate test panic");
}

/// Issue 29: a failure keeps its cause, which decides whether it is retryable, and the CLI
/// prints the chain (`caused by:`), in NDJSON too.
#[test]
fn a_failure_keeps_its_causes_and_a_transient_one_is_retryable() {
    let d = dir("causes");
    d.create(
        "t.ron",
        r#"Graph(name: "t", nodes: [Node(id: "net", kind: "fail", params: { "message": "asking the model", "timed_out": true })])"#,
    );
    d.cmd(&["graph", "run", "t.ron"])
        .expect_code(4)
        .assert_stderr_has("retryable net: asking the model")
        .assert_stderr_has("caused by: the connection timed out");
    d.create("m.ron", r#"Graph(name: "m", nodes: [Node(id: "load", kind: "read_file", params: { "path": "missing.txt" })])"#);
    let r = d.cmd(&["graph", "run", "m.ron", "--json"]).expect_code(3);
    let failed: Vec<serde_json::Value> = r.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    assert_eq!(failed.len(), 1, "{}", r.dump());
    assert!(failed[0]["message"].as_str().is_some_and(|e| e.starts_with("cannot read") && !e.contains("os error")), "{}", r.dump());
    assert!(failed[0]["causes"][0].as_str().is_some_and(|c| c.contains("No such file")), "{}", r.dump());
    let chain = failed[0]["error"].as_str().unwrap_or_default();
    assert!(chain.starts_with("cannot read") && chain.contains("No such file"), "`error` holds the whole chain: {chain}");
    assert_eq!(failed[0]["retryable"], false, "a missing file is not transient");
}

#[test]
fn recorded_nodes_keep_their_first_result_until_refreshed() {
    let d = dir("recorded");
    d.create("g.ron", r#"Graph(name: "g", params: { "prompt": Str(default: "describe") }, nodes: [Node(id: "llm", kind: "oracle", params: { "prompt": Param("prompt") }), Node(id: "use", kind: "upper", inputs: { "text": "llm.text" })], outputs: { "answer": "use.text" })"#);
    let first = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    let answer = output_digest(&first, "answer");
    let again = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(again.nodes_with("node_cached"), ["llm", "use"]);
    assert_eq!(output_digest(&again, "answer"), answer);
    let refreshed = d.cmd(&["graph", "run", "g.ron", "--json", "--refresh", "llm"]).ok();
    assert_eq!(refreshed.nodes_with("node_started"), ["llm", "use"], "a fresh answer differs, so its dependent re-runs");
    assert_ne!(output_digest(&refreshed, "answer"), answer);
    // A different prompt is a different key.
    let edited = d.cmd(&["graph", "run", "g.ron", "--json", "--set", "prompt=other"]).ok();
    assert_eq!(edited.nodes_with("node_started"), ["llm", "use"]);
}

fn interval(d: &n2p_tests::harness::Dir, r: &n2p_tests::harness::Ran, node: &str) -> (u128, u128) {
    let e = r
        .events()
        .into_iter()
        .find(|e| e["event"] == "node_finished" && e["node"] == node)
        .unwrap_or_else(|| panic!("{node} did not finish{}", r.dump()));
    let digest = e["outputs"]["text"].as_str().expect("digest").to_string();
    let text = d.cmd(&["cache", "cat", &digest]).ok().stdout;
    let mut it = text.split(' ').map(|x| x.parse::<u128>().expect("ns"));
    (it.next().expect("start"), it.next().expect("end"))
}

#[test]
fn gpu_nodes_run_one_at_a_time_and_cpu_nodes_in_parallel() {
    let d = dir("resources");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [
        Node(id: "g1", kind: "stamp_gpu", params: { "tag": "1" }),
        Node(id: "g2", kind: "stamp_gpu", params: { "tag": "2" }),
        Node(id: "c1", kind: "stamp_cpu", params: { "tag": "1" }),
        Node(id: "c2", kind: "stamp_cpu", params: { "tag": "2" }),
    ])"#,
    );
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "-j", "2"]).ok();
    let (g1, g2) = (interval(&d, &r, "g1"), interval(&d, &r, "g2"));
    assert!(g1.1 <= g2.0 || g2.1 <= g1.0, "gpu nodes overlapped: {g1:?} {g2:?}");
    let (c1, c2) = (interval(&d, &r, "c1"), interval(&d, &r, "c2"));
    assert!(c1.0 < c2.1 && c2.0 < c1.1, "cpu nodes with -j 2 did not overlap: {c1:?} {c2:?}");
}

/// A kind's resource class can follow its parameters (as `nerf_train`'s follows `backend`):
/// the same kind is gated by `--gpu-slots` on the GPU and runs in parallel on the CPU.
#[test]
fn a_resource_class_chosen_by_a_parameter_is_what_the_scheduler_gates() {
    let d = dir("resource-param");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [
        Node(id: "g1", kind: "stamp_device", params: { "device": "gpu", "tag": "1" }),
        Node(id: "g2", kind: "stamp_device", params: { "device": "gpu", "tag": "2" }),
        Node(id: "c1", kind: "stamp_device", params: { "device": "cpu", "tag": "1" }),
        Node(id: "c2", kind: "stamp_device", params: { "device": "cpu", "tag": "2" }),
    ])"#,
    );
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "-j", "2", "--gpu-slots", "1"]).ok();
    let (g1, g2) = (interval(&d, &r, "g1"), interval(&d, &r, "g2"));
    assert!(g1.1 <= g2.0 || g2.1 <= g1.0, "gpu nodes overlapped: {g1:?} {g2:?}");
    let (c1, c2) = (interval(&d, &r, "c1"), interval(&d, &r, "c2"));
    assert!(c1.0 < c2.1 && c2.0 < c1.1, "cpu nodes with -j 2 did not overlap: {c1:?} {c2:?}");
    // Two GPU slots: the GPU nodes overlap too.
    let d2 = dir("resource-param-2");
    d2.create("g.ron", &std::fs::read_to_string(d.root.join("g.ron")).expect("graph"));
    let r = d2.cmd(&["graph", "run", "g.ron", "--json", "-j", "2", "--gpu-slots", "2"]).ok();
    let (g1, g2) = (interval(&d2, &r, "g1"), interval(&d2, &r, "g2"));
    assert!(g1.0 < g2.1 && g2.0 < g1.1, "gpu nodes with --gpu-slots 2 did not overlap: {g1:?} {g2:?}");
}

#[test]
fn json_events_report_progress_and_a_summary() {
    let d = dir("json");
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "s", kind: "slow", params: { "millis": 250 })], outputs: { "out": "s.text" })"#);
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    let events = r.events();
    assert_eq!(events.first().map(|e| e["event"].clone()), Some("run_started".into()));
    assert!(events.iter().any(|e| e["event"] == "node_progress" && e["node"] == "s"), "{}", r.dump());
    let s = r.summary();
    assert_eq!((s["ran"].as_u64(), s["cached"].as_u64(), s["failed"].as_u64()), (Some(1), Some(0), Some(0)));
    assert!(r.stderr.is_empty(), "--json keeps stderr quiet{}", r.dump());
}

/// Regression (issue 29): the planner counted a node cached when every blob its record names
/// was present, the executor also wanted every declared output, so `graph plan` said "cached"
/// for a node `graph run` then ran. One rule (engine/src/reuse.rs) now decides both.
#[test]
fn a_record_missing_a_declared_output_is_neither_planned_nor_run_as_cached() {
    use n2p_engine::store::ActionRecord;
    use n2p_engine::{Digest, Value};
    let d = dir("incomplete-record");
    d.create("g.ron", CHAIN);
    d.cmd(&["graph", "run", "g.ron"]).ok();
    // Every record of `side` (kind `text`, one output) loses its output, the seal re-made.
    let mut emptied = 0;
    for shard in std::fs::read_dir(d.cache.join("actions")).expect("actions") {
        for file in std::fs::read_dir(shard.expect("shard").path()).expect("shard dir") {
            let path = file.expect("record").path();
            let key: Digest = path.file_stem().and_then(|s| s.to_str()).expect("name").parse().expect("digest");
            let mut rec = ActionRecord::decode(&std::fs::read(&path).expect("reads"), &key).expect("decodes");
            if matches!(rec.components.params.get("text"), Some(Value::Str(s)) if s == "independent") {
                rec.outputs.clear();
                std::fs::write(&path, rec.encode().expect("encodes")).expect("writes");
                emptied += 1;
            }
        }
    }
    assert_eq!(emptied, 1, "one record of `side`");
    let plan = d.cmd(&["graph", "plan", "g.ron"]).ok();
    plan.assert_stdout_has("1 of 5 nodes to run");
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["side"]);
}
