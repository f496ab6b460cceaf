//! Graphs that use graphs (issue 29, part 1): `Use(..)` inlines another graph file under the
//! use's id, its parameters bound from the use, the caller's by name or `--set <use>.<name>`, its
//! inputs wired; `params_from` shares parameter declarations; errors point into the file where
//! they are, with the chain of uses.

use crate::{dir, output_digest};
use n2p_tests::harness::Dir;

/// `lib/shout.ron`: a text (its `text` parameter) upper-cased, with an optional suffix input.
const SHOUT: &str = r#"Graph(
    name: "shout",
    params: { "text": Str(default: "from the library"), "sep": Str(default: "") },
    inputs: { "suffix": Input(artifact: "text", doc: "appended", optional: true) },
    nodes: [
        Node(id: "say", kind: "text", params: { "text": Param("text") }),
        Node(id: "loud", kind: "upper", inputs: { "text": "say.text" }),
        Node(id: "joined", kind: "concat", params: { "sep": Param("sep") }, inputs: { "parts": ["loud.text", "inputs.suffix"] }),
    ],
    outputs: { "loud": "joined.text" },
)"#;

fn text_of(d: &Dir, r: &n2p_tests::harness::Ran, output: &str) -> String {
    d.cmd(&["cache", "cat", &output_digest(r, output)]).ok().stdout
}

#[test]
fn a_used_graph_runs_under_its_id_with_the_callers_parameters_by_name_and_set_paths() {
    let d = dir("use-basic");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", params: { "text": Str(default: "from the caller") },
            nodes: [ Use(id: "s", graph: "lib/shout.ron") ], outputs: { "out": "s.loud" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "FROM THE CALLER", "the caller's `text` is taken by name{}", r.dump());
    assert_eq!(r.nodes_with("node_started"), ["s/joined", "s/loud", "s/say"], "nested nodes are named by path");
    // `--set s.text` reaches the used graph's own parameter, over the caller's.
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--set", "s.text=set by path"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "SET BY PATH");
    // A misspelt path is refused with a suggestion.
    d.cmd(&["graph", "check", "graphs/main.ron", "--set", "s.txt=x"]).expect_code(2).assert_stderr_has("did you mean `s.text`?");
    // `graph params` lists what --set reaches; `graph plan` names the nested nodes.
    d.cmd(&["graph", "params", "graphs/main.ron"]).ok().assert_stdout_has("text").assert_stdout_has("sep");
    d.cmd(&["graph", "plan", "graphs/main.ron"]).ok().assert_stdout_has("s/loud");
}

#[test]
fn a_parameter_the_caller_does_not_declare_is_set_by_name_and_the_uses_binding_wins_over_it() {
    let d = dir("use-bind");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", nodes: [
            Use(id: "a", graph: "lib/shout.ron"),
            Use(id: "b", graph: "lib/shout.ron", params: { "text": "bound" }),
        ], outputs: { "a": "a.loud", "b": "b.loud" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--set", "text=flat"]).ok();
    assert_eq!(text_of(&d, &r, "a"), "FLAT", "--set text reaches a used graph's `text` when nothing binds it");
    assert_eq!(text_of(&d, &r, "b"), "BOUND", "the use's own binding wins over a --set by name");
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--set", "b.text=by path"]).ok();
    assert_eq!(text_of(&d, &r, "b"), "BY PATH", "--set b.text wins over the binding");
    assert_eq!(text_of(&d, &r, "a"), "FROM THE LIBRARY", "without --set, the used file's default");
}

/// Refactoring into graphs that use graphs re-runs nothing: the inlined nodes' keys are the flat
/// graph's (the optional `suffix` left unwired leaves `joined`'s list with one entry, as the flat
/// graph's).
#[test]
fn the_same_nodes_inlined_from_a_used_graph_are_cache_hits_of_the_flat_graph() {
    let d = dir("use-keys");
    d.create(
        "graphs/flat.ron",
        r#"Graph(name: "flat", nodes: [
            Node(id: "say", kind: "text", params: { "text": "same" }),
            Node(id: "loud", kind: "upper", inputs: { "text": "say.text" }),
            Node(id: "joined", kind: "concat", params: { "sep": "" }, inputs: { "parts": ["loud.text"] }),
        ], outputs: { "out": "joined.text" })"#,
    );
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/used.ron",
        r#"Graph(name: "used", nodes: [ Use(id: "s", graph: "lib/shout.ron", params: { "text": "same" }) ], outputs: { "out": "s.loud" })"#,
    );
    let flat = d.cmd(&["graph", "run", "--json", "graphs/flat.ron"]).ok();
    let used = d.cmd(&["graph", "run", "--json", "graphs/used.ron"]).ok();
    assert!(used.nodes_with("node_started").is_empty(), "every inlined node is a hit of the flat graph's{}", used.dump());
    assert_eq!(output_digest(&flat, "out"), output_digest(&used, "out"));
}

#[test]
fn inputs_are_wired_from_the_caller_and_checked() {
    let d = dir("use-inputs");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", nodes: [
            Node(id: "tail", kind: "text", params: { "text": "!" }),
            Use(id: "s", graph: "lib/shout.ron", params: { "text": "hey" }, inputs: { "suffix": "tail.text" }),
        ], outputs: { "out": "s.loud" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "HEY!");
    d.create(
        "graphs/bad.ron",
        r#"Graph(name: "bad", nodes: [
            Node(id: "tail", kind: "text", params: { "text": "!" }),
            Use(id: "s", graph: "lib/shout.ron", inputs: { "sufix": "tail.text" }),
            Use(id: "t", graph: "lib/needs.ron"),
        ], outputs: { "out": "s.loudd" })"#,
    );
    d.create(
        "graphs/lib/needs.ron",
        r#"Graph(name: "needs", inputs: { "text": Input(artifact: "text") },
            nodes: [ Node(id: "u", kind: "upper", inputs: { "text": "inputs.text" }) ], outputs: { "out": "u.text" })"#,
    );
    let r = d.cmd(&["graph", "check", "graphs/bad.ron"]).expect_code(2);
    r.assert_stderr_has("has no input `sufix`")
        .assert_stderr_has("did you mean `suffix`?")
        .assert_stderr_has("`t` is missing the input `text` of `lib/needs.ron`")
        .assert_stderr_has("graph `shout` has no output `loudd`");
    // A graph that takes inputs cannot run alone.
    d.cmd(&["graph", "check", "graphs/lib/needs.ron"]).expect_code(2).assert_stderr_has("error[E0015]");
}

#[test]
fn an_error_in_a_used_file_points_into_it_with_the_chain_of_uses() {
    let d = dir("use-errors");
    d.create(
        "graphs/lib/inner.ron",
        r#"Graph(name: "inner", nodes: [ Node(id: "u", kind: "upper", inputs: { "text": "nope.text" }) ], outputs: { "out": "u.text" })"#,
    );
    d.create("graphs/lib/middle.ron", r#"Graph(name: "middle", nodes: [ Use(id: "i", graph: "inner.ron") ], outputs: { "out": "i.out" })"#);
    d.create("graphs/main.ron", r#"Graph(name: "main", nodes: [ Use(id: "m", graph: "lib/middle.ron") ], outputs: { "out": "m.out" })"#);
    let r = d.cmd(&["graph", "check", "graphs/main.ron"]).expect_code(2);
    r.assert_stderr_has("error[E0007]: no node `nope`")
        .assert_stderr_has("graphs/lib/inner.ron:1:")
        .assert_stderr_has("`inner.ron` is used here as `i`")
        .assert_stderr_has("graphs/lib/middle.ron:1:")
        .assert_stderr_has("`lib/middle.ron` is used here as `m`")
        .assert_stderr_has("graphs/main.ron:1:");
    // A file that is not there is named with the folder it was looked for in.
    d.create("graphs/gone.ron", r#"Graph(name: "gone", nodes: [ Use(id: "x", graph: "lib/none.ron") ])"#);
    d.cmd(&["graph", "check", "graphs/gone.ron"]).expect_code(2).assert_stderr_has("cannot read the graph file `lib/none.ron`");
}

#[test]
fn graph_files_that_use_each_other_are_refused_with_their_own_code() {
    let d = dir("use-cycle");
    d.create("graphs/lib/a.ron", r#"Graph(name: "a", nodes: [ Use(id: "b", graph: "b.ron") ])"#);
    d.create("graphs/lib/b.ron", r#"Graph(name: "b", nodes: [ Use(id: "a", graph: "../lib/a.ron") ])"#);
    d.create("graphs/main.ron", r#"Graph(name: "main", nodes: [ Use(id: "x", graph: "lib/a.ron") ])"#);
    let r = d.cmd(&["graph", "check", "graphs/main.ron"]).expect_code(2);
    r.assert_stderr_has("error[E0016]: graph files use each other in a cycle")
        .assert_stderr_has("graphs/lib/a.ron -> graphs/lib/b.ron -> graphs/lib/a.ron");
    d.create("graphs/self.ron", r#"Graph(name: "self", nodes: [ Use(id: "me", graph: "self.ron") ])"#);
    d.cmd(&["graph", "check", "graphs/self.ron"]).expect_code(2).assert_stderr_has("error[E0016]");
}

#[test]
fn shared_parameter_declarations_are_declared_once_and_the_graphs_own_win() {
    let d = dir("params-from");
    d.create(
        "graphs/lib/common.ron",
        r#"Params(doc: "shared", params: { "text": Str(default: "shared default"), "sep": Str(default: "-") })"#,
    );
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", params_from: ["lib/common.ron"], params: { "sep": Str(default: "+") },
            nodes: [
                Node(id: "a", kind: "text", params: { "text": Param("text") }),
                Node(id: "b", kind: "text", params: { "text": Param("sep") }),
                Node(id: "j", kind: "concat", params: { "sep": "" }, inputs: { "parts": ["a.text", "b.text"] }),
            ], outputs: { "out": "j.text" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "shared default+", "the shared default, and the graph's own `sep` over the shared one");
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--set", "text=set"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "set+");
    d.create("graphs/broken.ron", r#"Graph(name: "broken", params_from: ["lib/missing.ron"])"#);
    d.cmd(&["graph", "check", "graphs/broken.ron"]).expect_code(2).assert_stderr_has("cannot read the parameter file `lib/missing.ron`");
}

#[test]
fn a_use_inside_a_foreach_makes_one_instance_per_item() {
    let d = dir("use-foreach");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", foreach: [
            ForEach(id: "each", over: Items(["x", "y"]), var: "item", nodes: [ Use(id: "s", graph: "lib/shout.ron", params: { "text": Param("item") }) ]),
        ], nodes: [ Node(id: "all", kind: "concat", inputs: { "parts": "each.s.loud" }) ], outputs: { "all": "all.text" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron"]).ok();
    assert_eq!(text_of(&d, &r, "all"), "X,Y");
    assert!(r.nodes_with("node_started").contains(&"each/y/s/loud".to_string()), "{}", r.dump());
}

/// Regression: a parameter given twice with `--set` takes the last value; the earlier one was
/// reported as an unknown parameter once overrides were taken graph by graph.
#[test]
fn a_parameter_set_twice_takes_the_last_value() {
    let d = dir("set-twice");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create("graphs/main.ron", r#"Graph(name: "main", nodes: [ Use(id: "s", graph: "lib/shout.ron") ], outputs: { "out": "s.loud" })"#);
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--set", "text=first", "--set", "text=second"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "SECOND");
}

/// `--refresh` takes a node's id, its last segments, or a use's id for every node inlined there.
#[test]
fn refresh_by_a_uses_id_reruns_every_node_inlined_there() {
    let d = dir("use-refresh");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create(
        "graphs/main.ron",
        r#"Graph(name: "main", nodes: [ Use(id: "s", graph: "lib/shout.ron"), Node(id: "other", kind: "text", params: { "text": "x" }) ],
            outputs: { "out": "s.loud", "other": "other.text" })"#,
    );
    d.cmd(&["graph", "run", "--json", "graphs/main.ron"]).ok();
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--refresh", "s"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["s/joined", "s/loud", "s/say"], "{}", r.dump());
    let r = d.cmd(&["graph", "run", "--json", "graphs/main.ron", "--refresh", "loud"]).ok();
    assert_eq!(r.nodes_with("node_started"), ["s/loud"], "{}", r.dump());
}

/// `lib/quiet.ron`: the same interface as `lib/shout.ron` (a `text` parameter, a `loud` output),
/// another body: the text joined with itself.
const QUIET: &str = r#"Graph(
    name: "quiet",
    params: { "text": Str(default: "from the quiet library") },
    nodes: [
        Node(id: "say", kind: "text", params: { "text": Param("text") }),
        Node(id: "twice", kind: "concat", params: { "sep": "+" }, inputs: { "parts": ["say.text", "say.text"] }),
    ],
    outputs: { "loud": "twice.text" },
)"#;

/// `lib/stage.ron`: a graph that takes a graph (`stage`, by default `shout.ron`) and uses it.
const STAGE: &str = r#"Graph(
    name: "stage",
    graphs: { "stage": GraphArg(doc: "what says the text: takes `text`, outputs `loud`", default: "shout.ron") },
    nodes: [ Use(id: "inner", graph: Arg("stage"), params: { "text": "staged" }) ],
    outputs: { "out": "inner.loud" },
)"#;

/// Graph arguments (issue 29, part 1): a graph names a used file as `Arg("name")`, and the graph
/// that uses it chooses the file (`graphs: { "name": "file.ron" }`), or passes its own argument
/// on; nodes are named by the use path as for any use, and the keys are those of the file used
/// directly.
#[test]
fn a_graph_argument_chooses_the_used_file_binds_through_uses_and_keeps_the_keys() {
    let d = dir("graph-args");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create("graphs/lib/quiet.ron", QUIET);
    d.create("graphs/lib/stage.ron", STAGE);
    // The default, relative to the declaring file's folder.
    d.create(
        "graphs/default.ron",
        r#"Graph(name: "default", nodes: [ Use(id: "s", graph: "lib/stage.ron") ], outputs: { "out": "s.out" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/default.ron"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "STAGED", "{}", r.dump());
    // Bound by the use, relative to the using file's folder.
    d.create(
        "graphs/bound.ron",
        r#"Graph(name: "bound", nodes: [ Use(id: "s", graph: "lib/stage.ron", graphs: { "stage": "lib/quiet.ron" }) ], outputs: { "out": "s.out" })"#,
    );
    let r = d.cmd(&["graph", "run", "--json", "graphs/bound.ron"]).ok();
    assert_eq!(text_of(&d, &r, "out"), "staged+staged");
    assert_eq!(r.nodes_with("node_started"), ["s/inner/twice"], "`say` is the default run's, cached; nodes named by path{}", r.dump());
    // Passed on: a graph's own argument bound to a graph it uses.
    d.create(
        "graphs/lib/outer.ron",
        r#"Graph(name: "outer", graphs: { "voice": GraphArg(doc: "passed on") },
            nodes: [ Use(id: "st", graph: "stage.ron", graphs: { "stage": Arg("voice") }) ], outputs: { "out": "st.out" })"#,
    );
    d.create(
        "graphs/passed.ron",
        r#"Graph(name: "passed", nodes: [ Use(id: "o", graph: "lib/outer.ron", graphs: { "voice": "lib/quiet.ron" }) ], outputs: { "out": "o.out" })"#,
    );
    let passed = d.cmd(&["graph", "run", "--json", "graphs/passed.ron"]).ok();
    assert_eq!(text_of(&d, &passed, "out"), "staged+staged");
    assert!(passed.nodes_with("node_started").is_empty(), "the same nodes as `bound.ron`'s, so cache hits{}", passed.dump());
    // The same nodes used directly have the same keys: nothing re-runs.
    d.create(
        "graphs/direct.ron",
        r#"Graph(name: "direct", nodes: [ Use(id: "q", graph: "lib/quiet.ron", params: { "text": "staged" }) ], outputs: { "out": "q.loud" })"#,
    );
    let direct = d.cmd(&["graph", "run", "--json", "graphs/direct.ron"]).ok();
    assert!(direct.nodes_with("node_started").is_empty(), "{}", direct.dump());
    assert_eq!(output_digest(&direct, "out"), output_digest(&passed, "out"));
    d.cmd(&["graph", "plan", "graphs/passed.ron"]).ok().assert_stdout_has("o/st/inner/twice");
    // `graph params` lists each argument by its use path with the file bound to it.
    d.cmd(&["graph", "params", "graphs/passed.ron"])
        .ok()
        .assert_stdout_has("o.voice     graph = graphs/lib/quiet.ron  [graphs/lib/outer.ron]")
        .assert_stdout_has("o.st.stage  graph = graphs/lib/quiet.ron  [graphs/lib/stage.ron]");
}

/// `graphs/<name>.ron` holding `graph` is refused by `graph check` with every one of `messages`.
fn refused(d: &Dir, name: &str, graph: &str, messages: &[&str]) {
    let path = format!("graphs/{name}.ron");
    d.create(&path, graph);
    let r = d.cmd(&["graph", "check", &path]).expect_code(2);
    for m in messages {
        r.assert_stderr_has(m);
    }
}

#[test]
fn graph_arguments_that_are_unknown_unbound_or_circular_are_refused() {
    let d = dir("graph-args-errors");
    d.create("graphs/lib/shout.ron", SHOUT);
    d.create("graphs/lib/stage.ron", STAGE);
    // A binding the used file does not declare, with a suggestion.
    refused(
        &d,
        "unknown",
        r#"Graph(name: "unknown", nodes: [ Use(id: "s", graph: "lib/stage.ron", graphs: { "stag": "lib/shout.ron" }) ])"#,
        &["error[E0017]: the graph `lib/stage.ron` takes no graph argument `stag`", "did you mean `stage`?"],
    );
    // `Arg` of a name the file does not declare: the file's own error.
    refused(
        &d,
        "undeclared",
        r#"Graph(name: "undeclared", nodes: [ Use(id: "s", graph: Arg("stage")) ])"#,
        &["error[E0017]: `stage` is not a graph argument of this file", "graphs/undeclared.ron:1:"],
    );
    // An argument without a default that the use leaves unbound, with the chain of uses.
    d.create(
        "graphs/lib/open.ron",
        r#"Graph(name: "open", graphs: { "g": GraphArg(doc: "no default") }, nodes: [ Use(id: "x", graph: Arg("g")) ])"#,
    );
    refused(
        &d,
        "unbound",
        r#"Graph(name: "unbound", nodes: [ Use(id: "o", graph: "lib/open.ron") ])"#,
        &["error[E0017]: the graph argument `g` is bound to no graph file", "graphs/lib/open.ron:1:", "`lib/open.ron` is used here as `o`"],
    );
    // The use is checked against the file bound: one without a `text` parameter is named.
    d.create(
        "graphs/lib/mute.ron",
        r#"Graph(name: "mute", nodes: [ Node(id: "say", kind: "text", params: { "text": "..." }) ], outputs: { "loud": "say.text" })"#,
    );
    refused(
        &d,
        "mismatch",
        r#"Graph(name: "mismatch", nodes: [ Use(id: "s", graph: "lib/stage.ron", graphs: { "stage": "lib/mute.ron" }) ])"#,
        &["error[E0004]: the graph `mute.ron` has no parameter `text`", "graphs/lib/stage.ron:", "`lib/stage.ron` is used here as `s`"],
    );
    // A file bound as its own argument is a cycle of graph files.
    d.create(
        "graphs/lib/loop.ron",
        r#"Graph(name: "loop", graphs: { "g": GraphArg(doc: "a graph to use") }, nodes: [ Use(id: "x", graph: Arg("g"), graphs: { "g": Arg("g") }) ])"#,
    );
    refused(
        &d,
        "circular",
        r#"Graph(name: "circular", nodes: [ Use(id: "l", graph: "lib/loop.ron", graphs: { "g": "lib/loop.ron" }) ])"#,
        &["error[E0016]: graph files use each other in a cycle", "graphs/lib/loop.ron -> graphs/lib/loop.ron"],
    );
}
