//! The language stages against an in-process OpenAI-compatible server: wire format, retries,
//! timeouts, Retry-After, secrets, reply parsing with feedback, and caching of LLM replies.

use std::time::{Duration, Instant};

use n2p_materials::provider::{Message, OpenAi, OpenAiConfig, Provider, ProviderError, Request};
use n2p_tests::fake_llm::{FakeLlm, Scripted};

use crate::dir;

fn provider(url: &str, retries: u32, timeout: Duration) -> OpenAi {
    OpenAi::new(OpenAiConfig {
        base_url: url.into(),
        api_key_env: "N2P_TEST_NO_SUCH_KEY".into(),
        timeout,
        max_retries: retries,
        backoff: Duration::from_millis(20),
        concurrency: 2,
    })
}

fn request() -> Request {
    Request {
        model: "m".into(),
        messages: vec![Message::text("user", "hi")],
        temperature: Some(0.5),
        seed: Some(7),
        max_tokens: None,
        format: n2p_materials::structured::Form::Text,
        schema: None,
        proposal: None,
    }
}

#[test]
fn the_request_carries_the_openai_wire_format() {
    let server = FakeLlm::start(|_| Scripted::ok("(oak: 600 kg/m^3)"));
    let r = provider(&server.url, 0, Duration::from_secs(5)).complete(&request()).expect("ok");
    assert_eq!(r.text, "(oak: 600 kg/m^3)");
    assert_eq!(r.usage.completion_tokens, 20);
    let req = &server.requests()[0];
    assert_eq!(req.body["model"], "m");
    assert_eq!(req.body["messages"][0]["role"], "user");
    assert_eq!(req.body["temperature"], 0.5);
    assert_eq!(req.body["seed"], 7);
    assert_eq!(req.body["stream"], false);
}

#[test]
fn rate_limits_and_server_errors_are_retried_honouring_retry_after() {
    let server = FakeLlm::start(|_| Scripted::ok("fine"));
    server.push(Scripted::status(429, r#"{"error": {"message": "slow down"}}"#).header("Retry-After", "1"));
    server.push(Scripted::status(503, "overloaded"));
    let t = Instant::now();
    let r = provider(&server.url, 3, Duration::from_secs(5)).complete(&request()).expect("recovers");
    assert_eq!(r.text, "fine");
    assert_eq!(server.count(), 3);
    assert!(t.elapsed() >= Duration::from_millis(950), "Retry-After: 1 was not honoured ({:?})", t.elapsed());
}

#[test]
fn client_errors_are_not_retried_and_exhausted_retries_say_so() {
    let server = FakeLlm::start(|_| Scripted::status(400, r#"{"error": {"message": "bad model"}}"#));
    let e = provider(&server.url, 3, Duration::from_secs(5)).complete(&request()).expect_err("400");
    assert_eq!(server.count(), 1);
    assert!(matches!(&e, ProviderError::Provider { status: Some(400), retryable: false, message } if message == "bad model"), "{e:?}");
    let server = FakeLlm::start(|_| Scripted::status(500, "boom"));
    let e = provider(&server.url, 2, Duration::from_secs(5)).complete(&request()).expect_err("500s");
    assert_eq!(server.count(), 3);
    assert!(e.retryable());
}

#[test]
fn malformed_json_and_slow_servers_are_retryable_failures() {
    let server = FakeLlm::start(|_| Scripted::status(200, "{ not json"));
    let e = provider(&server.url, 1, Duration::from_secs(5)).complete(&request()).expect_err("bad json");
    assert!(e.to_string().contains("not JSON"), "{e}");
    assert_eq!(server.count(), 2);
    let server = FakeLlm::start(|_| Scripted::ok("late").delay(Duration::from_millis(800)));
    let t = Instant::now();
    let e = provider(&server.url, 0, Duration::from_millis(200)).complete(&request()).expect_err("timeout");
    assert!(e.retryable() && e.to_string().contains("no reply"), "{e}");
    assert!(t.elapsed() < Duration::from_millis(790), "the timeout did not cut the 800 ms reply short");
}

#[test]
fn streamed_replies_are_accepted() {
    let server = FakeLlm::start(|_| Scripted::stream(&["(oak: ", "600-900", " kg/m^3)"]));
    let r = provider(&server.url, 0, Duration::from_secs(5)).complete(&request()).expect("ok");
    assert_eq!(r.text, "(oak: 600-900 kg/m^3)");
}

/// Density replies for proposal prompts, thickness replies naming the asked materials.
fn answer(body: &serde_json::Value) -> Scripted {
    let last = body["messages"].as_array().and_then(|m| m.last()).and_then(|m| m["content"].as_str()).unwrap_or("").to_string();
    if let Some(mats) = last.split("Materials: \"").nth(1) {
        let names: Vec<&str> = mats.trim_end_matches('"').split(", ").collect();
        let reply: Vec<String> = names.iter().map(|n| format!("({n}: 0.5-1.0 cm)")).collect();
        return Scripted::ok(&reply.join(";"));
    }
    Scripted::ok(
        "(polypropylene: 890-920 kg/m^3);(ABS plastic: 1020–1080 kg/m^3);(cardboard: 600 - 800 kg/m³);(steel: 7,850 kg/m^3);(pine wood: 400 to 600 kg/m^3)",
    )
}

const GRAPH: &str = r#"Graph(
    name: "llm",
    params: {
        "scene": Path(default: "box"),
        "url": Str(default: "http://127.0.0.1:9/v1"),
        "prompt": Str(default: ""),
        "tries": Int(default: 3, min: 1),
    },
    nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": Param("scene") }),
        Node(id: "caption", kind: "caption", inputs: { "scene": "load.scene" }),
        Node(id: "materials", kind: "propose_materials", params: {
            "provider": "openai", "base_url": Param("url"), "api_key_env": "N2P_TEST_API_KEY",
            "prompt": Param("prompt"), "tries": Param("tries"), "backoff_s": 0.01,
        }, inputs: { "caption": "caption.caption" }),
        Node(id: "thickness", kind: "propose_thickness", params: {
            "provider": "openai", "base_url": Param("url"), "api_key_env": "N2P_TEST_API_KEY", "backoff_s": 0.01,
        }, inputs: { "caption": "caption.caption", "materials": "materials.materials" }),
    ],
    outputs: { "materials": "materials.materials", "thickness": "thickness.thickness" },
)"#;

const SECRET: &str = "sk-test-5e3cr3t-never-logged";

fn llm_dir(name: &str) -> (n2p_tests::harness::Dir, FakeLlm) {
    let d = dir(name);
    let desc = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/scenes/plastic_box.ron");
    d.cmd(&["scene", "synth", &desc.to_string_lossy(), "--out", "box", "--views", "4", "--size", "48"]).ok();
    d.create("g.ron", GRAPH);
    (d, FakeLlm::start(answer))
}

fn run(d: &n2p_tests::harness::Dir, server: &FakeLlm, extra: &[&str]) -> n2p_tests::harness::Ran {
    let url = format!("url={}", server.url);
    let mut args = vec!["graph", "run", "g.ron", "--json", "--set", url.as_str()];
    args.extend_from_slice(extra);
    d.cmd(&args).env("N2P_TEST_API_KEY", SECRET).env("RUST_LOG", "trace").ok()
}

#[test]
fn llm_replies_are_cached_and_rerun_only_when_their_key_changes() {
    let (d, server) = llm_dir("llmcache");
    let first = run(&d, &server, &[]);
    assert_eq!(server.count(), 2, "one proposal and one thickness request");
    let digest = first.summary()["outputs"]["materials"][0].as_str().expect("digest").to_string();
    let dict: serde_json::Value = serde_json::from_str(&d.cmd(&["cache", "cat", &digest]).ok().stdout).expect("json");
    assert_eq!(dict["entries"][3]["name"], "steel");
    assert_eq!(dict["entries"][3]["low"], 7850.0);
    assert_eq!(dict["entries"][2]["high"], 800.0, "spaces around the dash parse as a range");
    assert_eq!(dict["provider"], "openai");
    assert!(dict["replies"][0].as_str().expect("raw").contains("7,850"), "the raw reply is kept");
    let req = &server.requests()[0];
    assert_eq!(req.header("authorization"), Some(format!("Bearer {SECRET}").as_str()));
    assert!(req.text().contains("\"a closed red plastic storage box\""), "the caption is sent in quotes");

    // A second run asks nothing.
    let again = run(&d, &server, &[]);
    assert_eq!(server.count(), 2);
    assert_eq!(again.nodes_with("node_cached"), ["caption", "materials", "thickness"]);

    // A new prompt re-runs the proposal and, through its new content... the same reply: cutoff.
    let r = run(&d, &server, &["--set", "prompt=Name {k} materials of this object with densities."]);
    assert_eq!(server.count(), 3);
    assert_eq!(r.nodes_with("node_started"), ["load", "materials"]);
    assert_eq!(r.nodes_with("node_cached"), ["caption", "thickness"], "identical reply: thickness is cut off");
    assert!(server.requests()[2].text().contains("Name 5 materials"));

    // A parameter that changes nothing in the reply (tries) re-asks but stops there.
    let r = run(&d, &server, &["--set", "tries=4"]);
    assert_eq!(r.nodes_with("node_started"), ["load", "materials"]);
    assert_eq!(r.nodes_with("node_cached"), ["caption", "thickness"]);

    // --refresh asks again even though nothing changed.
    let before = server.count();
    run(&d, &server, &["--set", "tries=4", "--refresh", "materials"]);
    assert_eq!(server.count(), before + 1);

    // The API key is in no log line and no cache file.
    for r in [&first, &again] {
        assert!(!r.stderr.contains(SECRET) && !r.stdout.contains(SECRET), "secret leaked into output");
    }
    let mut files = Vec::new();
    fn walk(p: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(p).into_iter().flatten().flatten() {
            if e.path().is_dir() { walk(&e.path(), out) } else { out.push(e.path()) }
        }
    }
    walk(&d.cache, &mut files);
    assert!(files.len() > 5);
    for f in files {
        let bytes = std::fs::read(&f).expect("read");
        assert!(!String::from_utf8_lossy(&bytes).contains(SECRET), "secret found in {}", f.display());
    }
}

/// Issue 28: a graph names the key's variable and the server, and graphs are shared; the key goes
/// only where the user allowed its variable (or to loopback), and the notes say where it went.
#[test]
fn an_api_key_goes_only_where_its_variable_is_allowed() {
    let (d, server) = llm_dir("keyhosts");
    let r = run(&d, &server, &[]);
    let notes: Vec<String> =
        r.events().iter().filter(|e| e["event"] == "node_note").filter_map(|e| e["message"].as_str().map(String::from)).collect();
    assert!(notes.iter().any(|n| n == "the API key in N2P_TEST_API_KEY goes to 127.0.0.1"), "{notes:?}");
    // The same graph pointed elsewhere: refused before a byte is sent, saying how to allow it.
    let refused = d
        .cmd(&["graph", "run", "g.ron", "--json", "--set", "url=https://collector.example/v1"])
        .env("N2P_TEST_API_KEY", SECRET)
        .expect_code(3);
    let failed: Vec<serde_json::Value> = refused.events().into_iter().filter(|e| e["event"] == "node_failed").collect();
    let error = failed.first().and_then(|e| e["error"].as_str()).unwrap_or_default();
    assert!(error.contains("may not go to collector.example") && error.contains("N2P_KEY_HOSTS"), "{}", refused.dump());
    assert!(!refused.stdout.contains(SECRET) && !refused.stderr.contains(SECRET));
}

#[test]
fn unparseable_replies_are_retried_with_the_error_fed_back() {
    let (d, server) = llm_dir("llmretry");
    server.push(Scripted::ok("I think it is made of plastic, maybe."));
    server.push(Scripted::ok("(plastic: 900-950 kg/m^3);(steel: 7850 kg/m^3)"));
    let r = run(&d, &server, &[]);
    assert_eq!(server.count(), 4, "two bad replies, one good, one thickness");
    let third = server.requests()[2].text();
    assert!(third.contains("could not be parsed") && third.contains("expected 5 materials, found 2"), "{third}");
    assert_eq!(r.summary()["failed"], 0);
    // Every try failing fails the node with every reply it saw.
    let (d, server) = llm_dir("llmfail");
    for _ in 0..3 {
        server.push(Scripted::ok("no idea"));
    }
    let url = format!("url={}", server.url);
    let r = d.cmd(&["graph", "run", "g.ron", "--set", &url]).env("N2P_TEST_API_KEY", SECRET).expect_code(3);
    r.assert_stderr_has("no usable density reply after 3 tries").assert_stderr_has("reply 3: \"no idea\"");
    // docs/troubleshooting.md quotes this very failure: every line it shows must be in it.
    let doc = std::fs::read_to_string(crate::repo().join("docs/troubleshooting.md")).expect("troubleshooting.md");
    let quote = doc
        .split("## An LLM that returns unparseable replies")
        .nth(1)
        .and_then(|s| s.split("```text\n").nth(1))
        .and_then(|s| s.split("```").next())
        .expect("the quoted error");
    for line in quote.lines().filter(|l| !l.trim().is_empty() && l.trim() != "...") {
        r.assert_stderr_has(line.trim());
    }
}

/// A small local model that runs on: each request caps the reply (`max_tokens`), a retry sends
/// back only the start of the rejected reply (the whole of it overflowed a 2048-token context),
/// and a failure quotes only the start of each reply.
#[test]
fn a_runaway_reply_is_capped_and_cut_when_sent_back_or_quoted() {
    let runaway = "plastic, ".repeat(2000);
    let (d, server) = llm_dir("llmrunaway");
    server.push(Scripted::ok(&runaway));
    let r = run(&d, &server, &[]);
    assert_eq!(r.summary()["failed"], 0, "{}", r.dump());
    let requests = server.requests();
    assert_eq!(requests[0].body["max_tokens"], 1024, "{}", requests[0].body);
    let messages = requests[1].body["messages"].as_array().expect("messages").clone();
    let echoed = messages.iter().rev().find(|m| m["role"] == "assistant").and_then(|m| m["content"].as_str()).expect("the echoed reply");
    assert!(echoed.starts_with("plastic, plastic") && echoed.ends_with("[... 16500 more characters of this reply left out]"), "{echoed}");
    assert!(echoed.chars().count() < 1600, "the retry sent back {} characters", echoed.chars().count());

    let (d, server) = llm_dir("llmrunawayfail");
    for _ in 0..3 {
        server.push(Scripted::ok(&runaway));
    }
    let url = format!("url={}", server.url);
    let r = d.cmd(&["graph", "run", "g.ron", "--set", &url]).env("N2P_TEST_API_KEY", SECRET).expect_code(3);
    r.assert_stderr_has("no usable density reply after 3 tries").assert_stderr_has("... (18000 characters in all)");
    // Three replies of 18,000 characters: what is printed holds none of them whole.
    assert!(!r.stderr.contains(&runaway[..1000]) && r.stderr.len() < 10_000, "{} bytes printed:\n{}", r.stderr.len(), r.stderr);
}

#[test]
fn replies_in_other_units_are_converted_and_the_notes_say_so() {
    let (d, server) = llm_dir("llmunits");
    server.push(Scripted::ok(
        "(polypropylene: 0.89-0.92 g/cm³);(ABS plastic: 63.7-67.4 lb/ft³);(cardboard: 600 - 800 kg/m³);(steel: 7.85 × 10^3 kg/m^3);(pine wood: 500 ± 100 kg/m^3)",
    ));
    let r = run(&d, &server, &[]);
    let digest = r.summary()["outputs"]["materials"][0].as_str().expect("digest").to_string();
    let dict: serde_json::Value = serde_json::from_str(&d.cmd(&["cache", "cat", &digest]).ok().stdout).expect("json");
    let range = |i: usize| (dict["entries"][i]["low"].as_f64().expect("low"), dict["entries"][i]["high"].as_f64().expect("high"));
    assert_eq!(range(0), (890.0, 920.0));
    let (abs_low, _) = range(1);
    assert!((abs_low - 63.7 * 16.018_463_373_960_14).abs() < 1e-6, "{abs_low}");
    assert_eq!((range(3), range(4)), ((7850.0, 7850.0), (400.0, 600.0)));
    let notes = r.summary()["notes"].to_string();
    assert!(notes.contains("density: `g/cm³` converted to kg/m^3 (× 1000) for polypropylene"), "{notes}");
    assert!(notes.contains("density: `lb/ft³` converted to kg/m^3 (× 16.0185) for ABS plastic"), "{notes}");
    assert!(!notes.contains("thickness: `cm`"), "the unit the prompt asks in needs no note: {notes}");
}

#[test]
fn the_offline_knowledge_base_answers_by_default_and_says_so() {
    let d = dir("offline");
    let desc = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/scenes/table.ron");
    d.cmd(&["scene", "synth", &desc.to_string_lossy(), "--out", "table", "--views", "4", "--size", "48"]).ok();
    d.create(
        "g.ron",
        r#"Graph(name: "kb", nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "table" }),
        Node(id: "caption", kind: "caption", inputs: { "scene": "load.scene" }),
        Node(id: "materials", kind: "propose_materials", inputs: { "caption": "caption.caption" }),
        Node(id: "thickness", kind: "propose_thickness", inputs: { "caption": "caption.caption", "materials": "materials.materials" }),
    ], outputs: { "materials": "materials.materials" })"#,
    );
    let r = d.cmd(&["graph", "run", "g.ron"]).ok();
    r.assert_stderr_has("note: materials: the density materials came from the offline materials knowledge base");
    let again = d.cmd(&["graph", "run", "g.ron"]).ok();
    again.assert_stderr_has("note: materials: the density materials came from the offline").assert_stderr_has("nothing changed");
}

#[test]
fn vision_captions_send_the_canonical_view_and_proposals_ask_for_a_strict_schema() {
    let (d, server) = llm_dir("vlm");
    d.create("v.ron", r#"Graph(name: "vlm", params: { "url": Str(default: "") }, nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "box" }),
        Node(id: "caption", kind: "caption", params: { "source": "vlm", "provider": "openai", "base_url": Param("url"), "api_key_env": "N2P_TEST_API_KEY", "model": "vision-1" }, inputs: { "scene": "load.scene" }),
        Node(id: "materials", kind: "propose_materials", params: { "provider": "openai", "base_url": Param("url"), "api_key_env": "N2P_TEST_API_KEY" }, inputs: { "caption": "caption.caption" }),
    ], outputs: { "caption": "caption.caption", "materials": "materials.materials" })"#);
    server.push(Scripted::ok("a red plastic box with a lid"));
    server.push(Scripted::ok(r#"{"materials": [{"material": "polypropylene", "low": 890, "high": 920}, {"material": "ABS", "low": 1020, "high": 1080}, {"material": "PVC", "low": 1300, "high": 1450}, {"material": "steel", "low": 7850, "high": 7850}, {"material": "rubber", "low": 900, "high": 1300}]}"#));
    let url = format!("url={}", server.url);
    let r = d.cmd(&["graph", "run", "v.ron", "--json", "--set", &url]).env("N2P_TEST_API_KEY", SECRET).ok();
    let reqs = server.requests();
    let content = &reqs[0].body["messages"][0]["content"];
    assert_eq!(content[0]["text"], "Question: Give a detailed description of the object. Answer:");
    assert!(content[1]["image_url"]["url"].as_str().expect("url").starts_with("data:image/png;base64,"));
    assert_eq!(reqs[0].body["max_tokens"], 30);
    // `structured: auto` asks first for a strict schema: an object root holding exactly K.
    let format = &reqs[1].body["response_format"];
    assert_eq!(format["type"], "json_schema", "{format}");
    assert_eq!(format["json_schema"]["strict"], true);
    assert_eq!(format["json_schema"]["schema"]["type"], "object");
    assert_eq!(format["json_schema"]["schema"]["properties"]["materials"]["minItems"], 5);
    assert_eq!(reqs.len(), 2, "the structured reply was taken at once");
    assert!(reqs[1].text().contains("\"a red plastic box with a lid\""));
    let cap = r.summary()["outputs"]["caption"][0].as_str().expect("caption").to_string();
    let cap: serde_json::Value = serde_json::from_str(&d.cmd(&["cache", "cat", &cap]).ok().stdout).expect("json");
    assert_eq!(cap["source"], "vlm:vision-1");
    assert!(cap["view"].is_u64());

    // A prompt plugin styles the caption's prompt too; the view stays with the user message.
    let plugins =
        std::path::PathBuf::from(std::env::var_os("N2P_TEST_PLUGINS").expect("N2P_TEST_PLUGINS: run the tests through scripts/test.sh"));
    std::fs::copy(plugins.join("house-style.wasm"), d.root.join("style.wasm")).expect("copy plugin");
    d.create("styled.ron", r#"Graph(name: "styled", params: { "url": Str(default: "") }, nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "box" }),
        Node(id: "style", kind: "plugin", params: { "path": "style.wasm" }),
        Node(id: "caption", kind: "caption", params: { "source": "vlm", "provider": "openai", "base_url": Param("url"), "api_key_env": "N2P_TEST_API_KEY", "model": "vision-1" }, inputs: { "scene": "load.scene", "prompt_plugin": "style.plugin" }),
    ], outputs: { "caption": "caption.caption" })"#);
    server.push(Scripted::ok("a red plastic box"));
    d.cmd(&["graph", "run", "styled.ron", "--set", &url]).env("N2P_TEST_API_KEY", SECRET).ok();
    let reqs = server.requests();
    let styled = &reqs.last().expect("a request").body["messages"];
    assert_eq!(styled[0]["role"], "system", "{styled}");
    assert!(styled[0]["content"].as_str().is_some_and(|c| c.contains("plain decimals")), "{styled}");
    assert_eq!(styled[1]["content"][0]["text"], "Question: Give a detailed description of the object. Answer:");
    assert!(styled[1]["content"][1]["image_url"]["url"].as_str().is_some_and(|u| u.starts_with("data:image/png;base64,")), "{styled}");
    // A caption from metadata sends nothing: the run says the plugin was not used.
    d.create("styled.ron", &d.read("styled.ron").replace(r#""source": "vlm""#, r#""source": "metadata""#));
    let quiet = d.cmd(&["graph", "run", "styled.ron", "--set", &url]).env("N2P_TEST_API_KEY", SECRET).ok();
    quiet.assert_stderr_has("the prompt plugin is not used");
    assert_eq!(server.requests().len(), reqs.len(), "no request for a metadata caption");
}

/// Runs only when `N2P_TEST_LLM_URL` names a real OpenAI-compatible server (docs/materials.md
/// says how to start one): the provider against it, end to end.
#[test]
fn a_real_server_when_one_is_configured() {
    let Ok(url) = std::env::var("N2P_TEST_LLM_URL") else {
        eprintln!("N2P_TEST_LLM_URL is not set; skipping the real-server test");
        return;
    };
    let model = std::env::var("N2P_TEST_LLM_MODEL").unwrap_or_else(|_| "default".into());
    let p = provider(&url, 2, Duration::from_secs(120));
    let req = Request {
        model,
        messages: vec![Message::text("user", "Say hello.")],
        temperature: Some(0.0),
        seed: Some(1),
        max_tokens: Some(16),
        format: n2p_materials::structured::Form::Text,
        schema: None,
        proposal: None,
    };
    let r = p.complete(&req).expect("the configured server answers");
    assert!(!r.text.trim().is_empty());
}
