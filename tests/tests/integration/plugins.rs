//! Plugins through the CLI: a property plugin and a provider plugin in graphs, cached and re-run
//! only when the plugin changes; a trapping plugin fails its node only; `n2p plugin` commands.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::PathBuf;

use n2p_tests::harness::Dir;

use crate::{dir, output_json, repo};

fn plugins() -> PathBuf {
    PathBuf::from(std::env::var_os("N2P_TEST_PLUGINS").expect("N2P_TEST_PLUGINS: run the tests through scripts/test.sh"))
}

fn scene(d: &Dir) {
    d.cmd(&["scene", "synth", &repo().join("graphs/scenes/mug.ron").to_string_lossy(), "--out", "mug", "--views", "4", "--size", "48"])
        .ok();
}

fn copy_plugin(d: &Dir, name: &str, to: &str) {
    std::fs::copy(plugins().join(format!("{name}.wasm")), d.root.join(to)).expect("copy plugin");
}

const PROPERTY: &str = r#"Graph(
    name: "plugin-property",
    nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "mug" }),
        Node(id: "caption", kind: "caption", inputs: { "scene": "load.scene" }),
        Node(id: "density", kind: "propose_materials", params: { "property": "density" }, inputs: { "caption": "caption.caption" }),
        Node(id: "ym", kind: "plugin", params: { "path": "property.wasm" }),
        Node(id: "youngs", kind: "propose_materials", params: { "property": "plugin" }, inputs: { "caption": "caption.caption", "plugin": "ym.plugin", "materials": "density.materials" }),
    ],
    outputs: { "youngs": "youngs.materials", "density": "density.materials" },
)"#;

#[test]
fn a_plugin_property_runs_in_a_graph_and_reruns_only_when_the_plugin_changes() {
    let d = dir("plugin-property");
    scene(&d);
    copy_plugin(&d, "youngs-modulus", "property.wasm");
    d.create("g.ron", PROPERTY);
    let first = d.cmd(&["graph", "run", "g.ron", "--json"]).env("N2P_PLUGIN_CACHE", "compiled").ok();
    let ym = output_json(&d, &first, "youngs");
    let density = output_json(&d, &first, "density");
    assert_eq!(ym["property"], "youngs_modulus");
    assert_eq!(ym["unit"], "GPa");
    let names = |v: &serde_json::Value| {
        v["entries"].as_array().expect("entries").iter().map(|e| e["name"].as_str().unwrap_or("").to_string()).collect::<Vec<_>>()
    };
    assert_eq!(names(&ym), names(&density), "the plugin property is asked about the density dictionary's materials");
    assert!(ym["entries"].as_array().expect("entries").iter().all(|e| e["low"].as_f64().is_some_and(|v| v > 0.0)));

    // Unchanged: the plugin node re-reads its file, and nothing else runs.
    let again = d.cmd(&["graph", "run", "g.ron", "--json"]).env("N2P_PLUGIN_CACHE", "compiled").ok();
    let mut started = again.nodes_with("node_started");
    started.sort();
    assert_eq!(started, ["load", "ym"], "{}", again.dump());

    // Different plugin code: exactly the node that uses it runs again.
    copy_plugin(&d, "thermal-conductivity", "property.wasm");
    let changed = d.cmd(&["graph", "run", "g.ron", "--json"]).env("N2P_PLUGIN_CACHE", "compiled").ok();
    let mut started = changed.nodes_with("node_started");
    started.sort();
    assert_eq!(started, ["load", "ym", "youngs"], "{}", changed.dump());
    assert_eq!(output_json(&d, &changed, "youngs")["unit"], "W/mK");
}

#[test]
fn a_trapping_plugin_fails_its_node_and_nothing_else() {
    let d = dir("plugin-trap");
    scene(&d);
    copy_plugin(&d, "hostile-trap", "property.wasm");
    d.create("g.ron", PROPERTY);
    let r = d.cmd(&["graph", "run", "g.ron", "--json", "--keep-going"]).env("N2P_PLUGIN_CACHE", "compiled").expect_code(3);
    let failed: Vec<_> = r.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    assert_eq!(failed.len(), 1, "{}", r.dump());
    assert_eq!(failed[0]["node"], "youngs");
    let msg = failed[0]["error"].as_str().unwrap_or("");
    assert!(msg.contains("hostile_trap") && msg.contains("0.1.0") && msg.contains("definition") && msg.contains("trapped"), "{msg}");
    assert!(r.nodes_with("node_finished").contains(&"density".to_string()), "{}", r.dump());
}

/// A fake Anthropic Messages API answering a density dictionary, when the injected key is right.
fn fake_anthropic() -> String {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}", l.local_addr().expect("addr"));
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            let mut r = BufReader::new(s.try_clone().expect("clone"));
            let (mut len, mut ok) = (0usize, false);
            loop {
                let mut line = String::new();
                if r.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                let lower = line.to_ascii_lowercase();
                if let Some(v) = lower.strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap_or(0);
                }
                ok |= lower.trim_end() == "x-api-key: sk-plugin-test";
            }
            let mut body = vec![0u8; len];
            let _ = r.read_exact(&mut body);
            let text = "(ceramic: 2200-2600 kg/m^3);(porcelain: 2300-2500 kg/m^3);(stoneware: 2000-2400 kg/m^3);(glass: 2400-2800 kg/m^3);(stainless steel: 7700-8000 kg/m^3)";
            let (status, reply) = if ok {
                ("200 OK", format!(r#"{{"content":[{{"type":"text","text":"{text}"}}],"usage":{{"input_tokens":50,"output_tokens":40}}}}"#))
            } else {
                ("401 Unauthorized", r#"{"error":{"message":"bad key"}}"#.to_string())
            };
            let _ = write!(s, "HTTP/1.1 {status}\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{reply}", reply.len());
        }
    });
    url
}

#[test]
fn a_provider_plugin_answers_through_the_host_with_an_injected_secret() {
    let d = dir("plugin-provider");
    scene(&d);
    copy_plugin(&d, "anthropic", "anthropic.wasm");
    let url = fake_anthropic();
    d.create(
        "g.ron",
        &format!(
            r#"Graph(
    name: "plugin-provider",
    nodes: [
        Node(id: "load", kind: "load_scene", params: {{ "path": "mug" }}),
        Node(id: "caption", kind: "caption", inputs: {{ "scene": "load.scene" }}),
        Node(id: "claude", kind: "plugin", params: {{ "path": "anthropic.wasm", "allow_http": "http://127.0.0.1:*/", "allow_secrets": "ANTHROPIC_API_KEY" }}),
        Node(id: "density", kind: "propose_materials", params: {{ "property": "density", "provider": "plugin", "base_url": "{url}", "model": "claude-test" }}, inputs: {{ "caption": "caption.caption", "provider_plugin": "claude.plugin" }}),
    ],
    outputs: {{ "density": "density.materials" }},
)"#
        ),
    );
    let r = d.cmd(&["graph", "run", "g.ron", "--json"]).env("ANTHROPIC_API_KEY", "sk-plugin-test").env("N2P_PLUGIN_CACHE", "compiled").ok();
    let dict = output_json(&d, &r, "density");
    assert_eq!(dict["provider"], "plugin:anthropic@0.1.0");
    assert_eq!(dict["entries"][0]["name"], "ceramic");
    assert_eq!(dict["entries"].as_array().map(Vec::len), Some(5));
    // Recorded: the second run does not ask again (the server would still answer).
    let again =
        d.cmd(&["graph", "run", "g.ron", "--json"]).env("ANTHROPIC_API_KEY", "sk-plugin-test").env("N2P_PLUGIN_CACHE", "compiled").ok();
    assert!(again.nodes_with("node_cached").contains(&"density".to_string()), "{}", again.dump());
    // Without the secret granted the node fails naming the capability.
    let ungranted = d.read("g.ron").replace(r#", "allow_secrets": "ANTHROPIC_API_KEY""#, "");
    d.create("g2.ron", &ungranted);
    let r = d
        .cmd(&["graph", "run", "g2.ron", "--json", "--refresh", "density"])
        .env("ANTHROPIC_API_KEY", "sk-plugin-test")
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(3);
    let failed: Vec<_> = r.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    let msg = failed.first().and_then(|e| e["error"].as_str()).unwrap_or("").to_string();
    assert!(msg.contains("anthropic") && msg.contains("ANTHROPIC_API_KEY"), "{}", r.dump());
}

#[test]
fn plugin_check_prints_the_manifest_and_refuses_what_is_not_a_plugin() {
    let d = dir("plugin-check");
    copy_plugin(&d, "youngs-modulus", "ym.wasm");
    copy_plugin(&d, "hostile-other-world", "other.wasm");
    let ok = d.cmd(&["plugin", "check", "ym.wasm"]).env("N2P_PLUGIN_CACHE", "compiled").ok();
    ok.assert_stdout_has("youngs_modulus 0.1.0 (property plugin").assert_stdout_has("digest ");
    d.cmd(&["plugin", "check", "other.wasm"])
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(1)
        .assert_stderr_has("does not implement a world");
    d.create("broken.wasm", "\0asm broken");
    d.cmd(&["plugin", "check", "broken.wasm"]).env("N2P_PLUGIN_CACHE", "compiled").expect_code(1).assert_stderr_has("broken.wasm");
    let scaffold = d.cmd(&["plugin", "new", "my_prop", "--kind", "property"]).ok();
    scaffold.assert_stdout_has("property plugin");
    assert!(d.read("my_prop/src/lib.rs").contains("simple_property!"));
}

/// Regression: the property scaffold once wrote `user_message: ""{caption}""`, which does not
/// compile. Every kind's scaffold must build into a component of its kind.
#[test]
fn every_scaffold_builds_into_a_plugin_of_its_kind() {
    let d = dir("plugin-scaffolds");
    let sdk = repo().join("plugins/sdk").to_string_lossy().into_owned();
    let home = std::env::var("HOME").expect("HOME");
    for kind in ["property", "prompt", "provider"] {
        let name = format!("my_{kind}");
        d.cmd(&["plugin", "new", &name, "--kind", kind, "--sdk", &sdk]).ok();
        // The real toolchain, and the plugins' shared target folder so the SDK builds once.
        let built = d
            .cmd(&["plugin", "build", &name])
            .env("RUSTUP_HOME", std::env::var("RUSTUP_HOME").unwrap_or_else(|_| format!("{home}/.rustup")))
            .env("CARGO_HOME", std::env::var("CARGO_HOME").unwrap_or_else(|_| format!("{home}/.cargo")))
            .env("CARGO_TARGET_DIR", repo().join("target/plugins"))
            .env("N2P_PLUGIN_CACHE", "compiled")
            .ok();
        built.assert_stdout_has(&format!("{name} 0.1.0 ({kind} plugin"));
    }
}

#[test]
fn an_installed_plugin_is_found_by_name() {
    let d = dir("plugin-install");
    scene(&d);
    copy_plugin(&d, "youngs-modulus", "ym.wasm");
    d.create("g.ron", &PROPERTY.replace(r#""path": "property.wasm""#, r#""name": "youngs_modulus""#));
    let run = |env: &[(&str, &str)]| {
        let mut c = d.cmd(&["graph", "run", "g.ron", "--json"]).env("N2P_PLUGIN_CACHE", "compiled");
        for (k, v) in env {
            c = c.env(k, v);
        }
        c
    };
    // Not installed yet: the node fails saying where it looked and how to install.
    d.cmd(&["graph", "run", "g.ron"])
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(3)
        .assert_stderr_has("no installed plugin `youngs_modulus`")
        .assert_stderr_has("n2p plugin install");

    d.cmd(&["plugin", "install", "ym.wasm"])
        .env("N2P_PLUGIN_CACHE", "compiled")
        .ok()
        .assert_stdout_has(".local/share/n2p/plugins/youngs_modulus.wasm");
    d.cmd(&["plugin", "install", "ym.wasm"]).env("N2P_PLUGIN_CACHE", "compiled").expect_code(1).assert_stderr_has("--force");
    d.cmd(&["plugin", "install", "g.ron"]).expect_code(1);
    d.cmd(&["plugin", "list"]).ok().assert_stdout_has("youngs_modulus.wasm: youngs_modulus 0.1.0");
    let ok = run(&[]).ok();
    assert_eq!(output_json(&d, &ok, "youngs")["unit"], "GPa");

    // $N2P_PLUGIN_PATH is searched first (any spelling of - and _).
    std::fs::create_dir_all(d.root.join("mine")).expect("dir");
    copy_plugin(&d, "thermal-conductivity", "mine/youngs-modulus.wasm");
    let mine = run(&[("N2P_PLUGIN_PATH", "mine")]).ok();
    assert_eq!(output_json(&d, &mine, "youngs")["unit"], "W/mK");

    // Both a path and a name is an error that says so.
    d.create("both.ron", &PROPERTY.replace(r#""path": "property.wasm""#, r#""path": "ym.wasm", "name": "youngs_modulus""#));
    d.cmd(&["graph", "run", "both.ron"]).expect_code(3).assert_stderr_has("exactly one of `path` and `name`");
}
