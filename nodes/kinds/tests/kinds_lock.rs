//! Keys that follow the code: `nodes/kinds/kinds.lock` records, for every built-in kind, its
//! `version`, a digest of the source it can run and of the crates.io dependencies that source
//! uses; this test fails, naming the kind and what changed, when they changed and the lock did
//! not. A cache key holds the kind's version, not its source, so the developer decides, visibly
//! in the diff, for each kind named:
//!
//! - its outputs may change: bump the kind's `version` (every user's cached results of that
//!   kind re-run after the upgrade), then re-lock;
//! - they cannot (a refactor, a log line, a dependency's bug fix elsewhere): re-lock only.
//!
//! Re-lock, saying why: `N2P_UPDATE_KINDS_LOCK="why it changed" cargo test -p n2p-kinds --test
//! kinds_lock`. The reason is written under each kind that changed, so the lock's diff says
//! which kinds and why.
//!
//! **What a kind's source is.** Its module (`src/<kind>.rs`, or `src/<kind>/`), then, until
//! nothing is new, every file of this crate or of a domain crate the collected code names (by
//! crate name: `n2p_nerf`) that defines an item the collected code names, implements a trait or
//! type it names, or is embedded by name (`include_str!("field.wgsl")`). A private item pulls
//! its file only for code inside that module. This follows names, not crates: a kind that uses
//! the scene's region search does not cover the NeRF trainer. It errs on the side of covering
//! too much (a name defined twice pulls both files), never too little for code that names what
//! it calls, as Rust code must (a method is found through its type, which a signature names).
//! Comments, blank lines, `#[cfg(test)]` items and test modules, inline or in their own files,
//! are left out, so editing docs or tests flags nothing.
//!
//! **Dependencies.** For each crates.io package that a covered crate depends on and whose name
//! the covered code writes, the version Cargo.lock resolves and a digest of every package it
//! pulls in (name and version), so an upgrade of `image` or of a crate under it flags the kinds
//! that decode images, and only those.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const LOCK: &str = "kinds.lock";
/// The crates whose code the lock covers: this one and the domain crates, by the name code
/// writes, their folder (relative to this crate) and the covered crates each depends on.
const CRATES: &[(&str, &str, &[&str])] = &[
    ("n2p_kinds", ".", &["n2p_scene", "n2p_nerf_gpu", "n2p_nerf", "n2p_clip", "n2p_units", "n2p_materials", "n2p_plugin_host"]),
    ("n2p_scene", "../scene", &[]),
    ("n2p_nerf_gpu", "../nerf-gpu", &[]),
    ("n2p_nerf", "../nerf", &["n2p_scene", "n2p_nerf_gpu"]),
    ("n2p_clip", "../clip", &["n2p_scene"]),
    ("n2p_units", "../units", &[]),
    ("n2p_materials", "../materials", &["n2p_units"]),
    ("n2p_plugin_host", "../../engine/plugin-host", &[]),
];

/// Whether code of crate `from` can name items of crate `to`.
fn can_name(from: &str, to: &str) -> bool {
    from == to || CRATES.iter().any(|(name, _, deps)| *name == from && deps.contains(&to))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The text that can change what code does: no comments, no blank lines, no `#[cfg(test)]`
/// items or modules, no layout.
fn significant(text: &str) -> String {
    layout_free(&code_lines(text))
}

/// The code's lines, trimmed, without comments, blank lines and `#[cfg(test)]` items.
fn code_lines(text: &str) -> String {
    kept_lines(text).into_iter().map(str::trim).filter(|l| !l.is_empty()).map(|l| format!("{l}\n")).collect()
}

/// The file's lines, comments cut and indentation kept, without `#[cfg(test)]` items.
fn kept_lines(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut skip: Option<Skip> = None;
    let mut pending_cfg_test = false;
    for line in text.lines() {
        let kept = strip_comment(line).trim_end();
        let code = kept.trim();
        match skip {
            Some(Skip::Braces(depth)) => {
                let depth = depth + braces(code);
                skip = (depth > 0).then_some(Skip::Braces(depth));
                continue;
            }
            Some(Skip::UntilOpen) => {
                skip = Skip::after(code);
                continue;
            }
            None => {}
        }
        let (is_cfg_test, rest) = match code.strip_prefix("#[cfg(test)]") {
            Some(rest) => (true, rest.trim()),
            None => (false, code),
        };
        if is_cfg_test || pending_cfg_test {
            if rest.is_empty() || rest.starts_with("#[") {
                // The attribute alone on its line, or more attributes before the item.
                pending_cfg_test = true;
                continue;
            }
            pending_cfg_test = false;
            skip = Skip::after(rest);
            continue;
        }
        out.push(kept);
    }
    out
}

/// How much of a `#[cfg(test)]` item is still to skip.
#[derive(Clone, Copy)]
enum Skip {
    /// Inside its braces, this deep.
    Braces(i32),
    /// A signature over several lines, before its opening brace.
    UntilOpen,
}

impl Skip {
    /// What is left to skip of an item after its line `code`: nothing when the line ends it,
    /// else to the brace that closes it.
    fn after(code: &str) -> Option<Skip> {
        let depth = braces(code);
        if depth > 0 {
            Some(Skip::Braces(depth))
        } else if code.ends_with(';') || code.ends_with('}') {
            None
        } else {
            Some(Skip::UntilOpen)
        }
    }
}

fn braces(code: &str) -> i32 {
    code.matches('{').count() as i32 - code.matches('}').count() as i32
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

/// The names a text writes where an item's name can stand: not a lifetime (`'a`), not `_`, not
/// after a `.` (a method or a field) and not after `Type::` (an associated item or a variant):
/// no top-level item can be either.
fn words(text: &str) -> BTreeSet<String> {
    names(text).0
}

/// [`words`], and those of them never written where a value is used (only before `::`, as a
/// module, a crate or a type is; or bound, as `let a`, `a: f64` and `fn a` bind `a`): a function,
/// a constant or a static is used only where it is written as a value.
fn names(text: &str) -> (BTreeSet<String>, BTreeSet<String>) {
    // Words with the text between each and the word before it, and after it; string literals'
    // contents are no names.
    let mut tokens: Vec<(String, String)> = Vec::new();
    let mut gap = String::new();
    let mut word = String::new();
    let mut in_string = false;
    let mut prev = ' ';
    for c in text.chars().chain(std::iter::once(' ')) {
        if in_string {
            if c == '"' && prev != '\\' {
                in_string = false;
            }
            prev = if prev == '\\' && c == '\\' { ' ' } else { c };
            continue;
        }
        if c.is_ascii_alphanumeric() || c == '_' {
            if word.is_empty() {
                tokens.push((String::new(), std::mem::take(&mut gap)));
            }
            word.push(c);
        } else {
            if !word.is_empty() {
                tokens.last_mut().expect("pushed").0 = std::mem::take(&mut word);
            }
            if c == '"' {
                in_string = true;
            }
            if !c.is_whitespace() {
                gap.push(c);
            } else if !gap.is_empty() && !gap.ends_with(' ') {
                gap.push(' ');
            }
        }
        prev = c;
    }
    let mut all = BTreeSet::new();
    let mut as_value = BTreeSet::new();
    for i in 0..tokens.len() {
        let (w, before) = (&tokens[i].0, tokens[i].1.trim());
        let after = tokens.get(i + 1).map_or("", |t| t.1.trim());
        let last = if i > 0 { tokens[i - 1].0.as_str() } else { "" };
        let associated = before == "::" && last.starts_with(|c: char| c.is_ascii_uppercase());
        if w.is_empty() || w.as_bytes()[0].is_ascii_digit() || w == "_" || before.ends_with('\'') || before.ends_with('.') || associated {
            continue;
        }
        all.insert(w.clone());
        let bound = before.is_empty() && DEFINING.contains(&last) || (after.starts_with(':') && !after.starts_with("::"));
        if !after.starts_with("::") && !bound {
            as_value.insert(w.clone());
        }
    }
    let path_only = all.difference(&as_value).cloned().collect();
    (all, path_only)
}

/// Keywords after which a name is defined or bound, not used.
const DEFINING: &[&str] = &["fn", "struct", "enum", "trait", "type", "const", "static", "mod", "let", "mut", "union", "macro_rules"];

/// One source file of a covered crate, as the lock reads it.
struct Source {
    path: PathBuf,
    krate: &'static str,
    /// What counts of it (for `.rs`, [`significant`]; other files whole).
    text: String,
    /// The identifiers it writes.
    words: BTreeSet<String>,
    /// Those it writes only before `::`.
    path_only: BTreeSet<String>,
    /// Top-level items it defines: name, whether the item is private to its module, and whether
    /// it is a value (a function, a constant, a static: never written before `::`).
    items: Vec<(String, bool, bool)>,
    /// The types and traits its top-level `impl` blocks are for.
    impls: Vec<String>,
    /// The folder whose files are inside its module (the file's own module and its children).
    module_dir: PathBuf,
}

/// The item kinds whose name code writes to use them; `mod name;` is not one (a module's items
/// are named themselves, and a crate root that declares every module would pull them all), an
/// inline `mod name { .. }` is.
const ITEM_KEYWORDS: &[&str] = &["fn", "struct", "enum", "trait", "type", "const", "static", "union"];

/// A top-level line's item name, privacy and whether it is a value (`pub fn load(` is `load`,
/// public, a value).
fn item_of(line: &str) -> Option<(String, bool, bool)> {
    let mut rest = line.trim_end();
    let mut private = true;
    if let Some(r) = rest.strip_prefix("pub").filter(|r| r.starts_with(' ') || r.starts_with('(')) {
        private = false;
        rest = r.trim_start();
        if rest.starts_with('(') {
            rest = rest.split_once(')').map_or("", |(_, r)| r).trim_start();
        }
    }
    let ident = |r: &str| -> String { r.trim().chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect() };
    if let Some(r) = rest.strip_prefix("macro_rules!") {
        return Some((ident(r), false, false));
    }
    loop {
        let before = rest.len();
        for q in ["async ", "unsafe ", "extern \"C\" "] {
            rest = rest.strip_prefix(q).unwrap_or(rest);
        }
        if rest.starts_with("const fn ") || rest.starts_with("const unsafe fn ") || rest.starts_with("const async fn ") {
            rest = &rest["const ".len()..];
        }
        if rest.len() == before {
            break;
        }
    }
    let (keyword, r) = rest.split_once(' ')?;
    // An inline module (`pub mod types {`) is an item of its file: its contents are indented.
    let inline_module = keyword == "mod" && rest.ends_with('{');
    if !ITEM_KEYWORDS.contains(&keyword) && !inline_module {
        return None;
    }
    let name = ident(r);
    let value = matches!(keyword, "fn" | "const" | "static");
    (!name.is_empty()).then_some((name, private, value))
}

/// The names an `impl` line is for, outside its generic parameters: the type's and, for a trait
/// impl, the trait's (`impl<T: Bound> Trait<X> for Type<T>` gives Trait, X, Type, T; never
/// Bound).
fn impl_of(line: &str) -> Vec<String> {
    let line = line.strip_prefix("unsafe ").unwrap_or(line);
    let Some(mut rest) = line.strip_prefix("impl") else { return Vec::new() };
    let mut generics = BTreeSet::new();
    if rest.starts_with('<') {
        let mut depth = 0;
        let mut end = rest.len();
        for (i, c) in rest.char_indices() {
            match c {
                '<' => depth += 1,
                '>' => {
                    depth -= 1;
                    if depth == 0 {
                        end = i + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        // `<T: Bound, const N: usize>`: each parameter's name, before its bounds.
        generics = rest[1..end.saturating_sub(1)]
            .split(',')
            .filter_map(|p| p.trim().trim_start_matches("const ").split([':', ' ']).next().map(String::from))
            .collect();
        rest = &rest[end..];
    } else if !rest.starts_with(' ') {
        return Vec::new();
    }
    let head = rest.split(" where ").next().unwrap_or(rest).split('{').next().unwrap_or(rest);
    words(head).into_iter().filter(|w| !["for", "dyn", "mut", "const"].contains(&w.as_str()) && !generics.contains(w)).collect()
}

/// Every file of a covered crate: `src/` (and `build.rs`), without the files of test modules.
fn sources(krate: &'static str, dir: &Path) -> Vec<Source> {
    let mut paths = BTreeSet::new();
    collect(&dir.join("src"), &mut paths);
    let texts: BTreeMap<PathBuf, String> =
        paths.iter().map(|p| (p.clone(), std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))).collect();
    let tests: BTreeSet<PathBuf> = texts.iter().filter(|(p, _)| is_rs(p)).flat_map(|(p, t)| test_module_files(p, t)).collect();
    texts
        .into_iter()
        .filter(|(p, _)| !tests.iter().any(|t| p.starts_with(t)))
        .map(|(path, raw)| {
            let text = if is_rs(&path) { significant(&raw) } else { raw.clone() };
            // A re-export (`pub use`) uses nothing itself: whoever uses the name writes it.
            let used: String = if is_rs(&path) {
                code_lines(&raw)
                    .lines()
                    .filter(|l| !(l.starts_with("pub use ") || l.starts_with("pub(crate) use ")))
                    .collect::<Vec<_>>()
                    .join("\n")
            } else {
                String::new()
            };
            // Items and impls from the raw text's unindented lines (rustfmt's top level).
            let top: Vec<&str> = if is_rs(&path) { top_level_lines(&raw) } else { Vec::new() };
            let items = top.iter().filter_map(|l| item_of(l)).collect();
            let impls = top.iter().flat_map(|l| impl_of(l)).collect();
            let module_dir = module_dir(&path);
            let (words, path_only) = names(&used);
            Source { words, path_only, path, krate, text, items, impls, module_dir }
        })
        .collect()
}

/// The unindented lines of a file's code (rustfmt's top level), test items left out.
fn top_level_lines(raw: &str) -> Vec<&str> {
    kept_lines(raw).into_iter().filter(|l| !l.is_empty() && !l.starts_with(char::is_whitespace)).collect()
}

fn is_rs(p: &Path) -> bool {
    p.extension().is_some_and(|x| x == "rs")
}

fn collect(path: &Path, out: &mut BTreeSet<PathBuf>) {
    if path.is_file() {
        out.insert(path.to_path_buf());
        return;
    }
    for e in std::fs::read_dir(path).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "wgsl" || x == "txt" || x == "json") {
            out.insert(p);
        }
    }
}

/// Where the children of a file's module live: `a/` for `a.rs`, the folder itself for
/// `mod.rs` and `lib.rs`.
fn module_dir(file: &Path) -> PathBuf {
    let dir = file.parent().unwrap_or(Path::new("")).to_path_buf();
    match file.file_stem().and_then(|s| s.to_str()) {
        Some("mod" | "lib" | "main") => dir,
        Some(stem) => dir.join(stem),
        None => dir,
    }
}

/// The files of the modules a file declares as `#[cfg(test)] mod name;` (or with `#[path]`).
fn test_module_files(file: &Path, text: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut pending = false;
    let mut path_attr: Option<String> = None;
    for line in text.lines() {
        let code = strip_comment(line).trim();
        let rest = match code.strip_prefix("#[cfg(test)]") {
            Some(r) => {
                pending = true;
                r.trim()
            }
            None => code,
        };
        if let Some(p) = rest.strip_prefix("#[path = \"").and_then(|r| r.split_once('"')) {
            path_attr = Some(p.0.to_string());
            continue;
        }
        if rest.is_empty() {
            continue;
        }
        let declared = rest.strip_prefix("mod ").or_else(|| rest.strip_prefix("pub mod ")).and_then(|r| r.strip_suffix(';'));
        if let (true, Some(name)) = (pending, declared) {
            let dir = module_dir(file);
            match &path_attr {
                Some(p) => out.push(file.parent().unwrap_or(Path::new("")).join(p)),
                None => {
                    out.push(dir.join(format!("{}.rs", name.trim())));
                    out.push(dir.join(name.trim()));
                }
            }
        }
        pending = false;
        path_attr = None;
    }
    out
}

/// The files a kind's outputs can depend on, by [`Source`] index.
fn covered(kind: &str, all: &[Source]) -> BTreeSet<usize> {
    covered_with_reasons(kind, all).into_keys().collect()
}

/// [`covered`], with why each file is: the name that pulled it in and the file that wrote it.
fn covered_with_reasons(kind: &str, all: &[Source]) -> BTreeMap<usize, String> {
    let defined: BTreeSet<&str> = all.iter().flat_map(|s| s.items.iter().map(|(n, _, _)| n.as_str())).collect();
    let src = root().join("src");
    let own = [src.join(format!("{kind}.rs")), src.join(kind)];
    let mut reasons: BTreeMap<usize, String> =
        (0..all.len()).filter(|&i| own.iter().any(|o| all[i].path.starts_with(o))).map(|i| (i, "the kind's module".to_string())).collect();
    assert!(!reasons.is_empty(), "kind `{kind}` has no module src/{kind}.rs: the lock finds a kind's code by its name");
    loop {
        let files: BTreeSet<usize> = reasons.keys().copied().collect();
        // The names each crate's files can resolve: written in that crate or in one that uses it.
        let words_for = |krate: &str| -> BTreeSet<&str> {
            files
                .iter()
                .filter(|&&i| all[i].krate == krate || (can_name(all[i].krate, krate) && all[i].words.contains(krate)))
                .flat_map(|&i| all[i].words.iter().map(String::as_str))
                .collect()
        };
        let crates: BTreeSet<&str> = CRATES
            .iter()
            .map(|c| c.0)
            .filter(|c| {
                *c == "n2p_kinds" || files.iter().any(|&i| all[i].krate != *c && can_name(all[i].krate, c) && all[i].words.contains(*c))
            })
            .collect();
        let words: BTreeMap<&str, BTreeSet<&str>> = crates.iter().map(|c| (*c, words_for(c))).collect();
        let writer = |w: &str, krate: &str| {
            files
                .iter()
                .find(|&&i| can_name(all[i].krate, krate) && all[i].words.contains(w))
                .map_or_else(String::new, |&i| display(&all[i].path))
        };
        let texts: Vec<&str> = files.iter().map(|&i| all[i].text.as_str()).collect();
        for (j, s) in all.iter().enumerate() {
            let Some(words) = words.get(s.krate).filter(|_| !files.contains(&j)) else { continue };
            let named = s.items.iter().find(|(name, private, value)| {
                words.contains(name.as_str())
                    && (!value
                        || files
                            .iter()
                            .any(|&i| can_name(all[i].krate, s.krate) && all[i].words.contains(name) && !all[i].path_only.contains(name)))
                    && (!private
                        || files
                            .iter()
                            .any(|&i| all[i].krate == s.krate && all[i].path.starts_with(&s.module_dir) && all[i].words.contains(name)))
            });
            // An impl block is code of a type or trait these crates define (`impl Default for
            // Scene`, `impl SceneArtifact for Vec<u8>`), pulled in when that name is used:
            // std's names alone (Default, Display) would pull every file.
            let implements = s.impls.iter().find(|t| defined.contains(t.as_str()) && words.contains(t.as_str()));
            let embedded = !is_rs(&s.path)
                && s.path.file_name().and_then(|n| n.to_str()).is_some_and(|n| texts.iter().any(|t| t.contains(&format!("{n}\""))));
            let why = match (named, implements) {
                (Some((name, _, _)), _) => Some(format!("defines `{name}`, named in {}", writer(name, s.krate))),
                (None, Some(t)) => Some(format!("has an impl for `{t}`, named in {}", writer(t, s.krate))),
                (None, None) => embedded.then(|| "embedded by name".to_string()),
            };
            if let Some(why) = why {
                reasons.insert(j, why);
            }
        }
        if reasons.len() == files.len() {
            return reasons;
        }
    }
}

/// Cargo.lock's packages: `name version` and the packages each depends on.
struct LockFile {
    versions: BTreeMap<String, Vec<String>>,
    deps: BTreeMap<(String, String), Vec<String>>,
}

fn lock_file() -> LockFile {
    let text = std::fs::read_to_string(root().join("../../Cargo.lock")).expect("Cargo.lock");
    let mut versions: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut deps = BTreeMap::new();
    for block in text.split("[[package]]").skip(1) {
        let field =
            |k: &str| block.lines().find_map(|l| l.strip_prefix(&format!("{k} = \"")).and_then(|r| r.strip_suffix('"')).map(String::from));
        let (Some(name), Some(version)) = (field("name"), field("version")) else { continue };
        let list: Vec<String> = block
            .split_once("dependencies = [")
            .map(|(_, r)| r.split(']').next().unwrap_or(""))
            .unwrap_or("")
            .split(',')
            .map(|d| d.trim().trim_matches('"').to_string())
            .filter(|d| !d.is_empty())
            .collect();
        versions.entry(name.clone()).or_default().push(version.clone());
        deps.insert((name, version), list);
    }
    LockFile { versions, deps }
}

impl LockFile {
    /// A dependency as Cargo.lock writes it (`name` or `name version`) to its `(name, version)`.
    fn resolve(&self, dep: &str) -> Option<(String, String)> {
        let mut parts = dep.split_whitespace();
        let name = parts.next()?.to_string();
        let version = match parts.next() {
            Some(v) => v.to_string(),
            None => self.versions.get(&name)?.first()?.clone(),
        };
        Some((name, version))
    }

    /// A package's version and a digest of every package under it.
    fn closure(&self, name: &str) -> Option<(String, String)> {
        let start = self.resolve(name)?;
        let mut seen = BTreeSet::new();
        let mut todo = vec![start.clone()];
        while let Some(p) = todo.pop() {
            if seen.insert(p.clone()) {
                for d in self.deps.get(&p).into_iter().flatten() {
                    todo.extend(self.resolve(d));
                }
            }
        }
        let listed: Vec<String> = seen.iter().map(|(n, v)| format!("{n} {v}")).collect();
        Some((start.1, blake3::hash(listed.join("\n").as_bytes()).to_hex()[..16].to_string()))
    }
}

/// The crates.io packages a crate's manifest depends on (not dev- or build-dependencies), by
/// the name code writes (`percent_encoding`) and the package name.
fn manifest_deps(dir: &Path) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut out = Vec::new();
    let mut in_deps = false;
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if !in_deps || line.is_empty() || line.starts_with('#') {
            continue;
        }
        let key = line.split(['=', '.']).next().unwrap_or("").trim();
        if key.starts_with("n2p") || key.is_empty() {
            continue;
        }
        let package = line.split_once("package = \"").and_then(|(_, r)| r.split_once('"')).map_or(key, |(p, _)| p);
        out.push((key.replace('-', "_"), package.to_string()));
    }
    out
}

struct Entry {
    version: u32,
    digest: String,
    /// Files (repository paths) and dependencies (`crate:NAME@VERSION`), each with its digest.
    parts: BTreeMap<String, String>,
    /// Why it was last re-locked.
    why: Option<String>,
}

fn display(f: &Path) -> String {
    let canonical = f.canonicalize().unwrap_or_else(|_| f.to_path_buf());
    let repo = root().join("../..").canonicalize().expect("repo root");
    canonical.strip_prefix(&repo).unwrap_or(&canonical).display().to_string()
}

fn current() -> BTreeMap<String, Entry> {
    let all: Vec<Source> = CRATES.iter().flat_map(|(name, dir, _)| sources(name, &root().join(dir))).collect();
    let lock = lock_file();
    let deps: BTreeMap<&str, Vec<(String, String)>> = CRATES.iter().map(|(n, dir, _)| (*n, manifest_deps(&root().join(dir)))).collect();
    let registry = n2p_kinds::builtin_registry().expect("registry");
    let names: Vec<String> = registry.names().map(String::from).collect();
    names
        .into_iter()
        .map(|name| {
            let files = covered(&name, &all);
            let mut parts: BTreeMap<String, String> =
                files.iter().map(|&i| (display(&all[i].path), blake3::hash(all[i].text.as_bytes()).to_hex()[..16].to_string())).collect();
            // A dependency counts where covered code of the crate that declares it writes its name.
            for (krate, list) in &deps {
                let words: BTreeSet<&str> =
                    files.iter().filter(|&&i| all[i].krate == *krate).flat_map(|&i| all[i].words.iter().map(String::as_str)).collect();
                for (code_name, package) in list {
                    if words.contains(code_name.as_str()) {
                        let (version, closure) = lock.closure(package).unwrap_or_else(|| panic!("{package} is not in Cargo.lock"));
                        parts.insert(format!("crate:{package}@{version}"), closure);
                    }
                }
            }
            let mut all_hash = blake3::Hasher::new();
            for (k, d) in &parts {
                all_hash.update(k.as_bytes());
                all_hash.update(d.as_bytes());
            }
            let version = registry.get(&name).expect("kind").schema().version;
            (name, Entry { version, digest: all_hash.finalize().to_hex()[..16].to_string(), parts, why: None })
        })
        .collect()
}

/// `kind NAME VERSION DIGEST` lines, each followed by its `why` line and `  PART DIGEST` lines.
fn render(entries: &BTreeMap<String, Entry>) -> String {
    let mut out = String::from(
        "# Generated by `N2P_UPDATE_KINDS_LOCK=\"why\" cargo test -p n2p-kinds --test kinds_lock`; see that test.\n\
         # kind NAME VERSION DIGEST; why it was last re-locked; the digest of each source file it can run (comments,\n\
         # blank lines and tests left out) and of each crates.io dependency that code uses (its version, and all under it).\n",
    );
    for (name, e) in entries {
        out.push_str(&format!("kind {name} {} {}\n", e.version, e.digest));
        if let Some(why) = &e.why {
            out.push_str(&format!("  why {why}\n"));
        }
        for (f, d) in &e.parts {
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
        let entry = |out: &mut BTreeMap<String, Entry>| -> String {
            let name = last.clone().unwrap_or_else(|| panic!("{LOCK}: `{line}` before any kind"));
            assert!(out.contains_key(&name), "{LOCK}: no entry {name}");
            name
        };
        match (line.starts_with("kind "), parts.as_slice()) {
            (true, [_, name, version, digest]) => {
                let version = version.parse().unwrap_or_else(|_| panic!("{LOCK}: bad version in `{line}`"));
                out.insert(name.to_string(), Entry { version, digest: digest.to_string(), parts: BTreeMap::new(), why: None });
                last = Some(name.to_string());
            }
            (false, ["why", ..]) => {
                let name = entry(&mut out);
                out.get_mut(&name).expect("entry").why = Some(line.trim().trim_start_matches("why").trim().to_string());
            }
            (false, [part, digest]) => {
                let name = entry(&mut out);
                out.get_mut(&name).expect("entry").parts.insert(part.to_string(), digest.to_string());
            }
            _ => panic!("{LOCK}: cannot read `{line}`"),
        }
    }
    out
}

/// What changed in a kind since the lock: parts added, changed or gone.
fn changes(old: &Entry, new: &Entry) -> Vec<String> {
    new.parts
        .iter()
        .filter(|(f, d)| old.parts.get(*f) != Some(*d))
        .map(|(f, _)| f.clone())
        .chain(old.parts.keys().filter(|f| !new.parts.contains_key(*f)).map(|f| format!("{f} (gone)")))
        .collect()
}

#[test]
fn every_kind_whose_code_changed_was_bumped_or_relocked() {
    let mut now = current();
    let path = root().join(LOCK);
    let locked = parse(&std::fs::read_to_string(&path).unwrap_or_default());
    let relock = "N2P_UPDATE_KINDS_LOCK=\"why\" cargo test -p n2p-kinds --test kinds_lock";
    if let Some(why) = std::env::var_os("N2P_UPDATE_KINDS_LOCK") {
        let why = why.to_string_lossy().trim().to_string();
        assert!(!why.is_empty() && why != "1", "say why the kinds re-lock: {relock}");
        for (name, e) in now.iter_mut() {
            match locked.get(name) {
                Some(old) if old.digest == e.digest && old.version == e.version => e.why = old.why.clone(),
                old => {
                    let what = old.map_or_else(|| vec!["new".to_string()], |o| changes(o, e));
                    eprintln!("re-locked {name}: {}", what.join(", "));
                    e.why = Some(why.clone());
                }
            }
        }
        std::fs::write(&path, render(&now)).expect("writing the lock");
        return;
    }
    if let Ok(kind) = std::env::var("N2P_KINDS_LOCK_EXPLAIN") {
        let all: Vec<Source> = CRATES.iter().flat_map(|(name, dir, _)| sources(name, &root().join(dir))).collect();
        for (i, why) in covered_with_reasons(&kind, &all) {
            eprintln!("{}: {why}", display(&all[i].path));
        }
    }
    let mut problems = Vec::new();
    for (name, e) in &now {
        let Some(old) = locked.get(name) else {
            problems.push(format!("kind `{name}` is not in {LOCK}: run {relock}"));
            continue;
        };
        if old.version != e.version {
            problems.push(format!("kind `{name}` is version {} but {LOCK} says {}: run {relock}", e.version, old.version));
        } else if old.digest != e.digest {
            problems.push(format!(
                "kind `{name}` (version {}): its code changed ({}) but its version did not. If its outputs may change, bump its version \
                 (cached results re-run after the upgrade); if they cannot, re-lock. Either way then run {relock}",
                e.version,
                changes(old, e).join(", ")
            ));
        }
    }
    for name in locked.keys().filter(|n| !now.contains_key(*n)) {
        problems.push(format!("{LOCK} names `{name}`, which is no longer a built-in kind: run {relock}"));
    }
    assert!(problems.is_empty(), "{LOCK} is out of date:\n  {}", problems.join("\n  "));
}

#[test]
fn comments_blank_lines_and_test_code_do_not_count() {
    let a = "fn f() -> u32 {\n    1 // one\n}\n";
    let b = "// A doc.\nfn f() -> u32 {\n\n    1\n}\n#[cfg(test)]\nmod tests {\n    #[test]\n    fn t() { assert!(true); }\n}\n\
             #[cfg(test)]\ntype Probe = u8;\n#[cfg(test)]\nfn probe() {\n    let x = 1;\n}\n#[cfg(test)] mod gpu_tests;\n";
    assert_eq!(significant(a), significant(b));
    assert_ne!(significant(a), significant("fn f() -> u32 {\n    2\n}\n"));
    assert_eq!(significant("let u = \"https://a/b\"; // c\n"), "letu=\"https://a/b\";", "a URL is code");
    let wrapped = "fn g() {\n    call(\n        a,\n        b,\n    );\n}\n";
    assert_eq!(significant(wrapped), significant("fn g() { call(a, b); }\n"), "rustfmt's re-wrapping is not a change");
    assert_ne!(significant("let s = \"a b\";"), significant("let s = \"ab\";"), "inside a string, spaces count");
    let file = Path::new("/c/src/gpu.rs");
    assert_eq!(
        test_module_files(file, "#[cfg(test)]\nmod gpu_tests;\nmod kept;\n#[cfg(test)]\n#[path = \"t/x.rs\"]\nmod other;\n"),
        [PathBuf::from("/c/src/gpu/gpu_tests.rs"), PathBuf::from("/c/src/gpu/gpu_tests"), PathBuf::from("/c/src/t/x.rs")]
    );
}

#[test]
fn item_names_are_told_from_methods_fields_variants_and_lifetimes() {
    let w = words("let s = Scene::from_artifact(a)?; s.load(); n2p_scene::load(p); fn f<'a>(x: &'a u8) {} Mode::Kernel; _");
    for kept in ["Scene", "n2p_scene", "load", "a", "p", "f", "x", "u8", "Mode"] {
        assert!(w.contains(kept), "{kept}: {w:?}");
    }
    for left in ["from_artifact", "Kernel", "_"] {
        assert!(!w.contains(left), "{left}: {w:?}");
    }
    assert!(!words("s.load()").contains("load"), "a method is not a free function");
    let (all, path_only) = names("image::open(p); decode::image(b)");
    assert!(all.contains("image") && !path_only.contains("image"), "`image` is also called: {path_only:?}");
    assert!(path_only.contains("decode"), "{path_only:?}");
    let (all, path_only) = names("fn to_bytes(&self) { let a = f(x: 1); let s = \"crop\"; }");
    assert!(!all.contains("crop"), "a string's words are no names: {all:?}");
    for bound in ["to_bytes", "a", "x"] {
        assert!(path_only.contains(bound), "`{bound}` is defined or bound here, not used: {path_only:?}");
    }
    assert!(!path_only.contains("f"), "`f` is called");
}

#[test]
fn items_and_impls_are_read_from_top_level_lines() {
    assert_eq!(item_of("pub fn load(dir: &Path) -> Scene {"), Some(("load".into(), false, true)));
    assert_eq!(item_of("pub(crate) struct Board<'a> {"), Some(("Board".into(), false, false)));
    assert_eq!(item_of("fn helper() {"), Some(("helper".into(), true, true)));
    assert_eq!(item_of("const fn cells() -> usize {"), Some(("cells".into(), true, true)));
    assert_eq!(item_of("macro_rules! kinds {"), Some(("kinds".into(), false, false)));
    assert_eq!(item_of("impl Foo {"), None);
    assert_eq!(item_of("mod region;"), None, "a module is found through its items");
    assert_eq!(item_of("pub mod types {"), Some(("types".into(), false, false)), "an inline module's items are indented");
    assert_eq!(item_of("pub const CELL: f64 = 0.5;"), Some(("CELL".into(), false, true)));
    assert_eq!(impl_of("impl<T: Bound> Trait<X> for Type<T> {"), ["Trait", "Type", "X"]);
    assert_eq!(impl_of("impl<'a> View<'a> {"), ["View"]);
    assert_eq!(impl_of("unsafe impl Send for Field {"), ["Field", "Send"]);
    assert!(impl_of("impl<T: Bound> Trait for Type<T> {").iter().all(|w| w != "Bound"));
    assert_eq!(impl_of("implement_this()"), Vec::<String>::new());
}

/// The lock follows names: a kind that names the region search covers region.rs and not the
/// NeRF trainer; one that names the trainer covers it.
#[test]
fn a_kind_covers_the_files_it_names_not_whole_crates() {
    let all: Vec<Source> = CRATES.iter().flat_map(|(name, dir, _)| sources(name, &root().join(dir))).collect();
    let files = |kind: &str| -> BTreeSet<String> { covered(kind, &all).iter().map(|&i| display(&all[i].path)).collect() };
    let masks = files("object_masks");
    assert!(masks.contains("nodes/scene/src/geometry/region.rs"), "{masks:?}");
    assert!(!masks.iter().any(|f| f.starts_with("nodes/nerf/")), "object_masks runs no NeRF code: {masks:?}");
    let train = files("nerf_train");
    assert!(train.iter().any(|f| f.starts_with("nodes/nerf/src/")), "{train:?}");
    assert!(train.contains("nodes/nerf-gpu/src/field.wgsl"), "an embedded shader is covered: {train:?}");
    for set in [&masks, &train] {
        assert!(
            !set.iter().any(|f| f.ends_with("gpu_tests.rs") || f.ends_with("/tests.rs")),
            "test files are not code a kind runs: {set:?}"
        );
    }
}
