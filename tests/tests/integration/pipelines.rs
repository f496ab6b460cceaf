//! The shipped mass pipelines through the CLI, on small synthetic scenes: CLIP through ONNX
//! Runtime (the random-weight test model), the offline fallback, incremental re-runs, and the
//! errors a machine without ONNX Runtime or models gets.

use n2p_tests::harness::{Dir, Ran};

use crate::{dir, output_json, repo};

fn var(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("{name} is not set: run the tests through scripts/test.sh (it sources scripts/setup.sh)"))
}

/// A small mug scene in `data/mug`, and a copy of the shipped graph with the graphs and parameter
/// files it uses (`graphs/lib/`).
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
    copy_shipped(d, graph);
}

/// A copy of the shipped graph `graphs/<graph>` with everything in `graphs/lib/` it may use.
fn copy_shipped(d: &Dir, graph: &str) {
    d.create(&format!("graphs/{graph}"), &std::fs::read_to_string(repo().join("graphs").join(graph)).expect("graph"));
    for entry in std::fs::read_dir(repo().join("graphs/lib")).expect("graphs/lib") {
        let path = entry.expect("entry").path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        d.create(&format!("graphs/lib/{name}"), &std::fs::read_to_string(&path).expect("a graphs/lib file"));
    }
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
        "scene=data/mug",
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

#[test]
fn rgbd_mass_runs_with_clip_then_reruns_only_what_an_edit_touches() {
    let d = dir("rgbd-mass");
    setup(&d, "rgbd-mass.ron");
    let first = rgbd_mass(&d, &[], true).ok();
    let mass = output_json(&d, &first, "mass");
    let (lo, hi) = (mass["low"].as_f64().expect("low"), mass["high"].as_f64().expect("high"));
    assert!(lo > 0.0 && hi >= lo && hi < 100.0, "mass range [{lo}, {hi}]{}", first.dump());
    assert!(mass["method"].as_str().is_some_and(|m| m.starts_with("clip kernel regression")), "{mass}");
    let metrics = output_json(&d, &first, "metrics");
    assert_eq!(metrics["count"], 1);
    // The physics export: the same mass in URDF, MJCF and USD, beside the points.
    let inertial = output_json(&d, &first, "inertial");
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
        again.nodes_with("node_started").iter().all(|n| ["recon/load", "clip", "export", "mass/report"].contains(&n.as_str())),
        "{:?}",
        again.nodes_with("node_started")
    );

    // A new density prompt re-runs the proposal; the offline knowledge base answers the same
    // dictionary, so early cutoff keeps everything downstream cached.
    // The sinks (report, export) wrote nothing new and their files are as they left them, so they
    // stay cached too; the loader runs only if the scene's files are too new to fingerprint.
    let edited = rgbd_mass(&d, &["--set", "density_prompt=List {k} materials of this object with densities in kg/m^3."], true).ok();
    let mut started: Vec<String> = edited.nodes_with("node_started").into_iter().filter(|n| n != "recon/load").collect();
    started.sort();
    assert_eq!(started, ["clip", "recon/materials/density"], "{}", edited.dump());

    // The retrieval ablation re-runs the regression and what depends on it; fusion stays cached.
    let ablation = rgbd_mass(&d, &["--set", "mode=retrieval"], true).ok();
    let started = ablation.nodes_with("node_started");
    for n in ["clip_field/field", "mass/mass", "score"] {
        assert!(started.contains(&n.to_string()), "{n} did not re-run: {started:?}");
    }
    // Named as the graph names them: each is cached, so a renamed node cannot pass unseen.
    let cached = ablation.nodes_with("node_cached");
    for n in ["clip_field/fuse", "clip_field/names", "source", "recon/dense", "recon/materials/density", "recon/materials/thickness"] {
        assert!(!started.contains(&n.to_string()) && cached.contains(&n.to_string()), "{n} re-ran or is not in the graph: {started:?}");
    }
    let mass = output_json(&d, &ablation, "mass");
    assert!(mass["method"].as_str().is_some_and(|m| m.starts_with("clip retrieval")), "{mass}");

    // `n2p report` adds the latest run's provenance to the report page.
    d.cmd(&["report", "graphs/rgbd-mass.ron", "--out", "rep"]).ok().assert_stdout_has("rep/report.html");
    let page = d.read("rep/report.html");
    for needle in ["Run provenance", "clip_model", "Cached", "mode = \"retrieval\""] {
        assert!(page.contains(needle), "the report's provenance lacks {needle}");
    }
    assert!(d.read("rep/provenance.json").contains("\"node\": \"clip_field/fuse\""));
}

#[test]
fn without_onnx_runtime_clip_nodes_fail_naming_the_variable() {
    let d = dir("no-ort");
    setup(&d, "rgbd-mass.ron");
    let r = rgbd_mass(&d, &[], false).expect_code(3);
    let failed: Vec<_> = r.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    assert!(!failed.is_empty() && failed.iter().all(|e| e["node"] == "clip_field/fuse" || e["node"] == "clip_field/names"), "{}", r.dump());
    let e = &failed[0];
    assert!(e["error"].as_str().is_some_and(|m| m.contains("ORT_DYLIB_PATH")), "{e}");
    assert!(e["help"].as_str().is_some_and(|m| m.contains("scripts/setup.sh")), "{e}");
    // What could be computed was kept: the proposals are cached for the next run.
    let next = rgbd_mass(&d, &[], true).ok();
    assert!(next.nodes_with("node_cached").contains(&"recon/materials/density".to_string()), "{}", next.dump());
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
    // At the fallback's own temperature (0.03) more sharply than at the property's (0.1, set for
    // CLIP's similarities), which gave a bottle captioned as HDPE only 43% on its best match.
    let share = |out: &str| -> f64 {
        let at = out.find("matched `ceramic` most (").map(|i| i + "matched `ceramic` most (".len());
        at.and_then(|i| out[i..].split('%').next()).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN)
    };
    d.create(
        "fallback-clip-t.ron",
        &d.read("fallback.ron")
            .replace(r#"kind: "caption_match", inputs"#, r#"kind: "caption_match", params: { "temperature": 0.1 }, inputs"#),
    );
    let at_clip_t = d
        .cmd(&["graph", "run", "fallback-clip-t.ron", "--json"])
        .env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
        .env("N2P_TEXT_MODEL", var("N2P_TEXT_MODEL"))
        .ok();
    let (own, clip_t) = (share(&format!("{}{}", r.stdout, r.stderr)), share(&format!("{}{}", at_clip_t.stdout, at_clip_t.stderr)));
    eprintln!("ceramic's share: {own}% at the fallback's temperature, {clip_t}% at 0.1");
    assert!(own >= 60.0 && own > clip_t + 10.0, "ceramic's share {own}% (at 0.1: {clip_t}%){}", at_clip_t.dump());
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

/// NeRF, point and CLIP settings that make the NeRF pipelines take seconds on a CI machine.
const SMALL_NERF: [&str; 18] = [
    "--set",
    "steps=40",
    "--set",
    "rays=512",
    "--set",
    "levels=6",
    "--set",
    "log2_table=12",
    "--set",
    "max_res=128",
    "--set",
    "hidden=16",
    "--set",
    "source_rays=2000",
    "--set",
    "dense_rays=8000",
    "--set",
    "patch=16",
];

fn with_clip(c: n2p_tests::harness::TestCommand) -> n2p_tests::harness::TestCommand {
    c.env("N2P_CLIP_VOCAB", var("N2P_CLIP_VOCAB")).env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
}

/// `graph run GRAPH --set INPUT` with the random test CLIP and the small NeRF, then `extra`.
fn small_cmd(d: &Dir, graph: &str, input: &str, extra: &[&str]) -> n2p_tests::harness::TestCommand {
    let model = format!("clip_model={}", var("N2P_TEST_CLIP"));
    let mut args = vec!["graph", "run", graph, "--set", input, "--set", &model];
    args.extend(SMALL_NERF);
    args.extend(extra);
    with_clip(d.cmd(&args))
}

/// [`small_cmd`] with `--json`, run to success.
fn small_run(d: &Dir, graph: &str, input: &str, extra: &[&str]) -> Ran {
    small_cmd(d, graph, input, &[&["--json"], extra].concat()).ok()
}

#[test]
fn the_mass_pipeline_runs_end_to_end_with_provenance_and_a_cached_second_run() {
    let d = dir("mass-e2e");
    setup(&d, "mass.ron");
    let run = |extra: &[&str]| small_run(&d, "graphs/mass.ron", "scene=data/mug", extra);
    let first = run(&[]);
    let mass = output_json(&d, &first, "mass");
    let (lo, hi) = (mass["low"].as_f64().expect("low"), mass["high"].as_f64().expect("high"));
    assert!(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi, "mass range [{lo}, {hi}]{}", first.dump());
    let metrics = output_json(&d, &first, "metrics");
    let predicted = metrics["objects"][0]["predicted"].as_f64().expect("predicted");
    assert!(
        lo.max(0.01) <= predicted + 1e-12 && predicted <= hi.max(0.01) + 1e-12,
        "the point estimate {predicted} lies in its range [{lo}, {hi}]"
    );
    assert_eq!(metrics["count"], 1, "{metrics}");
    assert!((metrics["objects"][0]["truth"].as_f64().expect("truth") - 0.4173).abs() < 1e-3, "{metrics}");

    // Recorded with provenance: the report names the run's mass node with the digest it produced.
    d.cmd(&["report", "graphs/mass.ron", "--out", "rep"]).ok();
    let prov: serde_json::Value = serde_json::from_str(&d.read("rep/provenance.json")).expect("provenance JSON");
    let node = prov["nodes"].as_array().expect("nodes").iter().find(|n| n["node"] == "mass/mass").cloned().expect("the mass node");
    let produced = first.summary()["outputs"]["mass"][0].clone();
    assert!(node.to_string().contains(produced.as_str().expect("digest")), "{node} lacks {produced}");
    assert!(d.read("rep/report.html").contains("Run provenance"));

    // The second run is fully cached: the model resolver looks at the world again (the scene's
    // loader too while its files are too new to fingerprint); the sinks' files are as they were.
    let again = run(&[]);
    let mut started: Vec<String> = again.nodes_with("node_started").into_iter().filter(|n| n != "photos/nerf/load").collect();
    started.sort();
    assert_eq!(started, ["clip"], "{}", again.dump());
    assert_eq!(again.summary()["outputs"]["mass"], first.summary()["outputs"]["mass"]);

    // Sampling invariance (issue 16): half and double the dense rays (the NeRF is reused) change
    // the volumetric mass by under 5%; the paper's cuboids are reported, not asserted.
    let mass_at = |rays: u32, method: &str| {
        let (rays, method) = (format!("dense_rays={rays}"), format!("method={method}"));
        let r = small_run(&d, "graphs/mass.ron", "scene=data/mug", &["--set", &rays, "--set", &method]);
        let m = output_json(&d, &r, "mass");
        0.5 * (m["low"].as_f64().expect("low") + m["high"].as_f64().expect("high"))
    };
    let volumetric = [mass_at(4000, "volumetric"), mass_at(8000, "volumetric"), mass_at(16000, "volumetric")];
    let cuboids = [mass_at(4000, "cuboids"), mass_at(8000, "cuboids"), mass_at(16000, "cuboids")];
    eprintln!("dense rays 4000/8000/16000: volumetric {volumetric:?} kg, cuboids {cuboids:?} kg");
    assert!((volumetric[1] - predicted).abs() < 1e-9 * predicted, "the default is volumetric");
    for other in [volumetric[0], volumetric[2]] {
        assert!((other / volumetric[1] - 1.0).abs() < 0.05, "volumetric {volumetric:?}, cuboids {cuboids:?}");
    }

    // Grid-cell invariance from a NeRF (issue 27): halving the solid grid's cell (the NeRF and
    // its depth are reused) moves the mass by under 5% with each cell's depth measured from the
    // surface mesh (the NeRF graphs' default); the fused distance's depth is reported.
    let mass_with = |cell: f64, depth: &str| {
        let (cell, depth) = (format!("grid_cell={cell}"), format!("cell_depth={depth}"));
        let r = small_run(&d, "graphs/mass.ron", "scene=data/mug", &["--set", &cell, "--set", &depth]);
        let m = output_json(&d, &r, "mass");
        0.5 * (m["low"].as_f64().expect("low") + m["high"].as_f64().expect("high"))
    };
    let surface = [mass_with(1.0 / 128.0, "surface"), mass_with(1.0 / 256.0, "surface")];
    let fused = [mass_with(1.0 / 128.0, "fused"), mass_with(1.0 / 256.0, "fused")];
    eprintln!("grid cell 1/128 and 1/256 from a NeRF: surface depth {surface:?} kg, fused depth {fused:?} kg");
    assert!((surface[0] - predicted).abs() < 1e-9 * predicted, "the default is the surface's depth at 1/128");
    assert!((surface[1] / surface[0] - 1.0).abs() < 0.05, "halving the cell moved the mass: {surface:?} (fused {fused:?})");
}

#[test]
fn abo500_runs_over_a_synthetic_dataset_with_a_report_per_scene() {
    let d = dir("abo500-e2e");
    let scenes = ["mug", "plastic_box"].map(|s| repo().join(format!("graphs/scenes/{s}.ron")).to_string_lossy().into_owned());
    let mut args = vec!["scene", "dataset"];
    args.extend(scenes.iter().map(String::as_str));
    args.extend(["--out", "data/synth", "--views", "8", "--size", "64"]);
    d.cmd(&args).ok().assert_stdout_has("MUG_SYN").assert_stdout_has("PLASTICBOX_SYN");
    copy_shipped(&d, "abo500.ron");
    let run = |extra: &[&str]| small_run(&d, "graphs/abo500.ron", "dataset=data/synth", extra);
    let first = run(&[]);
    let metrics = output_json(&d, &first, "metrics");
    assert_eq!(metrics["count"], 2, "{metrics}");
    for o in metrics["objects"].as_array().expect("objects") {
        assert!(o["predicted"].as_f64().is_some_and(f64::is_finite) && o["alde"].as_f64().is_some_and(f64::is_finite), "{o}");
    }
    let table = d.cmd(&["cache", "cat", first.summary()["outputs"]["table"][0].as_str().expect("table")]).ok().stdout;
    assert!(table.contains("\"MUG_SYN\",0.417") && table.contains("mean (2 objects)"), "{table}");
    // A report page per scene, linked from the summary page.
    let summary = d.read("out/abo500/summary.html");
    for scene in ["MUG_SYN", "PLASTICBOX_SYN"] {
        assert!(summary.contains(&format!("<a href=\"{scene}/report.html\">{scene}</a>")), "{summary}");
        let page = d.read(&format!("out/abo500/{scene}/report.html"));
        assert!(page.contains("<h2>Results</h2>") && page.contains("filtered_product_weights.json"), "{scene}'s report");
    }
    // `n2p report` writes the pages in the layout the summary links to.
    d.cmd(&["report", "graphs/abo500.ron", "--out", "rep"]).ok().assert_stdout_has("rep/MUG_SYN/report.html");
    assert!(d.read("rep/summary.html").contains("Run provenance"));

    // A new density prompt re-runs the two proposals and nothing else the knowledge base answers the same.
    let edited = run(&["--set", "density_prompt=List {k} materials of this object with densities in kg/m^3."]);
    let mut started: Vec<String> =
        edited.nodes_with("node_started").into_iter().filter(|n| !n.ends_with("/load") && !n.ends_with("report")).collect();
    started.sort();
    assert_eq!(
        started,
        ["clip", "each/MUG_SYN/recon/materials/density", "each/PLASTICBOX_SYN/recon/materials/density"],
        "{}",
        edited.dump()
    );

    // A scene without a weight is listed, not evaluated; the others still are.
    d.create("data/synth/filtered_product_weights.json", r#"{"MUG": 0.4173479689633737}"#);
    let partial = run(&[]);
    let metrics = output_json(&d, &partial, "metrics");
    assert_eq!(metrics["count"], 1, "{metrics}");
    assert_eq!(metrics["skipped"][0]["object"], "PLASTICBOX_SYN", "{metrics}");
    assert!(d.read("out/abo500/summary.html").contains("Not evaluated"));
    let text = small_cmd(&d, "graphs/abo500.ron", "dataset=data/synth", &[]).ok();
    text.assert_stdout_has("over 1 object (1 object without ground truth skipped)");
}

/// Friction per point on a two-material synthetic table, scored against its per-point truth by
/// PRA (the paper's metric for friction and hardness); a scene without that truth is not scored.
#[test]
fn per_point_properties_are_scored_by_pra_against_synthetic_truth() {
    let d = dir("pra");
    let desc = repo().join("graphs/scenes/table.ron").to_string_lossy().into_owned();
    d.cmd(&["scene", "synth", &desc, "--out", "data/table", "--views", "8", "--size", "96"]).ok();
    let graph = |scene: &str| {
        format!(
            r#"Graph(name: "friction-points", params: {{ "model": Str(default: "") }}, nodes: [
        Node(id: "load", kind: "load_scene", params: {{ "path": "{scene}" }}),
        Node(id: "source", kind: "depth_points", params: {{ "samples": 3000 }}, inputs: {{ "scene": "load.scene" }}),
        Node(id: "caption", kind: "caption", inputs: {{ "scene": "load.scene" }}),
        Node(id: "friction", kind: "propose_materials", params: {{ "property": "friction" }}, inputs: {{ "caption": "caption.caption" }}),
        Node(id: "clip", kind: "clip_model", params: {{ "model": Param("model") }}),
        Node(id: "fuse", kind: "fuse_clip", params: {{ "patch": 16 }}, inputs: {{ "model": "clip.model", "scene": "load.scene", "points": "source.points", "depths": "source.depths" }}),
        Node(id: "names", kind: "clip_text", inputs: {{ "model": "clip.model", "materials": "friction.materials" }}),
        Node(id: "field", kind: "regress", inputs: {{ "features": "fuse.features", "text": "names.text", "materials": "friction.materials" }}),
        Node(id: "score", kind: "evaluate_points", inputs: {{ "field": "field.field", "scene": "load.scene" }}),
    ], outputs: {{ "pra": "score.metrics" }})"#
        )
    };
    d.create("g.ron", &graph("data/table"));
    let model = format!("model={}", var("N2P_TEST_CLIP"));
    let r = with_clip(d.cmd(&["graph", "run", "g.ron", "--json", "--set", &model])).ok();
    let m = output_json(&d, &r, "pra");
    assert_eq!(m["property"], "friction", "{m}");
    let (count, unmatched) = (m["count"].as_u64().expect("count"), m["unmatched"].as_u64().expect("unmatched"));
    assert!(count > 100 && count > 4 * unmatched, "most true points lie on the sampled surface: {m}");
    let pra = m["pra"].as_f64().expect("wood and steel differ in friction, so PRA is defined");
    assert!((0.0..=1.0).contains(&pra), "{m}");
    assert!(m["mean_abs_error"].as_f64().is_some_and(|e| e.is_finite() && e >= 0.0), "{m}");
    with_clip(d.cmd(&["graph", "run", "g.ron", "--set", &model])).ok().assert_stdout_has("  pra: PRA ");

    // Without per-point truth (here: no ground_truth.json at all) the score is absent, not an error.
    std::fs::remove_file(d.root.join("data/table/ground_truth.json")).expect("remove truth");
    std::fs::write(
        d.root.join("data/table/metadata.json"),
        r#"{"description": "a small side table with a wooden top and four thin steel legs"}"#,
    )
    .expect("metadata");
    let r = with_clip(d.cmd(&["graph", "run", "g.ron", "--set", &model])).ok();
    r.assert_stdout_has("  pra: not known (scene `table` has no per-point friction truth)");
}

/// An edit of a built-in prompt in the code (the test binary appends text to it, as a rebuilt n2p
/// would hold) re-runs exactly the nodes that send that prompt; the offline knowledge base
/// answers the same dictionary, so early cutoff keeps everything downstream cached. Before the
/// prompt entered the key, such an edit re-ran nothing until someone bumped the kind's version.
#[test]
fn editing_a_built_in_prompt_reruns_exactly_the_nodes_that_send_it() {
    let d = dir("prompt-edit");
    setup(&d, "materials.ron");
    let run = |edit: Option<&str>| {
        let mut c = d.cmd(&["graph", "run", "graphs/materials.ron", "--json", "--set", "scene=data/mug"]);
        if let Some(e) = edit {
            c = c.env("N2P_TEST_PROMPT_EDIT", e);
        }
        c.ok()
    };
    let first = run(None);
    assert_eq!(
        first.nodes_with("node_started"),
        ["load", "materials/caption", "materials/density", "materials/thickness"],
        "{}",
        first.dump()
    );
    assert_eq!(run(None).nodes_with("node_started"), ["load"]);

    let density = run(Some("density: Answer in kg/m^3."));
    assert_eq!(density.nodes_with("node_started"), ["load", "materials/density"], "{}", density.dump());
    assert_eq!(density.nodes_with("node_cached"), ["materials/caption", "materials/thickness"], "{}", density.dump());
    let explain =
        d.cmd(&["graph", "explain", "graphs/materials.ron", "--set", "scene=data/mug"]).env("N2P_TEST_PROMPT_EDIT", "density: Other.").ok();
    assert!(explain.stdout.contains("the prompt sent changed"), "{}", explain.dump());

    // Back to the compiled-in density prompt (its first result is still cached), thickness edited.
    let thickness = run(Some("thickness: Answer in cm."));
    assert_eq!(thickness.nodes_with("node_started"), ["load", "materials/thickness"], "{}", thickness.dump());
    // The friction prompt is sent by no node of this graph: nothing but the volatile load re-runs.
    assert_eq!(run(Some("friction: Be brief.")).nodes_with("node_started"), ["load"]);
}

/// The mass benchmark in miniature (issue 27): generated objects, each in its own split, through
/// the exact-depth batch graph; the metrics carry the ranges' coverage and interval score, and
/// each object's geometry errors against the generator's truth.
#[test]
fn generated_objects_are_scored_with_their_geometry_errors() {
    let d = dir("generated-benchmark");
    d.cmd(&["scene", "generate", "--out", "data/gen", "--count", "4", "--object-seed", "7", "--views", "10", "--size", "64"])
        .ok()
        .assert_stdout_has("wrote 4 scenes");
    let splits: serde_json::Value = serde_json::from_str(&d.read("data/gen/splits.json")).expect("splits.json");
    let split = ["train", "val", "test"].into_iter().max_by_key(|s| splits[*s].as_array().map_or(0, Vec::len)).expect("a split");
    let n = splits[split].as_array().map_or(0, Vec::len);
    copy_shipped(&d, "abo500-rgbd-offline.ron");
    let split_arg = format!("split={split}");
    let run = d
        .cmd(&["graph", "run", "graphs/abo500-rgbd-offline.ron", "--json", "--set", "dataset=data/gen", "--set", &split_arg])
        .env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
        .env("N2P_TEXT_MODEL", var("N2P_TEXT_MODEL"))
        .ok();
    let metrics = output_json(&d, &run, "metrics");
    assert_eq!(metrics["count"], n, "{metrics}");
    assert!(metrics["coverage"].as_f64().is_some_and(|c| (0.0..=1.0).contains(&c)), "{metrics}");
    assert!(metrics["interval_score"].as_f64().is_some_and(|s| s >= metrics["log10_width"].as_f64().expect("width")), "{metrics}");
    assert_eq!(metrics["geometry"]["count"], n, "every generated object has its geometry truth: {metrics}");
    // Every object has finite geometry errors; from exact depth at 64 px the median surface is
    // near the truth. (A deep, narrow vessel's unseen bowl is filled, so its enclosed volume can
    // be far over: that is reported, not bounded here.)
    let mut area: Vec<f64> = Vec::new();
    for o in metrics["objects"].as_array().expect("objects") {
        let g = &o["geometry"];
        for key in ["area_error", "enclosed_volume_error", "material_volume_error"] {
            assert!(g[key].as_f64().is_some_and(|e| e.is_finite() && e > -1.0), "{key} of {}: {o}", o["object"]);
        }
        assert!(g["geometry_mass_ratio"].as_f64().is_some_and(|r| r > 0.0), "{o}");
        area.push(g["area_error"].as_f64().unwrap_or(f64::NAN).abs());
    }
    area.sort_by(f64::total_cmp);
    let median = area[area.len() / 2];
    assert!(median < 0.25, "median |area error| {median} over {area:?}");
    assert!(
        (metrics["geometry"]["median_abs_area_error"].as_f64().expect("median") - median).abs() < 1e-12 || area.len().is_multiple_of(2),
        "{metrics}"
    );
    let table = d.cmd(&["cache", "cat", run.summary()["outputs"]["table"][0].as_str().expect("table")]).ok().stdout;
    assert!(table.lines().next().is_some_and(|h| h.contains("covered") && h.contains("geometry_mass_ratio")), "{table}");
}
