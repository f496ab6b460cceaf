//! A cache shared through a real S3 wire-protocol server (moto on 127.0.0.1), and batches split
//! with `--shard`: round trips, a second machine, shards then a gather, an outage, corruption,
//! first-writer-wins replies and a planted secret.

use std::path::Path;
use std::time::Duration;

use n2p_engine::store::{ActionRecord, RECORD_FORMAT, RecordError, RecordKey, frame};
use n2p_tests::harness::{Dir, Ran, TestCommand, finish};
use n2p_tests::s3::{S3Server, SECRET_KEY};

use crate::{dir, output_digest, write_scenes};

const SCENE_NAMES: [&str; 6] = ["a", "b", "c", "d", "e", "f"];

fn scenes(name: &str) -> Dir {
    let d = dir(name);
    write_scenes(&d, &SCENE_NAMES);
    d
}

/// A command against the bucket with its own local directory (one per simulated machine).
fn on(s3: &S3Server, d: &Dir, machine: &str, args: &[&str]) -> TestCommand {
    let url = s3.url("cache");
    let local = d.root.join("machines").join(machine).display().to_string();
    let mut full = vec!["--cache", &url, "--local-cache", &local];
    full.extend(args);
    s3.apply(d.cmd(&full))
}

fn started_except_loaders(r: &Ran) -> Vec<String> {
    r.nodes_with("node_started").into_iter().filter(|n| !n.ends_with("/load")).collect()
}

fn contains_bytes(path: &Path, needle: &[u8]) -> bool {
    let mut found = false;
    for e in std::fs::read_dir(path).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            found |= contains_bytes(&p, needle);
        } else if let Ok(bytes) = std::fs::read(&p) {
            found |= bytes.windows(needle.len()).any(|w| w == needle);
        }
    }
    found
}

#[test]
fn a_bucket_cache_round_trips_and_a_second_machine_gets_every_hit_without_the_secret_anywhere() {
    let s3 = S3Server::start("n2p-roundtrip");
    let d = scenes("s3-roundtrip");
    let first = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(first.nodes_with("node_finished").len(), 13, "{}", first.dump());
    let keys = s3.keys();
    assert!(keys.iter().any(|k| k == "cache/VERSION"), "{keys:?}");
    assert!(keys.iter().filter(|k| k.starts_with("cache/actions/")).count() >= 7, "pure nodes' records are shared: {keys:?}");
    let all = output_digest(&first, "all");
    assert!(keys.contains(&format!("cache/blobs/{}/{all}", &all[..2])), "{keys:?}");

    // The same machine again: everything local.
    let again = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(started_except_loaders(&again), Vec::<String>::new());
    assert_eq!(again.summary()["cached_remote"], 0, "{}", again.dump());

    // A second machine, an empty local directory: every pure node is a remote hit.
    let second = on(&s3, &d, "two", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(started_except_loaders(&second), Vec::<String>::new(), "{}", second.dump());
    assert_eq!(second.summary()["cached_remote"], 7, "{}", second.dump());
    assert_eq!(output_digest(&second, "all"), all);
    let cat = on(&s3, &d, "three", &["cache", "cat", &all]).ok();
    assert_eq!(cat.stdout, "SCENE A|SCENE B|SCENE C|SCENE D|SCENE E|SCENE F");
    // With every log line on, too (the HTTP stack's included).
    let human = on(&s3, &d, "four", &["graph", "run", "g.ron"]).env("RUST_LOG", "trace").ok();
    human.assert_stderr_has("(7 remote)").assert_stderr_has("remote cache s3://n2p-roundtrip/cache: downloaded");

    // The planted secret is nowhere: not in any output, local file, or object in the bucket.
    for r in [&first, &again, &second, &cat, &human] {
        assert!(!r.stdout.contains(SECRET_KEY) && !r.stderr.contains(SECRET_KEY), "the secret leaked{}", r.dump());
    }
    assert!(!contains_bytes(&d.root.join("machines"), SECRET_KEY.as_bytes()), "the secret is in a local cache file");
    for k in s3.keys() {
        let bytes = s3.get(&k);
        assert!(!bytes.windows(SECRET_KEY.len()).any(|w| w == SECRET_KEY.as_bytes()), "the secret is in {k}");
    }
}

#[test]
fn three_shards_then_a_gather_compute_every_item_once() {
    let s3 = S3Server::start("n2p-shards");
    let d = scenes("s3-shards");
    let mut shouts = Vec::new();
    let children: Vec<_> = (0..3)
        .map(|i| on(&s3, &d, &format!("shard{i}"), &["graph", "run", "g.ron", "--json", "--shard", &format!("{i}/3")]).spawn())
        .collect();
    for (child, description) in children {
        let r = finish(child, description);
        assert_eq!(r.code, Some(0), "{}", r.dump());
        assert_eq!(r.nodes_with("node_skipped"), ["all"], "the gathered node is listed as skipped{}", r.dump());
        let mine = started_except_loaders(&r).len() as u64;
        assert_eq!(r.summary()["left_out"], 2 * (6 - mine), "other shards' loaders and shouts are left out{}", r.dump());
        shouts.extend(started_except_loaders(&r));
    }
    shouts.sort();
    let expected: Vec<String> = SCENE_NAMES.iter().map(|s| format!("each/{s}/shout")).collect();
    assert_eq!(shouts, expected, "every item ran in exactly one shard");
    // The gather, on yet another machine: only the gathered node computes.
    let gather = on(&s3, &d, "gather", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(started_except_loaders(&gather), ["all"], "{}", gather.dump());
    assert_eq!(gather.summary()["cached_remote"], 6);
    // A graph without foreach items cannot be split.
    d.create("flat.ron", r#"Graph(name: "flat", nodes: [Node(id: "x", kind: "slow", params: { "millis": 0 })])"#);
    on(&s3, &d, "gather", &["graph", "run", "flat.ron", "--shard", "0/2"]).expect_code(2).assert_stderr_has("has no foreach items");
}

#[test]
fn a_paused_server_gives_the_retryable_code_and_the_rerun_after_it_resumes_finishes() {
    let s3 = S3Server::start("n2p-outage");
    let d = dir("s3-outage");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [
            Node(id: "slowpoke", kind: "slow", params: { "millis": 1500 }),
            Node(id: "next", kind: "upper", inputs: { "text": "slowpoke.text" }),
        ], outputs: { "out": "next.text" })"#,
    );
    let (child, description) = on(&s3, &d, "one", &["graph", "run", "g.ron"]).env("N2P_CACHE_TIMEOUT", "2").spawn();
    std::thread::sleep(Duration::from_millis(700));
    s3.pause();
    let r = finish(child, description);
    s3.resume();
    assert_eq!(r.code, Some(4), "an outage is retryable{}", r.dump());
    r.assert_stderr_has("did not answer within 2 s");
    let rerun = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(rerun.summary()["failed"], 0, "{}", rerun.dump());
    assert!(rerun.nodes_with("node_finished").contains(&"next".to_string()), "{}", rerun.dump());
}

#[test]
fn unreachable_endpoints_missing_buckets_and_denied_access_have_their_own_messages_and_codes() {
    let s3 = S3Server::start("n2p-errors");
    let d = dir("s3-errors");
    d.create("g.ron", r#"Graph(name: "g", nodes: [Node(id: "x", kind: "slow", params: { "millis": 0 })])"#);
    let closed = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("port").port();
    on(&s3, &d, "one", &["graph", "run", "g.ron"])
        .env("AWS_ENDPOINT", format!("http://127.0.0.1:{closed}"))
        .env("N2P_CACHE_TIMEOUT", "2")
        .expect_code(4)
        .assert_stderr_has("cannot reach the storage endpoint");
    s3.apply(d.cmd(&["--cache", "s3://no-such-bucket/p", "graph", "run", "g.ron"]))
        .expect_code(1)
        .assert_stderr_has("the bucket `no-such-bucket` does not exist");
    let strict = S3Server::start_denying("n2p-denied");
    strict
        .apply(d.cmd(&["--cache", "s3://n2p-denied/p", "graph", "run", "g.ron"]))
        .expect_code(1)
        .assert_stderr_has("access denied (HTTP 403")
        .assert_stderr_lacks(SECRET_KEY);
    d.cmd(&["--cache", "s3://KEY:hunter2@bucket/p", "graph", "run", "g.ron"])
        .expect_code(1)
        .assert_stderr_has("credentials do not belong in the cache URL")
        .assert_stderr_lacks("hunter2");
}

#[test]
fn a_corrupted_object_in_the_bucket_is_detected_recomputed_and_overwritten() {
    let s3 = S3Server::start("n2p-corrupt");
    let d = scenes("s3-corrupt");
    let first = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).ok();
    let shout = first
        .events()
        .into_iter()
        .find(|e| e["event"] == "node_finished" && e["node"] == "each/a/shout")
        .and_then(|e| e["outputs"]["text"].as_str().map(String::from))
        .unwrap_or_else(|| panic!("no shout output{}", first.dump()));
    let key = format!("cache/blobs/{}/{shout}", &shout[..2]);
    let good = s3.get(&key);
    s3.put(&key, b"SCENE Z");
    // A machine without a local copy has to read it from the bucket.
    let r = on(&s3, &d, "two", &["graph", "run", "g.ron", "--json", "--refresh", "all"]).ok();
    r.assert_stderr_has("corrupt blob");
    assert!(r.nodes_with("node_started").contains(&"each/a/shout".to_string()), "the lost output is recomputed{}", r.dump());
    assert_eq!(s3.get(&key), good, "and written back");
    assert_eq!(output_digest(&r, "all"), output_digest(&first, "all"));
}

#[test]
fn two_machines_asking_at_once_keep_one_recorded_reply() {
    let s3 = S3Server::start("n2p-recorded");
    let d = dir("s3-recorded");
    d.create(
        "g.ron",
        r#"Graph(name: "g", params: { "prompt": Str(default: "q") }, nodes: [Node(id: "llm", kind: "oracle", params: { "prompt": Param("prompt"), "millis": 1500 })], outputs: { "answer": "llm.text" })"#,
    );
    let a = on(&s3, &d, "a", &["graph", "run", "g.ron", "--json"]).spawn();
    let b = on(&s3, &d, "b", &["graph", "run", "g.ron", "--json"]).spawn();
    let (a, b) = (finish(a.0, a.1), finish(b.0, b.1));
    assert_eq!((a.code, b.code), (Some(0), Some(0)), "{}{}", a.dump(), b.dump());
    assert_eq!(a.nodes_with("node_started"), ["llm"], "both asked{}", a.dump());
    assert_eq!(b.nodes_with("node_started"), ["llm"], "both asked{}", b.dump());
    assert_eq!(output_digest(&a, "answer"), output_digest(&b, "answer"), "one reply stands{}{}", a.dump(), b.dump());
    let noted = [&a, &b].iter().filter(|r| r.stdout.contains("recorded this node's result first")).count();
    assert_eq!(noted, 1, "the later writer says it adopted the first reply{}{}", a.dump(), b.dump());
    // --refresh asks for a new reply and replaces the shared one.
    let fresh = on(&s3, &d, "c", &["graph", "run", "g.ron", "--json", "--refresh", "llm"]).ok();
    assert_ne!(output_digest(&fresh, "answer"), output_digest(&a, "answer"));
    on(&s3, &d, "d", &["graph", "explain", "g.ron"]).ok().assert_stdout_has("next run: cached (remote)");
    let after = on(&s3, &d, "d", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(output_digest(&after, "answer"), output_digest(&fresh, "answer"));
    assert_eq!(after.summary()["cached_remote"], 1, "{}", after.dump());
    // A backend without conditional puts still works: look, then write, with a warning.
    let plain = on(&s3, &d, "e", &["graph", "run", "g.ron", "--set", "prompt=other"]);
    let plain = plain.env("AWS_CONDITIONAL_PUT", "disabled").ok();
    plain.assert_stderr_has("cannot create objects conditionally");
    let seen = on(&s3, &d, "f", &["graph", "run", "g.ron", "--json", "--set", "prompt=other"]).ok();
    assert_eq!(seen.summary()["cached_remote"], 1, "{}", seen.dump());
}

/// Regression: a node waiting for a worker slot was looked up again on every scheduler tick,
/// one round trip each against a bucket.
#[test]
fn a_node_waiting_for_a_slot_is_looked_up_once() {
    let s3 = S3Server::start("n2p-lookups");
    let d = dir("s3-lookups");
    let nodes: Vec<String> =
        (0..4).map(|i| format!(r#"Node(id: "n{i}", kind: "slow", params: {{ "millis": 300, "text": "t{i}" }})"#)).collect();
    d.create("g.ron", &format!(r#"Graph(name: "g", nodes: [{}])"#, nodes.join(", ")));
    let r = on(&s3, &d, "one", &["graph", "run", "g.ron", "-j", "1"]).ok();
    let line = r.stderr.lines().find(|l| l.starts_with("remote cache ")).unwrap_or_else(|| panic!("no transfer line{}", r.dump()));
    let lookups: u64 = line.split(", ").find_map(|p| p.strip_suffix(" lookups")).and_then(|n| n.parse().ok()).expect("lookups");
    // Per node: the scheduler's lookup, the worker's under the lock, the blob's existence check.
    assert!(lookups <= 4 * 3 + 1, "{lookups} lookups for 4 nodes{}", r.dump());
}

/// The action record in the bucket whose body mentions `needle`, as (object key, bytes).
fn record_naming(s3: &S3Server, needle: &str) -> (String, Vec<u8>) {
    let keys: Vec<String> = s3.keys().into_iter().filter(|k| k.starts_with("cache/actions/")).collect();
    keys.into_iter()
        .map(|k| {
            let bytes = s3.get(&k);
            (k, bytes)
        })
        .find(|(_, b)| b.windows(needle.len()).any(|w| w == needle.as_bytes()))
        .unwrap_or_else(|| panic!("no action record names {needle}"))
}

/// The record stored at `object` in the bucket, opened as this build reads it.
fn stored_record(s3: &S3Server, object: &str, signer: Option<&RecordKey>) -> Result<ActionRecord, RecordError> {
    let hex = object.rsplit('/').next().and_then(|n| n.strip_suffix(".json")).expect("an action record's name");
    ActionRecord::open(&s3.get(object), &hex.parse().expect("a key"), signer)
}

/// The record's body as JSON with one field another build would add.
fn body_with_added_field(bytes: &[u8]) -> Vec<u8> {
    let rec = ActionRecord::peek(bytes).expect("a record");
    let mut v = serde_json::to_value(&rec).expect("json");
    v["written_by"] = "a later n2p, with a field this one lacks".into();
    serde_json::to_vec_pretty(&v).expect("body")
}

/// Issue 28, part 11: two builds on one bucket. A record with a field this build lacks is read;
/// a record in a format this build does not know is skipped, counted and left in place (its
/// node runs here); only bytes that do not match their own check are removed as damage.
#[test]
fn two_builds_record_formats_share_one_bucket_and_neither_erases_the_other() {
    let s3 = S3Server::start("n2p-versions");
    let d = dir("s3-versions");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [Node(id: "alpha", kind: "slow", params: { "millis": 1, "text": "alpha-text" }), Node(id: "omega", kind: "slow", params: { "millis": 1, "text": "omega-text" })])"#,
    );
    on(&s3, &d, "one", &["graph", "run", "g.ron"]).ok();
    let (alpha_key, alpha) = record_naming(&s3, "alpha-text");
    let (omega_key, omega) = record_naming(&s3, "omega-text");
    s3.put(&alpha_key, &frame(RECORD_FORMAT, &body_with_added_field(&alpha), None));
    let newer = frame(RECORD_FORMAT + 1, &body_with_added_field(&omega), None);
    s3.put(&omega_key, &newer);

    let two = on(&s3, &d, "two", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(two.nodes_with("node_started"), ["omega"], "the added field is read; the newer format is not{}", two.dump());
    two.assert_stderr_has(&format!("written by another n2p version: record format {}", RECORD_FORMAT + 1));
    two.assert_stderr_has("1 action records skipped, kept in place");
    assert_eq!(s3.get(&omega_key), newer, "the other build's record is neither deleted nor overwritten");

    // Damage (a byte of the body changed under its check) is what gets removed and rewritten.
    let mut damaged = alpha.clone();
    let at = damaged.len() - 4;
    damaged[at] ^= 0x01;
    s3.put(&alpha_key, &damaged);
    let three = on(&s3, &d, "three", &["graph", "run", "g.ron", "--json"]).ok();
    three.assert_stderr_has("corrupt action record");
    assert_eq!(three.nodes_with("node_started"), ["alpha", "omega"], "{}", three.dump());
    let rewritten = stored_record(&s3, &alpha_key, None).expect("the damaged record is replaced by an intact one");
    assert_eq!(rewritten.outputs, ActionRecord::peek(&alpha).expect("a record").outputs);
    assert_eq!(s3.get(&omega_key), newer);
}

/// Issue 28, part 10: with a fleet secret, records are signed, and one that is not (written by
/// anyone who can write the bucket) is refused and recomputed; without the secret, the bucket's
/// writers decide every result (docs/caching.md).
#[test]
fn with_a_fleet_secret_a_forged_record_is_refused_and_recomputed() {
    const FLEET: &str = "a long random fleet secret 0f3a9c";
    let s3 = S3Server::start("n2p-forged");
    let d = dir("s3-forged");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [Node(id: "alpha", kind: "slow", params: { "millis": 1, "text": "alpha-text" })], outputs: { "answer": "alpha.text" })"#,
    );
    let one = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).env("N2P_CACHE_SECRET", FLEET).ok();
    let (key, signed) = record_naming(&s3, "alpha-text");
    let first_line = String::from_utf8_lossy(&signed[..signed.iter().position(|&b| b == b'\n').expect("a first line")]).into_owned();
    assert!(first_line.contains(" mac="), "records are signed: {first_line}");

    // The forger stores its own blob and a well-formed record pointing at it.
    let forged_bytes = b"what the forger wants every machine to use";
    let forged_digest = n2p_engine::Digest::of(forged_bytes).hex();
    s3.put(&format!("cache/blobs/{}/{forged_digest}", &forged_digest[..2]), forged_bytes);
    let mut rec = ActionRecord::peek(&signed).expect("a record");
    let out = rec.outputs.get_mut("text").expect("text output");
    out.digest = forged_digest.parse().expect("digest");
    out.size = forged_bytes.len() as u64;
    let forged = rec.encode().expect("encode");
    s3.put(&key, &forged);

    let two = on(&s3, &d, "two", &["graph", "run", "g.ron", "--json"]).env("N2P_CACHE_SECRET", FLEET).ok();
    two.assert_stderr_has("not signed by this fleet: it has no signature");
    assert_eq!(two.nodes_with("node_started"), ["alpha"], "{}", two.dump());
    assert_eq!(output_digest(&two, "answer"), output_digest(&one, "answer"), "the forgery is not used");
    let fleet = RecordKey::from_secret(FLEET).expect("a long secret");
    let replaced = stored_record(&s3, &key, Some(&fleet)).expect("a signed record replaces it");
    assert_eq!(replaced.outputs, ActionRecord::peek(&signed).expect("a record").outputs);

    // Without the secret, whoever writes the bucket decides: the same forgery is believed.
    s3.put(&key, &forged);
    let three = on(&s3, &d, "three", &["graph", "run", "g.ron", "--json"]).ok();
    assert_eq!(output_digest(&three, "answer"), forged_digest, "{}", three.dump());
    let short = on(&s3, &d, "four", &["graph", "run", "g.ron"]).env("N2P_CACHE_SECRET", "short").run();
    assert_ne!(short.code, Some(0), "{}", short.dump());
    short.assert_stderr_has("N2P_CACHE_SECRET is set but shorter than 16 bytes");
}

/// Issue 28, part 9: a read from the bucket takes no more bytes than the record gives for the
/// blob; a longer object there is damage, removed, and its producer runs again.
#[test]
fn a_blob_longer_than_its_record_says_is_not_downloaded() {
    let s3 = S3Server::start("n2p-oversized");
    let d = dir("s3-oversized");
    d.create(
        "g.ron",
        r#"Graph(name: "g", nodes: [Node(id: "alpha", kind: "slow", params: { "millis": 1, "text": "alpha-text" }), Node(id: "next", kind: "slow", params: { "millis": 1 }, inputs: { "text": "alpha.text" })], outputs: { "answer": "next.text" })"#,
    );
    let one = on(&s3, &d, "one", &["graph", "run", "g.ron", "--json"]).ok();
    let (_, rec) = record_naming(&s3, "alpha-text");
    let alpha = ActionRecord::peek(&rec).expect("a record").outputs["text"].digest.hex();
    let planted = vec![b'x'; 32 << 10];
    s3.put(&format!("cache/blobs/{}/{alpha}", &alpha[..2]), &planted);
    let two = on(&s3, &d, "two", &["graph", "run", "g.ron", "--json", "--refresh", "next"]).ok();
    two.assert_stderr_has(&format!("holds {} bytes, more than the 10 expected; not reading it", planted.len()));
    assert_eq!(two.nodes_with("node_started"), ["alpha", "next"], "{}", two.dump());
    assert_eq!(output_digest(&two, "answer"), output_digest(&one, "answer"));
    assert_eq!(s3.get(&format!("cache/blobs/{}/{alpha}", &alpha[..2])), b"alpha-text", "the intact blob is written back");
}
