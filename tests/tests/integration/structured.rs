//! Structured replies against fake servers that take some `response_format`s and refuse the
//! others with each real server's error shape (OpenAI's 400, llama-cpp-python's 500, vLLM's
//! 400), and Ollama's native API: the negotiation, what it remembers, and the checks of a
//! structured reply.

use n2p_tests::fake_llm::{FakeLlm, Recorded, Scripted};
use serde_json::{Value as J, json};

use crate::dir;

/// The form a request asked in, as n2p names it.
fn form_of(body: &J) -> &'static str {
    match (body["response_format"]["type"].as_str(), body["response_format"].get("schema").is_some()) {
        (Some("json_schema"), _) => "json_schema",
        (Some("json_object"), true) => "json_object+schema",
        (Some("json_object"), false) => "json_object",
        _ => "text",
    }
}

/// K materials as the schema asks for them: a list of free names, or, where the names are fixed
/// (thickness), an object with each name as a key.
fn schema_reply(schema: &J, unit_value: f64) -> String {
    let items = &schema["properties"]["materials"];
    let value = |i: usize| json!({ "low": unit_value * (i + 1) as f64, "high": unit_value * (i + 1) as f64 * 1.2 });
    if let Some(names) = items["required"].as_array().filter(|_| items["type"] == "object") {
        let by_name: serde_json::Map<String, J> =
            names.iter().filter_map(J::as_str).enumerate().map(|(i, n)| (n.to_string(), value(i))).collect();
        return json!({ "materials": by_name }).to_string();
    }
    let k = items["minItems"].as_u64().unwrap_or(5) as usize;
    let names = ["polypropylene", "ABS", "PVC", "steel", "rubber"];
    let materials: Vec<J> = names
        .iter()
        .take(k)
        .enumerate()
        .map(|(i, n)| {
            let mut v = value(i);
            v["material"] = json!(n);
            v
        })
        .collect();
    json!({ "materials": materials }).to_string()
}

/// The schema a request carried, in whichever form.
fn schema_of(body: &J) -> J {
    let f = &body["response_format"];
    f["json_schema"]["schema"].clone().as_object().map(|_| f["json_schema"]["schema"].clone()).unwrap_or_else(|| f["schema"].clone())
}

/// What the density or thickness node would be glad of, by the request's unit: densities in
/// the hundreds, thicknesses in centimetres.
fn value_for(body: &J) -> f64 {
    if body.to_string().contains("thickness") { 0.002 } else { 900.0 }
}

/// OpenAI: strict json_schema with an object root; `json_object` with a `schema` beside it is
/// an unknown parameter (400).
fn openai(_: &str, body: &J) -> Scripted {
    match form_of(body) {
        "json_schema" => {
            let schema = schema_of(body);
            if schema["type"] != "object" || body["response_format"]["json_schema"]["strict"] != true {
                return Scripted::status(
                    400,
                    r#"{"error": {"message": "Invalid schema for response_format 'reply': schema must be a JSON Schema of 'type: \"object\"'.", "type": "invalid_request_error", "param": "response_format", "code": null}}"#,
                );
            }
            Scripted::ok(&schema_reply(&schema, value_for(body)))
        }
        "json_object+schema" => Scripted::status(
            400,
            r#"{"error": {"message": "Unrecognized request argument supplied: response_format.schema", "type": "invalid_request_error", "param": null, "code": null}}"#,
        ),
        _ => Scripted::ok("(polypropylene: 890-920 kg/m^3)"),
    }
}

/// llama-cpp-python's server: `json_schema` fails its request model's validation, which it
/// answers with HTTP 500; `json_object` with a `schema` constrains decoding to it.
fn llama_cpp_python(_: &str, body: &J) -> Scripted {
    match form_of(body) {
        "json_schema" => Scripted::status(
            500,
            r#"{"error": {"message": "[{'type': 'literal_error', 'loc': ('body', 'response_format', 'type'), 'msg': \"Input should be 'text' or 'json_object'\", 'input': 'json_schema', 'ctx': {'expected': \"'text' or 'json_object'\"}}]", "type": "internal_server_error", "param": null, "code": null}}"#,
        ),
        "json_object+schema" => Scripted::ok(&schema_reply(&schema_of(body), value_for(body))),
        "json_object" => Scripted::ok(r#"{"materials": []}"#),
        _ => Scripted::ok("Plastic, I think."),
    }
}

/// A vLLM whose guided-decoding backend cannot take the schema's features (400, vLLM's error
/// shape), and which answers `json_object` with free JSON.
fn vllm(_: &str, body: &J) -> Scripted {
    match form_of(body) {
        "json_schema" | "json_object+schema" => Scripted::status(
            400,
            r#"{"object": "error", "message": "The provided JSON schema contains features not supported by xgrammar.", "type": "BadRequestError", "param": null, "code": 400}"#,
        ),
        "json_object" => {
            let v = value_for(body);
            Scripted::ok(&json!({ "polypropylene": v, "ABS": v * 1.1, "PVC": v * 1.4, "steel": v * 8.0, "rubber": v * 1.2 }).to_string())
        }
        _ => Scripted::ok("(polypropylene: 890-920 kg/m^3)"),
    }
}

const GRAPH: &str = r#"Graph(
    name: "structured",
    params: {
        "url": Str(default: "http://127.0.0.1:9/v1"),
        "provider": Str(default: "openai"),
        "structured": Str(default: "auto"),
        "prompt": Str(default: ""),
        "model": Str(default: "m"),
        "tries": Int(default: 2, min: 1),
        "seed": Int(default: 100),
    },
    nodes: [
        Node(id: "load", kind: "load_scene", params: { "path": "box" }),
        Node(id: "caption", kind: "caption", params: { "source": "fixed", "text": "a red plastic storage box" }, inputs: { "scene": "load.scene" }),
        Node(id: "density", kind: "propose_materials", params: {
            "provider": Param("provider"), "base_url": Param("url"), "structured": Param("structured"),
            "prompt": Param("prompt"), "http_retries": 4, "backoff_s": 0.5, "tries": Param("tries"), "model": Param("model"),
            "seed": Param("seed"),
        }, inputs: { "caption": "caption.caption" }),
        Node(id: "thickness", kind: "propose_thickness", params: {
            "provider": Param("provider"), "base_url": Param("url"), "structured": Param("structured"), "http_retries": 4, "backoff_s": 0.5,
            "tries": Param("tries"), "model": Param("model"), "seed": Param("seed"),
        }, inputs: { "caption": "caption.caption", "materials": "density.materials" }),
    ],
    outputs: { "density": "density.materials", "thickness": "thickness.thickness" },
)"#;

/// A test folder with `g.ron` ([`GRAPH`]) and a small synthetic scene for it.
fn setup(name: &str) -> n2p_tests::harness::Dir {
    let d = dir(name);
    let desc = crate::repo().join("graphs/scenes/plastic_box.ron");
    d.cmd(&["scene", "synth", &desc.to_string_lossy(), "--out", "box", "--views", "2", "--size", "16"]).ok();
    d.create("g.ron", GRAPH);
    d
}

/// A fake server's answer to a request (its path and body).
type Responder = fn(&str, &J) -> Scripted;

struct Run {
    ran: n2p_tests::harness::Ran,
    density: J,
    thickness: J,
}

fn run(d: &n2p_tests::harness::Dir, url: &str, extra: &[&str]) -> Run {
    let url = format!("url={url}");
    let mut args = vec!["graph", "run", "g.ron", "--json", "--set", url.as_str()];
    args.extend_from_slice(extra);
    let ran = d.cmd(&args).ok();
    let out = |name: &str| -> J {
        let digest = ran.summary()["outputs"][name][0].as_str().expect("digest").to_string();
        serde_json::from_str(&d.cmd(&["cache", "cat", &digest]).ok().stdout).expect("json")
    };
    Run { density: out("density"), thickness: out("thickness"), ran }
}

fn forms(requests: &[Recorded]) -> Vec<&'static str> {
    requests.iter().map(|r| form_of(&r.body)).collect()
}

#[test]
fn auto_finds_the_richest_form_each_server_takes_without_spending_retries() {
    let d = setup("structured-negotiation");
    // (server, the forms asked in order, the form taken)
    let servers: [(&str, Responder, &[&str], &str); 3] = [
        ("openai", openai, &["json_schema", "json_schema"], "json_schema"),
        ("llama-cpp-python", llama_cpp_python, &["json_schema", "json_object+schema", "json_object+schema"], "json_object+schema"),
        ("vllm", vllm, &["json_schema", "json_object+schema", "json_object", "json_object"], "json_object"),
    ];
    for (name, responder, asked, taken) in servers {
        let server = FakeLlm::start_routed(responder);
        let r = run(&d, &server.url, &[]);
        // Each form is asked once: a refusal is not retried (http_retries is 4), and the
        // thickness node starts where the density node ended (remembered for the run).
        assert_eq!(forms(&server.requests()), asked, "{name}");
        assert_eq!(r.density["structured"], taken, "{name}: {}", r.density);
        assert_eq!(r.thickness["structured"], taken, "{name}");
        assert_eq!(r.density["entries"].as_array().expect("entries").len(), 5, "{name}");
        let notes = r.ran.summary()["notes"].to_string();
        if asked.len() > 2 {
            assert!(notes.contains("the server refused the reply format json_schema"), "{name}: {notes}");
        }
        // A new prompt re-runs the density node in a new process: the cache remembers the form.
        let before = server.count();
        let again = run(&d, &server.url, &["--set", "prompt=List {k} materials of this object with their densities."]);
        assert_eq!(forms(&server.requests()[before..]), [taken], "{name}: asked again in the form taken");
        assert_eq!(again.density["structured"], taken);
    }
}

#[test]
fn a_fixed_form_is_sent_alone_and_a_refusal_of_it_says_what_to_do() {
    let d = setup("structured-fixed");
    let server = FakeLlm::start_routed(llama_cpp_python);
    let e = d.cmd(&["graph", "run", "g.ron", "--set", &format!("url={}", server.url), "--set", "structured=json_schema"]).expect_code(3);
    e.assert_stderr_has("the server refused response_format json_schema (HTTP 500)")
        .assert_stderr_has("Input should be 'text' or 'json_object'")
        .assert_stderr_has("use `structured: auto`");
    assert_eq!(server.count(), 1, "a refusal is not retried");
    // `text` sends no response_format; the prose the server gives is refused, every reply listed.
    let e = d.cmd(&["graph", "run", "g.ron", "--set", &format!("url={}", server.url), "--set", "structured=text"]).expect_code(3);
    assert!(server.requests()[1..].iter().all(|r| r.body.get("response_format").is_none()));
    e.assert_stderr_has("no usable density reply after 2 tries:").assert_stderr_has("reply 2: \"Plastic, I think.\"");
    // Regression: the forced `text` was remembered as the form the server takes, so `auto`
    // never asked for the schema again.
    let before = server.count();
    run(&d, &server.url, &["--set", "prompt=after text"]);
    assert_eq!(forms(&server.requests()[before..before + 2]), ["json_schema", "json_object+schema"]);
}

#[test]
fn a_structured_reply_that_breaks_the_schema_is_asked_again_with_the_reason() {
    let d = setup("structured-feedback");
    let server = FakeLlm::start_routed(openai);
    // Four materials where five were asked for, then a density in g/cm^3 read as kg/m^3.
    server.push(Scripted::ok(r#"{"materials": [{"material": "a", "low": 1, "high": 2}, {"material": "b", "low": 1, "high": 2}, {"material": "c", "low": 1, "high": 2}, {"material": "d", "low": 1, "high": 2}]}"#));
    let r = run(&d, &server.url, &[]);
    let reqs = server.requests();
    assert_eq!(forms(&reqs), ["json_schema", "json_schema", "json_schema"]);
    assert!(reqs[1].text().contains("`materials` holds 4 entries, the schema asks for 5"), "{}", reqs[1].text());
    assert_eq!(r.density["replies"].as_array().expect("replies").len(), 2);
    // The thickness schema makes each proposed name a required key: none can repeat or be
    // skipped.
    let thickness_schema = schema_of(&reqs[2].body);
    let by_name = &thickness_schema["properties"]["materials"];
    assert_eq!(by_name["type"], "object", "{thickness_schema}");
    assert_eq!(by_name["required"], json!(["polypropylene", "ABS", "PVC", "steel", "rubber"]));
    assert_eq!(r.thickness["entries"][4]["name"], "rubber");
    // A name given twice is refused with the name, and asked again.
    let server = FakeLlm::start_routed(openai);
    let twice: Vec<J> =
        ["oak", "steel", "oak", "glass", "felt"].iter().map(|n| json!({ "material": n, "low": 500, "high": 900 })).collect();
    server.push(Scripted::ok(&json!({ "materials": twice }).to_string()));
    run(&d, &server.url, &["--set", "prompt=twice"]);
    assert!(server.requests()[1].text().contains("`oak` is named twice: name each material once"), "{}", server.requests()[1].text());
    let server = FakeLlm::start_routed(openai);
    let bad: Vec<J> = (0..5).map(|i| json!({ "material": format!("m{i}"), "low": 30000 + i, "high": 40000 })).collect();
    server.push(Scripted::ok(&json!({ "materials": bad }).to_string()));
    server.push(Scripted::ok(&json!({ "materials": bad }).to_string()));
    let e = d.cmd(&["graph", "run", "g.ron", "--set", &format!("url={}", server.url), "--set", "prompt=again"]).expect_code(3);
    e.assert_stderr_has("no usable density reply after 2 tries (asked as json_schema)").assert_stderr_has("outside the plausible");
}

#[test]
fn ollamas_native_api_gets_the_schema_as_its_format() {
    let d = setup("structured-ollama");
    let server = FakeLlm::start_routed(|path, body| {
        if path != "/api/chat" {
            return Scripted::status(404, r#"{"error": "404 page not found"}"#);
        }
        match &body["format"] {
            J::Object(_) => Scripted::ollama(&schema_reply(&body["format"], value_for(body))),
            _ => Scripted::ollama("Plastic."),
        }
    });
    let root = server.url.trim_end_matches("/v1").to_string();
    let r = run(&d, &root, &["--set", "provider=ollama"]);
    let reqs = server.requests();
    assert!(reqs.iter().all(|r| r.path == "/api/chat"), "{:?}", reqs.iter().map(|r| &r.path).collect::<Vec<_>>());
    assert_eq!(reqs[0].body["format"]["properties"]["materials"]["maxItems"], 5);
    assert_eq!(reqs[0].body["stream"], false);
    assert_eq!(reqs[0].body["options"]["seed"], 100);
    assert_eq!(r.density["provider"], "ollama");
    assert_eq!(r.density["structured"], "json_schema");
    assert_eq!(r.thickness["entries"].as_array().expect("entries").len(), 5);
}

/// Runs only when `N2P_TEST_LLM_URL` names a real OpenAI-compatible server (docs/materials.md
/// starts llama-cpp-python's with SmolLM2-135M): `structured: auto` ends with K materials
/// parsed from a constrained reply, whatever their values; `structured: text` fails with every
/// prose reply listed.
#[test]
fn a_real_server_holds_the_format_when_one_is_configured() {
    let Ok(url) = std::env::var("N2P_TEST_LLM_URL") else {
        eprintln!("N2P_TEST_LLM_URL is not set; skipping the real-server test");
        return;
    };
    let model = format!("model={}", std::env::var("N2P_TEST_LLM_MODEL").unwrap_or_else(|_| "default".into()));
    let d = setup("structured-real");
    let t = std::time::Instant::now();
    let url_set = format!("url={url}");
    let e = d
        .cmd(&["graph", "run", "g.ron", "--set", &url_set, "--set", &model, "--set", "structured=text", "--set", "prompt=plain"])
        .expect_code(3);
    eprintln!("structured text: failed as expected in {:.1} s", t.elapsed().as_secs_f64());
    e.assert_stderr_has("no usable density reply after 2 tries:").assert_stderr_has("reply 2: ");
    // Both nodes, over seeds: a small model does not give usable values every time; the share
    // of seeds whose run gives both dictionaries is held to a floor (N2P_TEST_LLM_SEEDS seeds,
    // default 10; N2P_TEST_LLM_MIN_SHARE, default 0.1). SmolLM2-135M (Q4_1, llama-cpp-python
    // 0.3.38) passed 1 of 10 on 2026-12-22: the schema held every reply's shape, and no name
    // repeated; 7 failed on a low above its high after 5 tries, 1 on a negative value, 1 on a
    // number out of JSON's range, 1 on the model's 2048-token context.
    let seeds: u32 = std::env::var("N2P_TEST_LLM_SEEDS").ok().and_then(|v| v.parse().ok()).unwrap_or(10);
    let floor: f64 = std::env::var("N2P_TEST_LLM_MIN_SHARE").ok().and_then(|v| v.parse().ok()).unwrap_or(0.1);
    let mut passed = 0;
    for seed in 1..=seeds {
        let seed_set = format!("seed={seed}");
        let ran =
            d.cmd(&["graph", "run", "g.ron", "--json", "--set", &url_set, "--set", &model, "--set", "tries=5", "--set", &seed_set]).run();
        let ok = ran.code == Some(0) && {
            let out = |name: &str| -> J {
                let digest = ran.summary()["outputs"][name][0].as_str().unwrap_or_default().to_string();
                serde_json::from_str(&d.cmd(&["cache", "cat", &digest]).ok().stdout).unwrap_or(J::Null)
            };
            let (density, thickness) = (out("density"), out("thickness"));
            let count = |v: &J| v["entries"].as_array().map_or(0, Vec::len);
            // The server refuses json_schema; a structured form must still have been taken.
            assert_ne!(density["structured"], "text", "seed {seed}: a structured form was taken");
            count(&density) == 5 && count(&thickness) == 5
        };
        let failure = ran.summary()["failures"][0]["error"].as_str().map(|e| {
            let last = e.lines().rev().find(|l| l.contains("->")).unwrap_or(e);
            format!("{}: {}", ran.summary()["failures"][0]["node"], last.trim())
        });
        eprintln!("seed {seed}: {}", if ok { "both dictionaries".to_string() } else { format!("failed: {}", failure.unwrap_or_default()) });
        passed += usize::from(ok);
    }
    let share = passed as f64 / seeds.max(1) as f64;
    eprintln!("structured auto on both nodes: {passed} of {seeds} seeds");
    assert!(share >= floor, "{passed} of {seeds} seeds gave both dictionaries; the floor is {floor}");
}
