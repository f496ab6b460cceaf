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
    // `plugin try` grants only the secrets the user names: without --allow-secret the key is
    // withheld (and the note says how to grant it), with it the try completes.
    d.cmd(&["plugin", "try", "anthropic.wasm", "--base-url", &url, "--model", "claude-test"])
        .env("ANTHROPIC_API_KEY", "sk-plugin-test")
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(1)
        .assert_stderr_has("not granted: ANTHROPIC_API_KEY")
        .assert_stderr_has("--allow-secret ANTHROPIC_API_KEY");
    d.cmd(&["plugin", "try", "anthropic.wasm", "--base-url", &url, "--model", "claude-test", "--allow-secret", "NOT_DECLARED"])
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(1)
        .assert_stderr_has("declares no such secret");
    d.cmd(&["plugin", "try", "anthropic.wasm", "--base-url", &url, "--model", "claude-test", "--allow-secret", "ANTHROPIC_API_KEY"])
        .env("ANTHROPIC_API_KEY", "sk-plugin-test")
        .env("N2P_PLUGIN_CACHE", "compiled")
        .ok()
        .assert_stdout_has("(ceramic: 2200-2600 kg/m^3)")
        .assert_stdout_has("tokens: 50 in, 40 out");
}

#[test]
fn plugin_check_prints_the_manifest_and_refuses_what_is_not_a_plugin() {
    let d = dir("plugin-check");
    copy_plugin(&d, "youngs-modulus", "ym.wasm");
    copy_plugin(&d, "hostile-other-world", "other.wasm");
    let ok = d.cmd(&["plugin", "check", "ym.wasm"]).env("N2P_PLUGIN_CACHE", "compiled").ok();
    ok.assert_stdout_has("youngs_modulus 0.1.0 (property plugin")
        .assert_stdout_has("digest ")
        .assert_stdout_has("unit `GPa`: a pressure or stress (1 GPa = 1000000000 kg/(m·s^2))");
    d.cmd(&["plugin", "check", "other.wasm"])
        .env("N2P_PLUGIN_CACHE", "compiled")
        .expect_code(1)
        .assert_stderr_has("does not implement a world");
    d.create("broken.wasm", "\0asm broken");
    d.cmd(&["plugin", "check", "broken.wasm"]).env("N2P_PLUGIN_CACHE", "compiled").expect_code(1).assert_stderr_has("broken.wasm");
    // A name a manifest may not carry is refused before anything is written.
    d.cmd(&["plugin", "new", "My Prop", "--kind", "property"]).expect_code(1).assert_stderr_has("`My Prop` is not an identifier");
    assert!(!d.root.join("My Prop").exists());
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
    // Names of their own: tests share the plugins' target folder (and so its output files).
    for kind in ["property", "prompt", "provider"] {
        let name = format!("scaffold_{kind}");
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

/// The toolchain's environment for `plugin build` and `cargo test` in a scrubbed test folder, and
/// the plugins' shared target folder so the SDK builds once.
fn with_toolchain(c: n2p_tests::harness::TestCommand) -> n2p_tests::harness::TestCommand {
    let home = std::env::var("HOME").expect("HOME");
    c.env("RUSTUP_HOME", std::env::var("RUSTUP_HOME").unwrap_or_else(|_| format!("{home}/.rustup")))
        .env("CARGO_HOME", std::env::var("CARGO_HOME").unwrap_or_else(|_| format!("{home}/.cargo")))
        .env("CARGO_TARGET_DIR", repo().join("target/plugins"))
        .env("N2P_PLUGIN_CACHE", "compiled")
}

/// Issue 18: a plugin authored in an empty folder with no n2p checkout above it (the SDK comes
/// from the binary, written under XDG_DATA_HOME): scaffold, native `cargo test`, build, try,
/// install and use in a graph, for each kind; cargo's own errors shown; wrong interface
/// versions and a missing wasm target named.
#[test]
fn a_plugin_is_authored_in_any_folder_with_the_sdk_n2p_carries() {
    let d = dir("plugin-anywhere");
    let data = d.root.join("data").to_string_lossy().into_owned();
    let n2p = |args: &[&str]| with_toolchain(d.cmd(args)).env("XDG_DATA_HOME", &data);
    let cargo = |dir: &str, args: &[&str]| {
        let o = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .args(args)
            .current_dir(d.root.join(dir))
            .env("CARGO_TARGET_DIR", repo().join("target/plugins"))
            .output()
            .expect("cargo runs");
        (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr))
    };
    // The property is Young's modulus, which the offline materials base (the graph's provider
    // here) can answer for.
    // Porosity is a percentage, as the issue that taught n2p `%` tried it (docs/plugins.md's
    // five minutes).
    let units = [("youngs_modulus", "GPa"), ("porosity", "%")];
    for (kind, name) in [("property", "youngs_modulus"), ("property", "porosity"), ("prompt", "my_prompt"), ("provider", "my_provider")] {
        let name = name.to_string();
        n2p(&["plugin", "new", &name, "--kind", kind]).ok().assert_stdout_has("n2p:plugin@0.1.0").assert_stdout_has("data/n2p/sdk/0.1.0");
        let toml = std::fs::read_to_string(d.root.join(&name).join("Cargo.toml")).expect("Cargo.toml");
        assert!(toml.contains(&format!("{data}/n2p/sdk/0.1.0")) && toml.contains("n2p:plugin@0.1.0"), "{toml}");
        // The placeholders cannot be missed: the scaffold's own tests fail until they are filled.
        let (ok, out) = cargo(&name, &["test", "--quiet"]);
        assert!(!ok && out.contains("src/lib.rs"), "{kind}: the fresh scaffold's tests passed:\n{out}");
        let lib = d.root.join(&name).join("src/lib.rs");
        let text = std::fs::read_to_string(&lib).expect("lib.rs");
        let filled = text
            .replace("<unit, e.g. GPa>", units.iter().find(|(n, _)| *n == name).map_or("GPa", |(_, u)| u))
            .replace(&format!("<what {name} is, in one sentence>"), "the strength of it")
            .replace("<what it changes in the prompts>", "asks in French")
            .replace("<which API it speaks>", "an echo API");
        std::fs::write(&lib, filled).expect("fill");
        let (ok, out) = cargo(&name, &["test", "--quiet"]);
        assert!(ok, "{kind}: the filled scaffold's native tests fail:\n{out}");
        n2p(&["plugin", "build", &name]).ok().assert_stdout_has(&format!("{name} 0.1.0 ({kind} plugin"));
        let built = repo().join(format!("target/plugins/wasm32-wasip2/release/{name}.wasm")).to_string_lossy().into_owned();
        n2p(&["plugin", "install", &built]).ok().assert_stdout_has(&format!("data/n2p/plugins/{name}.wasm"));
    }
    n2p(&["plugin", "list"])
        .ok()
        .assert_stdout_has("my_prompt.wasm: my_prompt 0.1.0")
        .assert_stdout_has("my_provider.wasm: my_provider 0.1.0");
    let wasm = |name: &str| repo().join(format!("target/plugins/wasm32-wasip2/release/{name}.wasm")).to_string_lossy().into_owned();
    // The property: its messages, a reply parsed by the host grammar, a bad reply named.
    let prop = wasm("youngs_modulus");
    n2p(&["plugin", "try", &prop, "--caption", "a steel bolt", "--k", "2", "--reply", "steel: 190-210 GPa; brass: 90-110 GPa"])
        .ok()
        .assert_stdout_has("give me 2 materials")
        .assert_stdout_has("a steel bolt")
        .assert_stdout_has("steel: 190-210 GPa");
    // Replies in another unit of the declared one's dimension convert, and say so.
    n2p(&["plugin", "try", &prop, "--k", "2", "--reply", "(steel: 190000-210000 MPa);(brass: 14.5 Msi)"])
        .ok()
        .assert_stdout_has("steel: 190-210 GPa")
        .assert_stdout_has("note: youngs_modulus: `MPa` converted to GPa (× 0.001) for steel");
    n2p(&["plugin", "try", &prop, "--k", "1", "--reply", "(steel: 200 GPaa)"]).expect_code(1).assert_stderr_has("did you mean `GPa`?");
    n2p(&["plugin", "try", &prop, "--reply", "no idea"]).expect_code(1).assert_stderr_has("the reply does not parse");
    n2p(&[
        "plugin",
        "try",
        &wasm("porosity"),
        "--caption",
        "a clay flower pot",
        "--k",
        "2",
        "--reply",
        "(terracotta: 20-30%);(glaze: 1-2 %)",
    ])
    .ok()
    .assert_stdout_has("unit `%`: a pure number")
    .assert_stdout_has("terracotta: 20-30 %")
    .assert_stdout_has("glaze: 1-2 %");
    n2p(&["plugin", "try", &wasm("my_prompt")]).ok().assert_stdout_has("after the plugin's transform");
    n2p(&["plugin", "try", &wasm("my_provider")]).expect_code(1).assert_stderr_has("needs --base-url");
    // Used by its installed name in a graph.
    scene(&d);
    d.create("g.ron", &PROPERTY.replace(r#""path": "property.wasm""#, r#""name": "youngs_modulus""#));
    let run = n2p(&["graph", "run", "g.ron", "--json"]).ok();
    let ym = output_json(&d, &run, "youngs");
    assert_eq!((ym["property"].as_str(), ym["unit"].as_str()), (Some("youngs_modulus"), Some("GPa")));
    // A syntax error: cargo's own error text reaches the user.
    let lib = d.root.join("my_prompt/src/lib.rs");
    std::fs::write(&lib, std::fs::read_to_string(&lib).expect("lib.rs").replace("struct Plugin;", "struct Plugin")).expect("break");
    n2p(&["plugin", "build", "my_prompt"]).expect_code(1).assert_stderr_has("error: expected").assert_stderr_has("src/lib.rs");
    // A component of another interface version is refused naming both.
    let future = plugins().join("hostile-future-wit.wasm").to_string_lossy().into_owned();
    n2p(&["plugin", "check", &future])
        .expect_code(1)
        .assert_stderr_has("built for n2p:plugin@0.2.0")
        .assert_stderr_has("speaks n2p:plugin@0.1.0");
    // Without the wasm target: the missing piece is named (a rustc whose target folder is absent).
    let fake = d.root.join("fakebin");
    std::fs::create_dir_all(&fake).expect("dir");
    std::fs::write(fake.join("rustc"), "#!/bin/sh\necho /nonexistent/lib/rustlib/wasm32-wasip2/lib\n").expect("w");
    std::process::Command::new("chmod").arg("+x").arg(fake.join("rustc")).status().expect("chmod");
    let path = format!("{}:{}", fake.display(), std::env::var("PATH").unwrap_or_default());
    n2p(&["plugin", "build", "youngs_modulus"]).env("PATH", &path).expect_code(1).assert_stderr_has("rustup target add wasm32-wasip2");
}
