//! The shipped mass pipelines through the CLI, on small synthetic scenes: CLIP through ONNX
//! Runtime (the random-weight test model), the offline fallback, incremental re-runs, and the
//! errors a machine without ONNX Runtime or models gets.

use std::path::PathBuf;

use n2p_tests::harness::{Dir, Ran};

use crate::dir;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn var(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("{name} is not set: run the tests through scripts/test.sh (it sources scripts/setup.sh)"))
}

/// A small mug scene in `data/mug`, and a copy of the shipped graph.
fn setup(d: &Dir, graph: &str) {
    d.cmd(&[
        "scene",
        "synth",
        &repo().join("graphs/scenes/mug.ron").to_string_lossy(),
        "--out",
        "data/mug",
        "--views",
        "8",
        "--size",
        "96",
    ])
    .ok();
    d.create(&format!("graphs/{graph}"), &std::fs::read_to_string(repo().join("graphs").join(graph)).expect("graph"));
}

fn rgbd_mass(d: &Dir, extra: &[&str], with_runtime: bool) -> n2p_tests::harness::TestCommand {
    let mut args = vec!["--json"];
    args.extend(extra);
    rgbd_mass_with(d, &args, with_runtime)
}

/// The small rgbd-mass run with the random test CLIP; `extra` goes on the command line.
fn rgbd_mass_with(d: &Dir, extra: &[&str], with_runtime: bool) -> n2p_tests::harness::TestCommand {
    let model = var("N2P_TEST_CLIP");
    let mut args = vec![
        "graph",
        "run",
        "graphs/rgbd-mass.ron",
        "--set",
        "scene=../data/mug",
        "--set",
        "source_samples=1500",
        "--set",
        "dense_samples=20000",
        "--set",
        "patch=16",
    ];
    let set_model = format!("clip_model={model}");
    args.extend(["--set", set_model.as_str()]);
    args.extend(extra);
    let mut c = d.cmd(&args).env("N2P_CLIP_VOCAB", var("N2P_CLIP_VOCAB"));
    if with_runtime {
        c = c.env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"));
    }
    c
}

fn artifact(d: &Dir, r: &Ran, output: &str) -> serde_json::Value {
    let digest = r.summary()["outputs"][output][0].as_str().unwrap_or_else(|| panic!("no output {output}{}", r.dump())).to_string();
    let text = d.cmd(&["cache", "cat", &digest]).ok().stdout;
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{output} is not JSON ({e}): {text}"))
}

#[test]
fn rgbd_mass_runs_with_clip_then_reruns_only_what_an_edit_touches() {
    let d = dir("rgbd-mass");
    setup(&d, "rgbd-mass.ron");
    let first = rgbd_mass(&d, &[], true).ok();
    let mass = artifact(&d, &first, "mass");
    let (lo, hi) = (mass["low"].as_f64().expect("low"), mass["high"].as_f64().expect("high"));
    assert!(lo > 0.0 && hi >= lo && hi < 100.0, "mass range [{lo}, {hi}]{}", first.dump());
    assert!(mass["method"].as_str().is_some_and(|m| m.starts_with("clip kernel regression")), "{mass}");
    let metrics = artifact(&d, &first, "metrics");
    assert_eq!(metrics["count"], 1);
    // The physics export: the same mass in URDF, MJCF and USD, beside the points.
    let inertial = artifact(&d, &first, "inertial");
    assert!((inertial["mass"].as_f64().expect("mass") - (lo + hi) / 2.0).abs() < 1e-9 * hi, "{inertial}");
    for f in ["mug.urdf", "mug.xml", "mug.usda", "mug.ply"] {
        let len = std::fs::metadata(d.root.join("out/sample").join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{f} was not written{}", first.dump());
    }
    assert!(d.read("out/sample/mug.usda").contains("physics:mass"));
    // The report: one self-contained page with the renders embedded, and the PNGs beside it.
    let html = d.read("out/sample/report/report.html");
    for needle in ["<h2>Results</h2>", "<h2>Caption</h2>", "class=canon", "CLIP features", "data:image/png;base64,", "Provenance"] {
        assert!(html.contains(needle), "the report lacks {needle}");
    }
    assert!(std::fs::read_dir(d.root.join("out/sample/report")).expect("dir").count() > 8);
    assert!(
        first.stderr.contains("random weights") || first.stdout.contains("random weights"),
        "the random test model is labelled{}",
        first.dump()
    );

    // Nothing changed: everything is cached, and the human-readable summary shows the result.
    let again = rgbd_mass(&d, &[], true).ok();
    let text = rgbd_mass_with(&d, &[], true).ok();
    text.assert_stdout_has("results:").assert_stdout_has("  mass: ").assert_stdout_has("  truth: ").assert_stderr_has("up to date");
    assert!(
        again.nodes_with("node_started").iter().all(|n| ["load", "clip", "export", "report"].contains(&n.as_str())),
        "{:?}",
        again.nodes_with("node_started")
    );

    // A new density prompt re-runs the proposal; the offline knowledge base answers the same
    // dictionary, so early cutoff keeps everything downstream cached.
    let edited = rgbd_mass(&d, &["--set", "density_prompt=List {k} materials of this object with densities in kg/m^3."], true).ok();
    let mut started = edited.nodes_with("node_started");
    started.sort();
    assert_eq!(started, ["clip", "density", "export", "load", "report"], "{}", edited.dump());

    // The retrieval ablation re-runs the regression and what depends on it; fusion stays cached.
    let ablation = rgbd_mass(&d, &["--set", "mode=retrieval"], true).ok();
    let started = ablation.nodes_with("node_started");
    for n in ["field", "mass", "score"] {
        assert!(started.contains(&n.to_string()), "{n} did not re-run: {started:?}");
    }
    for n in ["fuse", "names", "source", "dense", "density", "thickness"] {
        assert!(!started.contains(&n.to_string()), "{n} re-ran: {started:?}");
    }
    let mass = artifact(&d, &ablation, "mass");
    assert!(mass["method"].as_str().is_some_and(|m| m.starts_with("clip retrieval")), "{mass}");

    // `n2p report` adds the latest run's provenance to the report page.
    d.cmd(&["report", "graphs/rgbd-mass.ron", "--out", "rep"]).ok().assert_stdout_has("rep/report.html");
    let page = d.read("rep/report.html");
    for needle in ["Run provenance", "clip_model", "Cached", "mode = \"retrieval\""] {
        assert!(page.contains(needle), "the report's provenance lacks {needle}");
    }
    assert!(d.read("rep/provenance.json").contains("\"node\": \"fuse\""));
}

#[test]
fn without_onnx_runtime_clip_nodes_fail_naming_the_variable() {
    let d = dir("no-ort");
    setup(&d, "rgbd-mass.ron");
    let r = rgbd_mass(&d, &[], false).expect_code(3);
    let failed: Vec<_> = r.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    assert!(!failed.is_empty() && failed.iter().all(|e| e["node"] == "fuse" || e["node"] == "names"), "{}", r.dump());
    let e = &failed[0];
    assert!(e["error"].as_str().is_some_and(|m| m.contains("ORT_DYLIB_PATH")), "{e}");
    assert!(e["help"].as_str().is_some_and(|m| m.contains("scripts/setup.sh")), "{e}");
    // What could be computed was kept: the proposals are cached for the next run.
    let next = rgbd_mass(&d, &[], true).ok();
    assert!(next.nodes_with("node_cached").contains(&"density".to_string()), "{}", next.dump());
}

#[test]
fn the_offline_fallback_is_labelled_in_its_result() {
    let d = dir("offline");
    setup(&d, "rgbd-mass.ron");
    d.create(
        "fallback.ron",
        r#"Graph(
    name: "fallback",
    nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "data/mug" }),
        Node(id: "points", kind: "depth_points", params: { "samples": 2000 }, inputs: { "scene": "load.scene" }),
        Node(id: "caption", kind: "caption", inputs: { "scene": "load.scene" }),
        Node(id: "density", kind: "propose_materials", params: { "property": "density" }, inputs: { "caption": "caption.caption" }),
        Node(id: "encoder", kind: "text_model"),
        Node(id: "field", kind: "caption_match", inputs: { "model": "encoder.model", "caption": "caption.caption", "materials": "density.materials", "points": "points.points" }),
    ],
    outputs: { "field": "field.field", "materials": "density.materials" },
)"#,
    );
    let r = d
        .cmd(&["graph", "run", "fallback.ron", "--json"])
        .env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
        .env("N2P_TEXT_MODEL", var("N2P_TEXT_MODEL"))
        .ok();
    assert!(r.stdout.contains("offline fallback") || r.stderr.contains("offline fallback"), "{}", r.dump());
    // The mug's caption names ceramic; the mixture must favour it.
    assert!(r.stdout.contains("matched `ceramic`") || r.stderr.contains("matched `ceramic`"), "{}", r.dump());
    // Without the text model the error says how to get it.
    let d2 = dir("offline-missing");
    setup(&d2, "rgbd-mass.ron");
    d2.create("fallback.ron", &d.read("fallback.ron"));
    d2.cmd(&["graph", "run", "fallback.ron"])
        .env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
        .expect_code(3)
        .assert_stderr_has("N2P_TEXT_MODEL");
}

#[test]
fn models_are_listed_with_their_state_and_unknown_names_are_errors() {
    let d = dir("models");
    let r = d.cmd(&["models", "list"]).env("N2P_MODELS", "store").ok();
    r.assert_stdout_has("ViT-B-16/datacomp_xl_s13b_b90k").assert_stdout_has("export only").assert_stdout_has("0/2 files");
    d.cmd(&["models", "path", "ViT-B-32/openai"]).env("N2P_MODELS", "store").ok().assert_stdout_has("ViT-B-32__openai");
    d.cmd(&["models", "fetch", "ViT-B-99"]).env("N2P_MODELS", "store").expect_code(1).assert_stderr_has("known models: ViT-B-16");
    d.cmd(&["models", "fetch", "ViT-B-16/datacomp_xl_s13b_b90k"])
        .env("N2P_MODELS", "store")
        .expect_code(1)
        .assert_stderr_has("export_open_clip.py");
}
