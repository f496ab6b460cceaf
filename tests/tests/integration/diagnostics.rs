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
