//! Volatile readers and sinks are skipped while the files they read or wrote are unchanged, and
//! run again when one changes, goes missing, is too new to trust, or moves.

use std::time::{Duration, SystemTime};

use n2p_tests::harness::Dir;

use crate::dir;

const GRAPH: &str = r#"Graph(
    name: "g",
    params: { "input": Path(default: "data/in.txt"), "out": Path(default: "out/shout.txt") },
    nodes: [
        Node(id: "load", kind: "read_file", params: { "path": Param("input") }),
        Node(id: "shout", kind: "upper", inputs: { "text": "load.text" }),
        Node(id: "save", kind: "write_text", params: { "path": Param("out") }, inputs: { "text": "shout.text" }),
    ],
)"#;

/// Writes `rel` and dates it a minute back, past the window where a fingerprint is not trusted.
fn old_file(d: &Dir, rel: &str, text: &str) {
    let p = d.create(rel, text);
    let past = SystemTime::now() - Duration::from_secs(60);
    std::fs::File::options().write(true).open(p).expect("open").set_modified(past).expect("mtime");
}

fn started(d: &Dir, args: &[&str]) -> Vec<String> {
    let mut all = vec!["graph", "run", "g.ron", "--json"];
    all.extend(args);
    d.cmd(&all).ok().nodes_with("node_started")
}

#[test]
fn a_reader_of_unchanged_files_is_skipped_and_a_change_or_rehash_runs_it() {
    let d = dir("fp-reader");
    d.create("g.ron", GRAPH);
    old_file(&d, "data/in.txt", "hello");
    assert_eq!(started(&d, &[]), ["load", "save", "shout"]);
    d.cmd(&["graph", "run", "g.ron"]).ok().assert_stderr_has("nothing to do: all 3 nodes cached");
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "-v"]).ok();
    assert_eq!(r.nodes_with("node_cached"), ["load", "save", "shout"]);
    // --rehash trusts no fingerprint; the content is the same, so the rest stays cached.
    assert_eq!(started(&d, &["--rehash"]), ["load", "save"]);
    // A changed file is read again.
    old_file(&d, "data/in.txt", "hello, world");
    assert_eq!(started(&d, &[]), ["load", "save", "shout"]);
    assert_eq!(d.read("out/shout.txt"), "HELLO, WORLD");
}

#[test]
fn a_file_modified_just_now_is_not_trusted() {
    let d = dir("fp-racy");
    d.create("g.ron", GRAPH);
    d.create("data/in.txt", "fresh");
    started(&d, &[]);
    // Written within the racy window: its fingerprint could hide a same-size rewrite.
    assert!(started(&d, &[]).contains(&"load".to_string()));
}

#[test]
fn a_sink_runs_again_when_its_file_is_removed_edited_or_moved() {
    let d = dir("fp-sink");
    d.create("g.ron", GRAPH);
    old_file(&d, "data/in.txt", "hello");
    started(&d, &[]);
    assert_eq!(started(&d, &[]), Vec::<String>::new());
    std::fs::remove_file(d.root.join("out/shout.txt")).expect("rm");
    assert_eq!(started(&d, &[]), ["save"], "a missing file is written again");
    assert_eq!(d.read("out/shout.txt"), "HELLO");
    d.create("out/shout.txt", "HELLX");
    assert_eq!(started(&d, &[]), ["save"], "an edited file is written again");
    assert_eq!(d.read("out/shout.txt"), "HELLO");
    assert_eq!(started(&d, &["--set", "out=elsewhere/x.txt"]), ["save"], "a new path is a new sink run");
    assert_eq!(d.read("elsewhere/x.txt"), "HELLO");
    assert_eq!(started(&d, &[]), Vec::<String>::new(), "the first path's file is still as it was left");
}
