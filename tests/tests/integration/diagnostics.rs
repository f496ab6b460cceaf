//! Graph errors: every error at once, with file, line, column and span, rendered like rustc.
//! Expected output lives in `tests/tests/snapshots/`; `N2P_UPDATE_SNAPSHOTS=1` rewrites it.

use std::path::PathBuf;

use crate::dir;

fn snapshot(name: &str, actual: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots").join(format!("{name}.txt"));
    if std::env::var_os("N2P_UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, actual).expect("writing snapshot");
        return;
    }
    let expected = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("no snapshot {}; run with N2P_UPDATE_SNAPSHOTS=1 to create it", path.display()));
    assert_eq!(expected, actual, "snapshot {name} differs; rerun with N2P_UPDATE_SNAPSHOTS=1 if the change is intended");
}

fn fixture(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

fn check(name: &str, args: &[&str]) -> String {
    let d = dir(name);
    d.create(&format!("{name}.ron"), &fixture(&format!("{name}.ron")));
    let file = format!("{name}.ron");
    let mut all = vec!["graph", "check", file.as_str()];
    all.extend_from_slice(args);
    let r = d.cmd(&all).expect_code(2);
    assert!(r.stdout.is_empty(), "errors go to stderr{}", r.dump());
    r.stderr
}

#[test]
fn syntax_error_points_at_the_break() {
    snapshot("syntax", &check("syntax", &[]));
}

#[test]
fn every_semantic_error_is_reported_at_once() {
    let out = check("semantic", &[]);
    for code in ["E0003", "E0004", "E0005", "E0006", "E0007", "E0008", "E0009", "E0010", "E0011"] {
        assert!(out.contains(code), "missing {code} in\n{out}");
    }
    snapshot("semantic", &out);
}

#[test]
fn overrides_are_checked_with_their_own_spans() {
    snapshot("overrides", &check("overrides", &["--set", "iterashuns=5", "--set", "iterations=-1", "--set", "nope"]));
}

#[test]
fn structure_errors_suggest_fields() {
    snapshot("structure", &check("structure", &[]));
}

#[test]
fn a_missing_graph_file_is_a_graph_error() {
    let d = dir("missing");
    d.cmd(&["graph", "check", "nope.ron"]).expect_code(2).assert_stderr_has("cannot read graph file nope.ron");
}

#[test]
fn a_valid_graph_checks_clean() {
    let d = dir("valid");
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "a", kind: "text", params: { "text": "x" })])"#);
    d.cmd(&["graph", "check", "g.ron"]).ok().assert_stdout_has("ok: graph `g`");
}

/// Issue 19: a path given with `--set` is relative to the working directory, one written in the
/// graph to the graph's folder, an absolute one as it is; a missing one is explained by its rule.
#[test]
fn set_paths_follow_the_working_directory_and_graph_paths_the_graph() {
    let d = dir("path-rules");
    d.create(
        "graphs/g.ron",
        r#"Graph(name: "paths", params: { "file": Path(default: "in-graphs.txt") },
            nodes: [ Node(id: "read", kind: "read_file", params: { "path": Param("file") }) ], outputs: { "text": "read.text" })"#,
    );
    d.create("graphs/in-graphs.txt", "beside the graph");
    d.create("here.txt", "in the working directory");
    d.create("my data/spaced name.txt", "with spaces");
    d.create("work/sub/inner.txt", "down below");
    let text = |r: &n2p_tests::harness::Ran| d.cmd(&["cache", "cat", &crate::output_digest(r, "text")]).ok().stdout.trim().to_string();
    let read = |cwd: &str, set: Option<&str>| {
        let mut args = vec!["graph", "run", "--json"];
        let graph = d.root.join("graphs/g.ron").to_string_lossy().into_owned();
        args.push(&graph);
        let set_arg;
        if let Some(s) = set {
            set_arg = format!("file={s}");
            args.extend(["--set", set_arg.as_str()]);
        }
        let r = d.cmd(&args).current_dir(d.root.join(cwd)).ok();
        text(&r)
    };
    // The default, written in the graph: beside the graph, wherever n2p runs.
    assert_eq!(read("work/sub", None), "beside the graph");
    // --set: against the working directory.
    assert_eq!(read(".", Some("here.txt")), "in the working directory");
    assert_eq!(read(".", Some("./here.txt")), "in the working directory");
    assert_eq!(read("work", Some("../here.txt")), "in the working directory");
    assert_eq!(read("work", Some("sub/inner.txt")), "down below");
    assert_eq!(read(".", Some("my data/spaced name.txt")), "with spaces");
    let abs = d.root.join("work/sub/inner.txt").to_string_lossy().into_owned();
    assert_eq!(read("graphs", Some(&abs)), "down below");
    // A missing one says which rule placed it, in the run and in `graph explain`.
    let graph = d.root.join("graphs/g.ron").to_string_lossy().into_owned();
    let r = d.cmd(&["graph", "run", &graph, "--set", "file=data/mug"]).current_dir(d.root.join("work")).expect_code(3);
    let want =
        format!("`data/mug` from --set, resolved against the current directory: {} does not exist", d.root.join("work/data/mug").display());
    r.assert_stderr_has(&want);
    d.cmd(&["graph", "explain", &graph, "--set", "file=data/mug"]).current_dir(d.root.join("work")).ok().assert_stdout_has(&want);
    std::fs::remove_file(d.root.join("graphs/in-graphs.txt")).expect("rm");
    d.cmd(&["graph", "run", &graph])
        .expect_code(3)
        .assert_stderr_has("`in-graphs.txt` written in the graph, resolved against the graph file's folder");
}
