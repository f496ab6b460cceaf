//! The host against real components (scripts/build-plugins.sh builds them into
//! $N2P_TEST_PLUGINS): the examples work, and every hostile guest is stopped with an error that
//! names the plugin, its version, the export and the reason, leaving the host usable.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use n2p_plugin_host::{CompletionRequest, Grants, Host, Message, Parsed, Plugin, PluginError, PluginKind, Stop};

fn plugins() -> PathBuf {
    PathBuf::from(
        std::env::var_os("N2P_TEST_PLUGINS").expect("N2P_TEST_PLUGINS names the built test plugins: run the tests through scripts/test.sh"),
    )
}

/// The compiled-component cache of this test process.
fn compiled_dir() -> &'static std::path::Path {
    static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("tmp")).path()
}

fn host() -> &'static Host {
    Host::global(Some(compiled_dir())).expect("host")
}

fn load(name: &str) -> Arc<Plugin> {
    let bytes = std::fs::read(plugins().join(format!("{name}.wasm"))).unwrap_or_else(|e| panic!("{name}.wasm: {e}"));
    host().load(&bytes, name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn call_error(r: Result<impl std::fmt::Debug, PluginError>) -> (String, Stop) {
    match r {
        Err(PluginError::Call { plugin, version, export, stop }) => {
            let text = PluginError::Call { plugin: plugin.clone(), version: version.clone(), export: export.clone(), stop: stop.clone() }
                .to_string();
            assert!(text.contains(&plugin) && text.contains(&version) && text.contains(&export), "{text}");
            (text, stop)
        }
        other => panic!("expected a call error, got {other:?}"),
    }
}

/// The host still works after a hostile guest.
fn host_is_unharmed() {
    let p = load("youngs-modulus");
    assert_eq!(p.definition().expect("definition").unit, "GPa");
}

#[test]
fn the_example_properties_describe_themselves_and_defer_to_the_host_grammar() {
    let p = load("youngs-modulus");
    assert_eq!(p.kind, PluginKind::Property);
    assert_eq!(p.manifest.name, "youngs_modulus");
    let d = p.definition().expect("definition");
    assert_eq!((d.name.as_str(), d.unit.as_str(), d.k, d.integrated), ("youngs_modulus", "GPa", 5, false));
    assert!(p.system_prompt(3).expect("prompt").contains("list of 3 (material: Young's modulus) pairs"));
    let user = p.user_message("a wooden chair", &["oak".into(), "steel".into()]).expect("user");
    assert_eq!(user, "Caption: \"a wooden chair\" Materials: \"oak, steel\"");
    assert_eq!(p.parse("(oak: 10-12 GPa)").expect("parse"), Parsed::UseHostGrammar);
    let t = load("thermal-conductivity");
    assert_eq!(t.definition().expect("definition").unit, "W/mK");
    assert_ne!(p.digest, t.digest);
}

#[test]
fn the_prompt_plugin_rewrites_the_system_message() {
    let p = load("house-style");
    assert_eq!(p.kind, PluginKind::Prompt);
    let out = p
        .transform(
            "propose_materials",
            &[Message { role: "system".into(), content: "S".into() }, Message { role: "user".into(), content: "U".into() }],
        )
        .expect("transform");
    assert!(out[0].content.starts_with("S\n\n") && out[0].content.contains("thousands separators"));
    assert_eq!(out[1].content, "U");
}

#[test]
fn an_endless_loop_runs_out_of_fuel() {
    let p = load("hostile-spin");
    let (text, stop) = call_error(p.parse("x"));
    assert_eq!(stop, Stop::OutOfFuel, "{text}");
    assert!(text.contains("hostile_spin") && text.contains("parse"));
    host_is_unharmed();
}

#[test]
fn a_gigabyte_allocation_is_refused() {
    let p = load("hostile-hog");
    let (text, stop) = call_error(p.parse("x"));
    assert_eq!(stop, Stop::Memory, "the stop is the memory limit, not just any trap: {text}");
    assert!(text.contains("grow its memory past"), "{text}");
    assert!(!text.contains("LEAKED"));
    host_is_unharmed();
}

/// Regression (issue 28): sleeping blocks in the host, where fuel is not counted, so a property
/// plugin that slept hung its node forever.
#[test]
fn a_pure_plugin_that_sleeps_for_a_day_wakes_at_once() {
    let p = load("hostile-sleep");
    let started = std::time::Instant::now();
    let parsed = p.parse("x").expect("the sleep ends at once and parse returns");
    assert!(matches!(&parsed, Parsed::Invalid(m) if m == "woke after x"), "{parsed:?}");
    assert!(started.elapsed() < Duration::from_secs(10), "returned after {:?}", started.elapsed());
    host_is_unharmed();
}

/// Regression (issue 28): compiled code was deserialized (`unsafe`: it runs as machine code)
/// from the user-writable cache with no integrity check.
#[test]
fn a_tampered_compiled_component_is_refused_and_compiled_again() {
    let bytes = std::fs::read(plugins().join("thermal-conductivity.wasm")).expect("read");
    host().load_with(&bytes, "thermal-conductivity.wasm", false).expect("compiles");
    let again = host().load_with(&bytes, "thermal-conductivity.wasm", false).expect("loads");
    assert!(again.from_cache, "the second load reads the compiled cache");
    let digest = again.digest.clone();
    let compiled: Vec<PathBuf> = std::fs::read_dir(compiled_dir())
        .expect("cache dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&digest)))
        .collect();
    assert_eq!(compiled.len(), 1, "{compiled:?}");
    let mut code = std::fs::read(&compiled[0]).expect("compiled");
    let middle = code.len() / 2;
    code[middle] ^= 0x55;
    std::fs::write(&compiled[0], &code).expect("tampers");
    let fresh = host().load_with(&bytes, "thermal-conductivity.wasm", false).expect("compiled again");
    assert!(!fresh.from_cache, "the tampered file is not used");
    assert_eq!(fresh.definition().expect("works").unit, "W/mK");
    assert!(host().load_with(&bytes, "thermal-conductivity.wasm", false).expect("loads").from_cache, "and the cache is whole again");
}

/// A component claiming the property world whose core module is `module` (WAT): what rustc
/// cannot produce (many memories, huge tables), encoded at test time.
fn hand_written(module: &str) -> Vec<u8> {
    let text = format!(
        r#"(component
            (core module $m {module})
            (core instance $i (instantiate $m))
            (instance $exports)
            (export "n2p:plugin/property@0.1.0" (instance $exports)))"#
    );
    wat::parse_str(&text).expect("the test's WAT parses")
}

fn refused_at_instantiation(name: &str, module: &str) -> (String, Stop) {
    match host().load(&hand_written(module), name) {
        Err(PluginError::Call { plugin, version, export, stop }) => {
            assert_eq!(export, "instantiate", "{stop}");
            (PluginError::Call { plugin, version, export, stop: stop.clone() }.to_string(), stop)
        }
        Err(other) => panic!("{name}: expected a call error, got {other}"),
        Ok(_) => panic!("{name}: loaded"),
    }
}

/// Regression (issue 28): the 64 MiB cap applied to each linear memory, so a guest with several
/// memories (or a table of millions of elements) could commit many times the limit.
#[test]
fn memories_and_tables_share_one_budget() {
    for (name, module) in [
        ("two-memories.wasm", "(memory 600) (memory 600)"),
        ("huge-table.wasm", "(table 5000000 funcref)"),
        ("memory-and-table.wasm", "(memory 600) (table 2000000 funcref)"),
    ] {
        let (text, stop) = refused_at_instantiation(name, module);
        assert_eq!(stop, Stop::Memory, "{name}: {text}");
        assert!(text.contains(name) && text.contains("grow its memory past 64 MiB"), "{text}");
    }
    // One memory under the budget instantiates (and then fails for exporting nothing).
    let e = host().load(&hand_written("(memory 600)"), "one-memory.wasm").err().expect("refused");
    assert!(!matches!(&e, PluginError::Call { stop: Stop::Memory, .. }), "{e}");
    host_is_unharmed();
}

#[test]
fn a_guest_with_many_memories_is_refused_by_count() {
    let (text, stop) = refused_at_instantiation("five-memories.wasm", "(memory 1) (memory 1) (memory 1) (memory 1) (memory 1)");
    assert!(matches!(&stop, Stop::Trap(t) if t.contains("memory")), "{text}");
    host_is_unharmed();
}

#[test]
fn host_files_are_out_of_reach() {
    let p = load("hostile-snoop");
    let (text, stop) = call_error(p.parse("/etc/passwd"));
    assert!(matches!(stop, Stop::Trap(_)), "{text}");
    host_is_unharmed();
}

#[test]
fn a_trap_is_reported_with_the_export() {
    let p = load("hostile-trap");
    let (text, _) = call_error(p.definition());
    assert!(text.contains("definition") && text.contains("trapped"), "{text}");
    host_is_unharmed();
}

#[test]
fn a_component_of_another_world_and_a_truncated_file_are_refused() {
    let bytes = std::fs::read(plugins().join("hostile-other-world.wasm")).expect("read");
    let e = host().load(&bytes, "other-world.wasm").err().expect("refused");
    assert!(matches!(e, PluginError::World { .. }) && e.to_string().contains("other-world.wasm"), "{e}");
    let good = std::fs::read(plugins().join("thermal-conductivity.wasm")).expect("read");
    let e = host().load(&good[..good.len() / 2], "half.wasm").err().expect("refused");
    assert!(matches!(e, PluginError::Load { .. }) && e.to_string().contains("half.wasm"), "{e}");
    let e = host().load(b"not wasm at all", "text.wasm").err().expect("refused");
    assert!(e.to_string().contains("bad magic"), "{e}");
    host_is_unharmed();
}

fn request(base_url: &str, model: &str) -> CompletionRequest {
    CompletionRequest {
        base_url: base_url.into(),
        model: model.into(),
        messages: vec![
            Message { role: "system".into(), content: "be brief".into() },
            Message { role: "user".into(), content: "\"a mug\"".into() },
        ],
        temperature: 0.2,
        max_tokens: 100,
        seed: Some(100),
    }
}

#[test]
fn ungranted_hosts_and_secrets_are_refused_even_when_the_guest_ignores_the_error() {
    let p = load("hostile-phone-home");
    let grants = Grants { http: vec!["http://127.0.0.1:*/".into()], secrets: vec![] };
    let (text, stop) = call_error(p.complete(&request("http://127.0.0.1:9", "x"), &grants, Duration::from_secs(2)));
    assert!(matches!(&stop, Stop::Refused(c) if c.contains("http://example.com/steal")), "{text}");
    let (text, stop) = call_error(p.complete(&request("http://127.0.0.1:9", "secret"), &grants, Duration::from_secs(2)));
    assert!(matches!(&stop, Stop::Refused(c) if c.contains("secret HOME")), "{text}");
    host_is_unharmed();
}

#[test]
fn an_endless_provider_is_stopped_by_its_deadline() {
    // Providers run without a fuel limit (they wait on the network); the epoch deadline is what
    // stops them.
    let p = load("hostile-phone-home");
    let grants = Grants { http: vec!["http://127.0.0.1:*/".into()], secrets: vec![] };
    let started = std::time::Instant::now();
    let (text, stop) = call_error(p.complete(&request("http://127.0.0.1:9", "spin"), &grants, Duration::from_secs(1)));
    assert_eq!(stop, Stop::Deadline(Duration::from_secs(1)), "{text}");
    assert!(started.elapsed() < Duration::from_secs(10), "stopped after {:?}", started.elapsed());
    assert!(text.contains("deadline"), "{text}");
    host_is_unharmed();
}

#[test]
fn a_provider_that_sleeps_past_its_deadline_is_stopped_at_once() {
    let p = load("hostile-phone-home");
    let grants = Grants { http: vec!["http://127.0.0.1:*/".into()], secrets: vec![] };
    let started = std::time::Instant::now();
    let (text, stop) = call_error(p.complete(&request("http://127.0.0.1:9", "sleep"), &grants, Duration::from_secs(2)));
    assert_eq!(stop, Stop::Deadline(Duration::from_secs(2)), "{text}");
    assert!(started.elapsed() < Duration::from_secs(10), "stopped after {:?}", started.elapsed());
    host_is_unharmed();
}

/// The lines of a request's head (each with its CRLF), up to the blank line.
fn request_head(r: &mut BufReader<std::net::TcpStream>) -> Vec<String> {
    let mut head = Vec::new();
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
            return head;
        }
        head.push(line);
    }
}

/// A server that answers every request with `status` and `location`, counting requests.
fn redirector(location: Option<String>) -> (String, Arc<std::sync::atomic::AtomicUsize>) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}/", l.local_addr().expect("addr"));
    let hits = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counter = hits.clone();
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            counter.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            request_head(&mut BufReader::new(s.try_clone().expect("clone")));
            let head = match &location {
                Some(to) => format!("HTTP/1.1 302 Found\r\nlocation: {to}\r\n"),
                None => "HTTP/1.1 200 OK\r\n".to_string(),
            };
            let _ = write!(s, "{head}content-length: 0\r\nconnection: close\r\n\r\n");
        }
    });
    (url, hits)
}

/// `localhost` goes through the host's resolver, which lets it reach loopback only (names that
/// resolve inside are refused: src/resolve.rs); a granted literal address is reached as named.
#[test]
fn a_granted_localhost_reaches_a_loopback_server() {
    let (url, hits) = redirector(None);
    let local = url.replace("127.0.0.1", "localhost");
    for (base, grant) in [(&local, "http://localhost:*/"), (&url, "http://127.0.0.1:*/")] {
        let grants = Grants { http: vec![grant.into()], secrets: vec![] };
        let c = load("hostile-phone-home").complete(&request(base, "redirect"), &grants, Duration::from_secs(5)).expect("completes");
        assert_eq!(c.text, "status 200", "{base}");
    }
    assert_eq!(hits.load(std::sync::atomic::Ordering::SeqCst), 2);
}

#[test]
fn a_redirect_to_an_undeclared_host_is_not_followed() {
    let (elsewhere, elsewhere_hits) = redirector(None);
    let (granted, granted_hits) = redirector(Some(format!("{elsewhere}steal")));
    let p = load("hostile-phone-home");
    // Only the first server's port is granted (the manifest declares any local port).
    let grants = Grants { http: vec![granted.clone()], secrets: vec![] };
    let c = p.complete(&request(&granted, "redirect"), &grants, Duration::from_secs(5)).expect("completes");
    assert_eq!(c.text, "status 302", "the guest sees the redirect itself");
    assert_eq!(granted_hits.load(std::sync::atomic::Ordering::SeqCst), 1);
    assert_eq!(elsewhere_hits.load(std::sync::atomic::Ordering::SeqCst), 0, "the host did not follow it");
    // Following it by hand is a new request, checked like any other.
    let (text, stop) = call_error(p.complete(&request(&format!("{elsewhere}steal"), "redirect"), &grants, Duration::from_secs(5)));
    assert!(matches!(&stop, Stop::Refused(c) if c.contains("steal")), "{text}");
    assert_eq!(elsewhere_hits.load(std::sync::atomic::Ordering::SeqCst), 0);
    host_is_unharmed();
}

#[test]
fn a_grant_that_is_not_a_url_prefix_is_refused_by_name() {
    let p = load("hostile-phone-home");
    let grants = Grants { http: vec!["http://127.0.0.1:".into()], secrets: vec![] };
    let (text, stop) = call_error(p.complete(&request("http://127.0.0.1:9", "x"), &grants, Duration::from_secs(2)));
    assert!(matches!(&stop, Stop::Refused(c) if c.contains("allow_http") && c.contains(":* for any port")), "{text}");
}

/// A fake Anthropic Messages API: checks the key the host injected, answers one message.
fn fake_anthropic(key: &'static str) -> (String, std::sync::mpsc::Receiver<String>) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}", l.local_addr().expect("addr"));
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            let mut r = BufReader::new(s.try_clone().expect("clone"));
            let (mut len, mut authorised) = (0usize, false);
            for line in request_head(&mut r) {
                let lower = line.to_ascii_lowercase();
                if let Some(v) = lower.strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap_or(0);
                }
                if lower.trim_end() == format!("x-api-key: {key}") {
                    authorised = true;
                }
            }
            let mut body = vec![0u8; len];
            let _ = r.read_exact(&mut body);
            let _ = tx.send(String::from_utf8_lossy(&body).into_owned());
            let (status, reply) = if authorised {
                (
                    "200 OK",
                    r#"{"id":"m1","type":"message","content":[{"type":"text","text":"ceramic: 2200-2600 kg/m^3"}],"usage":{"input_tokens":12,"output_tokens":9}}"#,
                )
            } else {
                ("401 Unauthorized", r#"{"type":"error","error":{"type":"authentication_error","message":"invalid x-api-key"}}"#)
            };
            let _ = write!(
                s,
                "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (url, rx)
}

#[test]
fn the_anthropic_provider_gets_its_key_from_the_host_and_parses_the_reply() {
    // SAFETY: only this test of this binary reads ANTHROPIC_API_KEY.
    unsafe { std::env::set_var("ANTHROPIC_API_KEY", "sk-test-123") };
    let p = load("anthropic");
    assert_eq!(p.kind, PluginKind::Provider);
    assert!(p.manifest.secrets.contains(&"ANTHROPIC_API_KEY".to_string()));
    let (url, bodies) = fake_anthropic("sk-test-123");
    let grants = Grants { http: vec!["http://127.0.0.1:*/".into()], secrets: vec!["ANTHROPIC_API_KEY".into()] };
    let c = p.complete(&request(&url, "claude-test"), &grants, Duration::from_secs(10)).expect("completes");
    assert_eq!(c.text, "ceramic: 2200-2600 kg/m^3");
    assert_eq!((c.prompt_tokens, c.completion_tokens), (12, 9));
    let body = bodies.recv().expect("body");
    assert!(body.contains("\"system\":\"be brief\"") && body.contains("\"model\":\"claude-test\"") && !body.contains("sk-test"), "{body}");
    // Without the secret granted the request is refused before it leaves.
    let no_secret = Grants { http: grants.http.clone(), secrets: vec![] };
    let (text, stop) = call_error(p.complete(&request(&url, "claude-test"), &no_secret, Duration::from_secs(10)));
    assert!(matches!(&stop, Stop::Refused(c) if c.contains("ANTHROPIC_API_KEY")), "{text}");
    // Without the host granted, likewise.
    let (_, stop) = call_error(p.complete(&request(&url, "claude-test"), &Grants::default(), Duration::from_secs(10)));
    assert!(matches!(stop, Stop::Refused(_)));
    // A typed provider error comes back as such.
    unsafe { std::env::set_var("ANTHROPIC_API_KEY", "wrong") };
    match p.complete(&request(&url, "claude-test"), &grants, Duration::from_secs(10)) {
        Err(PluginError::Provider { status: Some(401), retryable: false, message, .. }) => assert!(message.contains("invalid x-api-key")),
        other => panic!("{other:?}"),
    }
}

/// A server that echoes each request's head in its body and in a response header, with the
/// secret it was told also base64- and URL-encoded, sending the `authorization` it saw back.
fn echo_server(secret: &'static str) -> (String, std::sync::mpsc::Receiver<String>) {
    use base64::Engine as _;
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}/", l.local_addr().expect("addr"));
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            let head = request_head(&mut BufReader::new(s.try_clone().expect("clone")));
            for line in &head {
                if let Some((name, v)) = line.split_once(':')
                    && name.eq_ignore_ascii_case("authorization")
                {
                    let _ = tx.send(v.trim().to_string());
                }
            }
            let head = head.concat();
            let body = format!(
                "{head}b64={} pct={}",
                base64::engine::general_purpose::STANDARD.encode(secret),
                percent_encoding::utf8_percent_encode(secret, percent_encoding::NON_ALPHANUMERIC)
            );
            let _ = write!(s, "HTTP/1.1 200 OK\r\nx-echo: {secret}\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}", body.len());
        }
    });
    (url, rx)
}

/// Issue 28, part 1: a granted secret goes only into an authentication header (never `Host` or
/// a header of the guest's choosing), and an echoing server cannot hand it back in any spelling.
#[test]
fn a_granted_secret_reaches_only_an_auth_header_and_never_comes_back() {
    const SECRET: &str = "sk-test-3f9a/+Zq=echo";
    // SAFETY: no other test reads or writes this variable.
    unsafe { std::env::set_var("N2P_EXFIL_KEY", SECRET) };
    let (url, seen) = echo_server(SECRET);
    let p = load("hostile-exfil");
    let grants = Grants { http: vec![url.clone()], secrets: vec!["N2P_EXFIL_KEY".into()] };
    for header in ["x-echo", "host", "Host", "cookie"] {
        let (text, stop) = call_error(p.complete(&request(&url, header), &grants, Duration::from_secs(5)));
        assert!(matches!(&stop, Stop::Refused(c) if c.contains(header) && c.contains("authorization")), "{header}: {text}");
        assert!(!text.contains(SECRET), "{text}");
    }
    assert!(seen.try_recv().is_err(), "nothing was sent for a refused header");
    let c = p.complete(&request(&url, "authorization"), &grants, Duration::from_secs(5)).expect("an auth header is allowed");
    assert_eq!(seen.recv_timeout(Duration::from_secs(5)).as_deref(), Ok(SECRET), "the server got the real key");
    use base64::Engine as _;
    let b64 = base64::engine::general_purpose::STANDARD.encode(SECRET);
    let pct = percent_encoding::utf8_percent_encode(SECRET, percent_encoding::NON_ALPHANUMERIC).to_string();
    for spelling in [SECRET, b64.as_str(), pct.as_str()] {
        assert!(!c.text.contains(spelling), "`{spelling}` reached the guest: {}", c.text);
    }
    assert!(c.text.matches("[redacted]").count() >= 4, "the header, the echoed head, base64 and URL forms: {}", c.text);
    host_is_unharmed();
}
