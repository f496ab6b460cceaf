//! Issue 19: every documented command runs. Each `console` block of README.md and docs/*.md is
//! run by trycmd (`$ ` lines, no shell; output checked as shown, `...` and `[..]` elide), in a
//! fresh copy of the repository per file, from its root, with the shipped `n2p`. A block that
//! cannot run here is `console,ignore` with `<!-- skip: reason -->` on the line before it, and
//! the reason is printed. Any other block that shows an `n2p` command fails the test: it would
//! go unchecked. A failing command fails CI naming the file and line of its block.

use std::path::{Path, PathBuf};

use n2p_tests::harness::Dir;

use crate::repo;

/// The repository's tracked-looking files (no build outputs, no VCS), copied into `to`.
fn copy_repo(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).expect("read repo") {
        let entry = entry.expect("entry");
        let name = entry.file_name();
        let n = name.to_string_lossy();
        if n == "target" || n == ".git" || n.ends_with(".in") {
            continue;
        }
        let (src, dst) = (entry.path(), to.join(&name));
        if entry.file_type().expect("type").is_dir() {
            std::fs::create_dir_all(&dst).expect("mkdir");
            copy_repo(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).expect("copy");
        }
    }
}

/// A block of a Markdown file: its fence line, language tag, and whether it shows n2p commands.
struct Block {
    line: usize,
    info: String,
    shows_n2p: bool,
    skip_reason: Option<String>,
}

/// Whether a line is an `n2p` command (a subcommand or option after `n2p`, with or without `$ `).
fn is_n2p_command(line: &str) -> bool {
    const COMMANDS: [&str; 10] = ["graph", "scene", "cache", "nodes", "models", "plugin", "field", "eval", "report", "--"];
    let l = line.trim_start().trim_start_matches("$ ");
    l.strip_prefix("n2p ").is_some_and(|rest| COMMANDS.iter().any(|c| rest.starts_with(c)))
}

fn blocks(text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if let Some(info) = lines[i].trim_start().strip_prefix("```") {
            let start = i;
            let mut shows_n2p = false;
            i += 1;
            while i < lines.len() && !lines[i].trim_start().starts_with("```") {
                shows_n2p |= is_n2p_command(lines[i]);
                i += 1;
            }
            let skip_reason = start
                .checked_sub(1)
                .and_then(|p| lines[p].trim().strip_prefix("<!-- skip:"))
                .and_then(|r| r.strip_suffix("-->"))
                .map(|r| r.trim().to_string());
            out.push(Block { line: start + 1, info: info.trim().to_string(), shows_n2p, skip_reason });
        }
        i += 1;
    }
    out
}

/// Every `console` block of README.md and docs/*.md runs as written, in a fresh copy of the
/// repository.
///
/// Slow (155 s on the 2-core CI machine, 2026-12-22): the README's main command is the whole
/// mass pipeline on the sample scene (a NeRF, CLIP, the integral) as a user runs it. Running it
/// at smaller settings would no longer test what the README says.
#[test]
fn every_documented_command_runs() {
    let d = Dir::new("docs", env!("CARGO_BIN_EXE_n2p-test"));
    let shipped = Dir::shipped_binary(env!("CARGO_BIN_EXE_n2p-test"));
    let mut files: Vec<PathBuf> = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs")).expect("docs/").map(|e| e.expect("entry").path()).collect();
    docs.retain(|p| p.extension().is_some_and(|e| e == "md"));
    docs.sort();
    files.extend(docs);
    // `N2P_DOCS_ONLY=README.md,docs/scenes.md` checks only those (while editing them).
    if let Ok(only) = std::env::var("N2P_DOCS_ONLY") {
        let keep: Vec<&str> = only.split(',').map(str::trim).collect();
        files.retain(|f| keep.iter().any(|k| f.ends_with(k)));
    }
    let cases = trycmd::TestCases::new();
    cases.register_bin("n2p", &shipped);
    let (home, cache) = (d.root.join("home"), d.root.join("cache"));
    std::fs::create_dir_all(&home).expect("home");
    cases
        .env("HOME", home.to_string_lossy())
        .env("N2P_CACHE", cache.to_string_lossy())
        .env("XDG_DATA_HOME", home.join("data").to_string_lossy());
    // Inherited anyway; set as defaults only where no documented command overrides them
    // (trycmd's defaults win over a command's own `VAR=value`, so ORT_DYLIB_PATH is left out).
    for k in ["N2P_CLIP_VOCAB", "N2P_TEXT_MODEL", "N2P_TEST_CLIP"] {
        if let Ok(v) = std::env::var(k) {
            cases.env(k, v);
        }
    }
    let (mut run, mut skipped, mut problems) = (0, Vec::new(), Vec::new());
    for f in &files {
        let rel = f.strip_prefix(repo()).unwrap_or(f).to_string_lossy().into_owned();
        let text = std::fs::read_to_string(f).expect("read doc");
        let mut runs_here = 0;
        for b in blocks(&text) {
            let lang = b.info.split(',').next().unwrap_or("");
            match (lang, b.info.contains("ignore")) {
                ("console" | "trycmd", true) => match b.skip_reason {
                    Some(r) => skipped.push(format!("{rel}:{}: {r}", b.line)),
                    None => problems.push(format!("{rel}:{}: an ignored console block needs `<!-- skip: reason -->` above it", b.line)),
                },
                ("console" | "trycmd", false) => runs_here += 1,
                ("", _) => {
                    problems.push(format!("{rel}:{}: a fence without a language (trycmd would run it): tag it, e.g. ```text", b.line))
                }
                _ if b.shows_n2p => problems.push(format!(
                    "{rel}:{}: shows n2p commands in a `{lang}` block: make it `console` (or skip it with a reason)",
                    b.line
                )),
                _ => {}
            }
        }
        if runs_here == 0 {
            continue;
        }
        run += runs_here;
        // A fresh copy per file, its commands run from the copy's root (`FILE.in` is trycmd's
        // working directory for FILE).
        let root = d.root.join(format!("copy-{}", rel.replace('/', "_")));
        std::fs::create_dir_all(&root).expect("copy root");
        copy_repo(&repo(), &root);
        // What setup built (test models, example plugins) is there as in a checkout.
        std::fs::create_dir_all(root.join("target")).expect("target/");
        std::os::unix::fs::symlink(repo().join("target/n2p-assets"), root.join("target/n2p-assets")).expect("assets");
        let doc = root.join(&rel);
        let here = doc.with_extension("in");
        std::os::unix::fs::symlink(&root, &here).expect("symlink the working directory");
        cases.case(&doc);
    }
    eprintln!("docs: {run} console blocks run, {} skipped:", skipped.len());
    for s in &skipped {
        eprintln!("  skipped {s}");
    }
    assert!(problems.is_empty(), "documentation blocks that would go unchecked:\n  {}", problems.join("\n  "));
    cases.run();
}
