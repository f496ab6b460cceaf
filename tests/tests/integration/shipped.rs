//! The shipped `n2p` binary: only real node kinds, generated docs in sync, shipped graphs valid.

use std::path::PathBuf;

use n2p_tests::harness::Dir;

use crate::{dir, repo};

fn shipped() -> PathBuf {
    Dir::shipped_binary(env!("CARGO_BIN_EXE_n2p-test"))
}

#[test]
fn shipped_binary_has_no_test_kinds() {
    let d = dir("shipped");
    let r = d.cmd_with(&shipped(), &["nodes", "list"]).ok();
    r.assert_stdout_has("evaluate").assert_stdout_has("measured");
    for test_kind in ["slow", "oracle", "panic", "stamp_gpu", "stamp_device", "read_file"] {
        assert!(
            !r.stdout.lines().any(|l| l.starts_with(&format!("{test_kind} "))),
            "shipped binary lists test kind {test_kind}{}",
            r.dump()
        );
    }
}

#[test]
fn describe_prints_the_schema() {
    let d = dir("describe");
    let r = d.cmd_with(&shipped(), &["nodes", "describe", "evaluate"]).ok();
    r.assert_stdout_has("determinism: `pure`")
        .assert_stdout_has("| `clamp_low` | float [")
        .assert_stdout_has("`predictions` (many, optional) | `scalar_range`");
    let j = d.cmd_with(&shipped(), &["nodes", "describe", "measured", "--json"]).ok();
    let v: serde_json::Value = serde_json::from_str(&j.stdout).expect("json");
    assert_eq!(v["kind"], "measured");
    assert_eq!(v["outputs"][0]["type"], "scalar_range");
    d.cmd_with(&shipped(), &["nodes", "describe", "evaluat"]).expect_code(2).assert_stderr_has("did you mean `evaluate`?");
}

#[test]
fn docs_nodes_md_is_generated_from_the_registry() {
    let d = dir("docs");
    let generated = d.cmd_with(&shipped(), &["nodes", "docs"]).ok().stdout;
    let committed = std::fs::read_to_string(repo().join("docs/nodes.md")).expect("docs/nodes.md");
    assert_eq!(committed, generated, "docs/nodes.md is stale: run `cargo run -q -- nodes docs > docs/nodes.md`");
}

#[test]
fn every_shipped_graph_checks() {
    let d = dir("graphs");
    let mut checked = 0;
    for entry in std::fs::read_dir(repo().join("graphs")).expect("graphs/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "ron") {
            let p = path.to_string_lossy().into_owned();
            // Batch graphs (a foreach of their own or a used file's) read their dataset's split
            // list at planning time: those that do not check without one get one.
            if d.cmd_with(&shipped(), &["graph", "check", &p]).run().code != Some(0) {
                d.create("abo/splits.json", r#"{"train": ["a"], "val": ["b"], "test": ["c", "d"]}"#);
                let set = format!("dataset={}", d.root.join("abo").display());
                d.cmd_with(&shipped(), &["graph", "check", &p, "--set", &set]).ok().assert_stdout_has("2 foreach items");
            } else {
                d.cmd_with(&shipped(), &["graph", "check", &p]).ok();
            }
            checked += 1;
        }
    }
    assert!(checked >= 1, "graphs/ holds no graph");
}

#[test]
fn the_evaluate_node_computes_the_papers_metrics_end_to_end() {
    let d = dir("evaluate");
    d.create(
        "g.ron",
        r#"Graph(name: "eval", nodes: [
        Node(id: "pred", kind: "measured", params: { "value": 3.0, "tolerance": 1.0 }),
        Node(id: "truth", kind: "measured", params: { "value": 1.0 }),
        Node(id: "eval", kind: "evaluate", inputs: { "predictions": ["pred.value"], "truths": ["truth.value"] }),
    ], outputs: { "metrics": "eval.metrics" })"#,
    );
    let r = d.cmd_with(&shipped(), &["graph", "run", "g.ron", "--json"]).ok();
    let digest = r.summary()["outputs"]["metrics"][0].as_str().expect("digest").to_string();
    let m: serde_json::Value = serde_json::from_str(&d.cmd_with(&shipped(), &["cache", "cat", &digest]).ok().stdout).expect("metrics json");
    assert_eq!(m["ade"], 2.0);
    assert_eq!(m["ape"], 2.0);
    assert!((m["alde"].as_f64().expect("alde") - 3f64.ln()).abs() < 1e-12);
    assert!((m["mnre"].as_f64().expect("mnre") - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn a_synthetic_scene_runs_through_the_rgbd_graph_and_exports_ply() {
    let d = dir("rgbd");
    let desc = repo().join("graphs/scenes/plastic_box.ron").to_string_lossy().into_owned();
    d.cmd_with(&shipped(), &["scene", "synth", &desc, "--out", "box", "--views", "8", "--size", "64"])
        .ok()
        .assert_stdout_has("mass 1.3827 kg");
    let check = d.cmd_with(&shipped(), &["scene", "check", "box"]).ok();
    check.assert_stdout_has("8 views").assert_stdout_has("depth maps: 8 of 8").assert_stdout_has("from ground_truth.json");
    let graph = repo().join("graphs/rgbd-points.ron").to_string_lossy().into_owned();
    let scene = d.root.join("box").to_string_lossy().into_owned();
    let set = format!("scene={scene}");
    let r = d.cmd_with(&shipped(), &["graph", "run", &graph, "--set", &set, "--json"]).ok();
    let points = r.summary()["outputs"]["points"][0].as_str().expect("points").to_string();
    d.cmd_with(&shipped(), &["graph", "run", &graph, "--set", &set])
        .ok()
        .assert_stderr_has("nothing changed: all 2 nodes up to date; 1 volatile node re-read unchanged data");
    d.cmd_with(&shipped(), &["cache", "ply", &points, "box.ply"]).ok().assert_stdout_has("World");
    let ply = n2p_scene::ply::PlyCloud::read(&std::fs::read(d.root.join("box.ply")).expect("ply")).expect("parses");
    assert!(ply.positions.len() > 50, "{} points", ply.positions.len());
    assert!(ply.colors().is_some());
    // A broken scene fails the node with the file named.
    std::fs::remove_file(d.root.join("box/images/frame_00003.png")).expect("rm");
    let r = d.cmd_with(&shipped(), &["graph", "run", &graph, "--set", &set]).expect_code(3);
    r.assert_stderr_has("frame 3 (images/frame_00003.png)");
}

/// The plastic box synthesised into `box` at `views` views of `size` px, and the arguments that
/// run graphs/nerf-points.ron on it with `--json` and each of `sets` as a `--set`.
fn nerf_points_on_a_box(d: &Dir, views: &str, size: &str, sets: &[&str]) -> Vec<String> {
    let desc = repo().join("graphs/scenes/plastic_box.ron").to_string_lossy().into_owned();
    d.cmd_with(&shipped(), &["scene", "synth", &desc, "--out", "box", "--views", views, "--size", size]).ok();
    let graph = repo().join("graphs/nerf-points.ron").to_string_lossy().into_owned();
    let mut args =
        vec!["graph".to_string(), "run".into(), graph, "--json".into(), "--set".into(), format!("scene={}", d.root.join("box").display())];
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    args
}

#[test]
fn the_nerf_path_trains_renders_depth_extracts_points_and_renders_images() {
    let d = dir("nerf");
    let args = nerf_points_on_a_box(&d, "8", "32", &["steps=40", "rays=512", "levels=6", "log2_table=12", "max_res=128", "hidden=16"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = d.cmd_with(&shipped(), &args).ok();
    let s = r.summary();
    let notes = s["notes"].to_string();
    assert!(notes.contains("trained on the cpu backend: 40 steps"), "{}", r.dump());
    // This machine's only adapter (if any) is a software one: `auto` says why it used the CPU.
    assert!(notes.contains("backend auto: training on the CPU, as no GPU is usable"), "{notes}");
    assert!(
        r.events().iter().any(|e| e["event"] == "node_progress"
            && e["node"] == "nerf/nerf"
            && e["message"].as_str().is_some_and(|m| m.contains("PSNR")))
    );
    let field = s["outputs"]["field"][0].as_str().expect("field").to_string();
    let points = s["outputs"]["points"][0].as_str().expect("points").to_string();
    d.cmd_with(&shipped(), &["field", "render", &field, "--orbit", "30,20", "--size", "24", "--out", "orbit.png"]).ok();
    let img = std::fs::read(d.root.join("orbit.png")).expect("png");
    assert!(img.starts_with(b"\x89PNG"));
    d.cmd_with(&shipped(), &["cache", "ply", &points, "p.ply"]).ok();
    let ply = n2p_scene::ply::PlyCloud::read(&std::fs::read(d.root.join("p.ply")).expect("ply")).expect("parses");
    assert!(!ply.positions.is_empty());
    // Same seed, same field: a second run is cached through, and --refresh reproduces the bytes.
    let again = d.cmd_with(&shipped(), &[&args[..], &["--refresh", "nerf"]].concat()).ok();
    assert_eq!(again.summary()["outputs"]["field"][0], s["outputs"]["field"][0], "the CPU backend is deterministic");
    assert_eq!(again.nodes_with("node_cached"), ["nerf/depths", "points"], "identical field: early cutoff");
    d.cmd_with(&shipped(), &["field", "render", &points, "--out", "x.png"]).expect_code(1).assert_stderr_has("radiance_field");
}

/// The NeRF path on the wgpu backend, at settings as small as it runs (6 steps, 4 levels).
///
/// Slow (103 s on the 2-core CI machine, 2026-12-22): in CI the adapter is lavapipe, a CPU
/// software Vulkan, and most of the time is compiling the kernels, once per process, for it.
#[test]
fn the_nerf_path_runs_on_the_wgpu_backend_too() {
    let d = dir("nerfgpu");
    let args = nerf_points_on_a_box(
        &d,
        "6",
        "24",
        &["backend=gpu", "steps=6", "rays=128", "levels=4", "log2_table=10", "max_res=64", "hidden=16"],
    );
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = d.cmd_with(&shipped(), &args).env("XDG_RUNTIME_DIR", "/tmp").ok();
    let note = r.summary()["notes"][0][1].as_str().expect("note").to_string();
    assert!(note.contains("trained on the gpu (") && note.contains("6 steps"), "{note}");
    // Depth and points rendered on the device too: nothing fell back to the CPU.
    assert!(!r.summary()["notes"].to_string().contains("on the CPU"), "{}", r.dump());
    assert!(r.summary()["outputs"]["points"][0].is_string(), "{}", r.dump());
}

/// No silent fallbacks: with every adapter hidden, `backend: auto` trains on the CPU and the run
/// says why; `backend: gpu` fails with the reason.
#[test]
fn without_a_usable_gpu_auto_says_why_it_trained_on_the_cpu_and_gpu_fails() {
    let d = dir("nogpu");
    let small = ["steps=3", "rays=64", "levels=4", "log2_table=10", "max_res=64", "hidden=16"];
    let base = nerf_points_on_a_box(&d, "4", "24", &small);
    let run = |backend: &str| {
        let mut args: Vec<&str> = base.iter().map(String::as_str).collect();
        let b = format!("backend={backend}");
        args.extend(["--set", &b]);
        d.cmd_with(&shipped(), &args).env("N2P_NO_GPU", "1")
    };
    let auto = run("auto").ok();
    let notes = auto.summary()["notes"].to_string();
    assert!(notes.contains("backend auto: training on the CPU, as no GPU is usable") && notes.contains("N2P_NO_GPU=1"), "{}", auto.dump());
    assert!(notes.contains("trained on the cpu backend"), "{notes}");
    // The depth kinds follow the same backend and say the same.
    assert!(notes.contains("backend auto: rendering on the CPU, as no GPU is usable"), "{notes}");
    let gpu = run("gpu").expect_code(3);
    assert!(format!("{}{}", gpu.stdout, gpu.stderr).contains("every adapter is hidden by N2P_NO_GPU=1"), "{}", gpu.dump());
}
