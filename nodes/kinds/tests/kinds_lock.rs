//! Keys that follow the code: `nodes/kinds/kinds.lock` records, for every built-in kind, its
//! `version` and a digest of the source it runs; this test fails, naming the kind and the files,
//! when the source changed and the lock did not. A cache key holds the kind's version, not its
//! source, so the developer decides, visibly in the diff, for each kind named:
//!
//! - its outputs may change: bump the kind's `version` (every user's cached results of that
//!   kind re-run after the upgrade), then re-lock;
//! - they cannot (a refactor, a comment, a log line): re-lock only.
//!
//! Re-lock: `N2P_UPDATE_KINDS_LOCK=1 cargo test -p n2p-kinds --test kinds_lock`.
//!
//! A kind's source is its module (`src/<kind>.rs`, or `src/<kind>/`), the modules of this crate
//! it names (`crate::language`, `crate::artifacts`, ...), and every domain crate it names
//! (`n2p_nerf`, ...) with the domain crates those depend on. Comments, blank lines and test
//! modules are left out of the digest, so editing docs or tests flags nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const LOCK: &str = "kinds.lock";
/// Domain crates by the name a kind writes, their folder, and the domain crates they use.
const DOMAIN: &[(&str, &str, &[&str])] = &[
    ("n2p_scene", "../scene/src", &[]),
    ("n2p_nerf_gpu", "../nerf-gpu/src", &[]),
    ("n2p_nerf", "../nerf/src", &["n2p_scene", "n2p_nerf_gpu"]),
    ("n2p_clip", "../clip/src", &["n2p_scene"]),
    ("n2p_units", "../units/src", &[]),
    ("n2p_materials", "../materials/src", &["n2p_units"]),
    ("n2p_plugin_host", "../../engine/plugin-host/src", &[]),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(path: &Path, out: &mut BTreeSet<PathBuf>) {
    if path.is_file() {
        out.insert(path.to_path_buf());
        return;
    }
    for e in std::fs::read_dir(path).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "wgsl" || x == "txt" || x == "json") {
            out.insert(p);
        }
    }
}

/// The text that can change what code does: no comments, no blank lines, no `#[cfg(test)]`
/// modules, each line trimmed.
fn significant(text: &str) -> String {
    let mut out = String::new();
    let mut skip_depth: Option<i32> = None;
    let mut pending_cfg_test = false;
    for line in text.lines() {
        let code = strip_comment(line).trim();
        if let Some(depth) = skip_depth.as_mut() {
            *depth += code.matches('{').count() as i32 - code.matches('}').count() as i32;
            if *depth <= 0 {
                skip_depth = None;
            }
            continue;
        }
        if code == "#[cfg(test)]" {
            pending_cfg_test = true;
            continue;
        }
        if pending_cfg_test {
            pending_cfg_test = false;
            if code.starts_with("mod ") && code.ends_with('{') {
                skip_depth = Some(1);
                continue;
            }
            out.push_str("#[cfg(test)]\n");
        }
        if !code.is_empty() {
            out.push_str(code);
            out.push('\n');
        }
    }
    layout_free(&out)
}

/// Whitespace outside string literals dropped, and a comma before a closing bracket, so that
/// reformatting (rustfmt re-wrapping a call) changes nothing.
fn layout_free(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut prev = '\0';
    for c in text.chars() {
        if c == '"' && prev != '\\' {
            in_string = !in_string;
        }
        if in_string || !c.is_whitespace() {
            if !in_string && matches!(c, ')' | ']' | '}') && out.ends_with(',') {
                out.pop();
            }
            out.push(c);
        }
        prev = c;
    }
    out
}

/// The line without a `//` comment; a `//` inside a string literal (a URL) is kept.
fn strip_comment(line: &str) -> &str {
    let mut in_string = false;
    let bytes = line.as_bytes();
    for i in 0..bytes.len() {
        match bytes[i] {
            b'"' if i == 0 || bytes[i - 1] != b'\\' => in_string = !in_string,
            b'/' if !in_string && bytes.get(i + 1) == Some(&b'/') => return &line[..i],
            _ => {}
        }
    }
    line
}

fn digest_of(files: &BTreeSet<PathBuf>) -> (String, BTreeMap<String, String>) {
    let mut all = blake3::Hasher::new();
    let mut each = BTreeMap::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let text = if f.extension().is_some_and(|x| x == "rs") { significant(&text) } else { text };
        let name = display(f);
        let d = blake3::hash(text.as_bytes()).to_hex()[..16].to_string();
        all.update(name.as_bytes());
        all.update(d.as_bytes());
        each.insert(name, d);
    }
    (all.finalize().to_hex()[..16].to_string(), each)
}

fn display(f: &Path) -> String {
    let canonical = f.canonicalize().unwrap_or_else(|_| f.to_path_buf());
    let repo = root().join("../..").canonicalize().expect("repo root");
    canonical.strip_prefix(&repo).unwrap_or(&canonical).display().to_string()
}

/// The files a kind's outputs can depend on.
fn sources_of(kind: &str) -> BTreeSet<PathBuf> {
    let src = root().join("src");
    let own = [src.join(format!("{kind}.rs")), src.join(kind)];
    let own: Vec<&PathBuf> = own.iter().filter(|p| p.exists()).collect();
    assert!(!own.is_empty(), "kind `{kind}` has no module src/{kind}.rs: the lock finds a kind's code by its name");
    let mut files = BTreeSet::new();
    for p in own {
        rust_files(p, &mut files);
    }
    // Follow `crate::module` and domain crates named in what is collected, until nothing is new.
    let mut domain: BTreeSet<&str> = BTreeSet::new();
    loop {
        let before = files.len() + domain.len();
        let mut text = String::new();
        for f in files.iter().filter(|f| f.starts_with(&src)) {
            text.push_str(&std::fs::read_to_string(f).unwrap_or_default());
        }
        for (i, _) in text.match_indices("crate::") {
            let module: String = text[i + 7..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            for p in [src.join(format!("{module}.rs")), src.join(&module)] {
                if p.exists() {
                    rust_files(&p, &mut files);
                }
            }
        }
        for (name, _, _) in DOMAIN {
            let used_by_a_used_crate = DOMAIN.iter().any(|(n, _, deps)| domain.contains(n) && deps.contains(name));
            if text.contains(name) || used_by_a_used_crate {
                domain.insert(name);
            }
        }
        if files.len() + domain.len() == before {
            break;
        }
    }
    for (name, dir, _) in DOMAIN {
        if domain.contains(name) {
            rust_files(&root().join(dir), &mut files);
        }
    }
    files
}

struct Entry {
    version: u32,
    digest: String,
    files: BTreeMap<String, String>,
}

fn current() -> BTreeMap<String, Entry> {
    let registry = n2p_kinds::builtin_registry().expect("registry");
    registry
        .names()
        .map(String::from)
        .collect::<Vec<_>>()
        .into_iter()
        .map(|name| {
            let kind = registry.get(&name).expect("kind");
            let (digest, files) = digest_of(&sources_of(&name));
            (name, Entry { version: kind.schema().version, digest, files })
        })
        .collect()
}

/// `kind NAME VERSION DIGEST` lines, each followed by `  FILE DIGEST` lines.
fn render(entries: &BTreeMap<String, Entry>) -> String {
    let mut out = String::from(
        "# Generated by `N2P_UPDATE_KINDS_LOCK=1 cargo test -p n2p-kinds --test kinds_lock`; see that test.\n\
         # kind NAME VERSION DIGEST, then the digest of each source file (comments, blank lines and tests left out).\n",
    );
    for (name, e) in entries {
        out.push_str(&format!("kind {name} {} {}\n", e.version, e.digest));
        for (f, d) in &e.files {
            out.push_str(&format!("  {f} {d}\n"));
        }
    }
    out
}

fn parse(text: &str) -> BTreeMap<String, Entry> {
    let mut out = BTreeMap::new();
    let mut last: Option<String> = None;
    for line in text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
        let parts: Vec<&str> = line.split_whitespace().collect();
        match (line.starts_with("kind "), parts.as_slice()) {
            (true, [_, name, version, digest]) => {
                let version = version.parse().unwrap_or_else(|_| panic!("{LOCK}: bad version in `{line}`"));
                out.insert(name.to_string(), Entry { version, digest: digest.to_string(), files: BTreeMap::new() });
                last = Some(name.to_string());
            }
            (false, [file, digest]) => {
                let name = last.as_ref().unwrap_or_else(|| panic!("{LOCK}: a file line before any kind"));
                out.get_mut(name).expect("entry").files.insert(file.to_string(), digest.to_string());
            }
            _ => panic!("{LOCK}: cannot read `{line}`"),
        }
    }
    out
}

#[test]
fn every_kind_whose_code_changed_was_bumped_or_relocked() {
    let now = current();
    let path = root().join(LOCK);
    if std::env::var_os("N2P_UPDATE_KINDS_LOCK").is_some() {
        std::fs::write(&path, render(&now)).expect("writing the lock");
        return;
    }
    let locked = parse(&std::fs::read_to_string(&path).unwrap_or_default());
    let relock = "N2P_UPDATE_KINDS_LOCK=1 cargo test -p n2p-kinds --test kinds_lock";
    let mut problems = Vec::new();
    for (name, e) in &now {
        let Some(old) = locked.get(name) else {
            problems.push(format!("kind `{name}` is not in {LOCK}: run {relock}"));
            continue;
        };
        if old.version != e.version {
            problems.push(format!("kind `{name}` is version {} but {LOCK} says {}: run {relock}", e.version, old.version));
        } else if old.digest != e.digest {
            let changed: Vec<&str> = e
                .files
                .iter()
                .filter(|(f, d)| old.files.get(*f) != Some(*d))
                .map(|(f, _)| f.as_str())
                .chain(old.files.keys().filter(|f| !e.files.contains_key(*f)).map(String::as_str))
                .collect();
            problems.push(format!(
                "kind `{name}` (version {}): its code changed ({}) but its version did not. If its outputs may change, bump its version \
                 (cached results re-run after the upgrade); if they cannot, re-lock. Either way then run {relock}",
                e.version,
                changed.join(", ")
            ));
        }
    }
    for name in locked.keys().filter(|n| !now.contains_key(*n)) {
        problems.push(format!("{LOCK} names `{name}`, which is no longer a built-in kind: run {relock}"));
    }
    assert!(problems.is_empty(), "{LOCK} is out of date:\n  {}", problems.join("\n  "));
}

#[test]
fn comments_blank_lines_and_test_modules_do_not_count() {
    let a = "fn f() -> u32 {\n    1 // one\n}\n";
    let b = "// A doc.\nfn f() -> u32 {\n\n    1\n}\n#[cfg(test)]\nmod tests {\n    #[test]\n    fn t() { assert!(true); }\n}\n";
    assert_eq!(significant(a), significant(b));
    assert_ne!(significant(a), significant("fn f() -> u32 {\n    2\n}\n"));
    assert_eq!(significant("let u = \"https://a/b\"; // c\n"), "letu=\"https://a/b\";", "a URL is code");
    let wrapped = "fn g() {\n    call(\n        a,\n        b,\n    );\n}\n";
    assert_eq!(significant(wrapped), significant("fn g() { call(a, b); }\n"), "rustfmt's re-wrapping is not a change");
    assert_ne!(significant("let s = \"a b\";"), significant("let s = \"ab\";"), "inside a string, spaces count");
}
