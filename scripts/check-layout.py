#!/usr/bin/env python3
"""Checks the workspace's layout rules (docs/ARCHITECTURE.md, "Invariants"); fails on a break.

1. No file of non-test code over 700 lines (test modules, `tests.rs` and test-support files do
   not count), and no CLI module (`src/cli/`) over 400.
2. No function of non-test code over 120 lines in the engine's crates (`engine/`: the engine,
   the plugin host, the object store), where a long function is the hardest code to change.
3. No import cycles between the modules of a crate:

A module's references (`use crate::a::b`, `super::x`, inline `crate::a::f()` paths) are edges
between modules. An edge from a module to one of its ancestors or descendants is not counted
(a parent and its children are one unit: `pub use child::T` beside `super::T` is fine); any
other edge is counted between the two children of their lowest common ancestor, so
`scene/dataset.rs` -> `scene/nerfstudio.rs` -> `scene/dataset.rs` is a cycle, and so is
`registry` -> `graph` -> `registry`. Test modules (`#[cfg(test)] mod ...`) are skipped.

    python3 scripts/check-layout.py            # every crate of the workspace
    python3 scripts/check-layout.py --self-test
"""

import re
import sys
import tempfile
from pathlib import Path

MOD_DECL = re.compile(r"^\s*(?:#\[cfg\(test\)\]\s*)?(?:pub(?:\([a-z]+\))?\s+)?mod\s+([a-z_][a-z0-9_]*)\s*;", re.M)
TEST_MOD_DECL = re.compile(r"#\[cfg\((?:test|any\(test[^)]*\))\)\]\s*(?:pub(?:\([a-z]+\))?\s+)?mod\s+([a-z_][a-z0-9_]*)\s*;")
PATH = re.compile(r"\b(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")
USE = re.compile(r"\buse\s+((?:crate|super|self)::[^;]+);", re.S)


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


def strip_inline_tests(text):
    """Drops `#[cfg(test)] mod name { ... }` blocks."""
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]\s*(?:pub(?:\([a-z]+\))?\s+)?mod\s+[a-z_][a-z0-9_]*\s*\{", text):
        if m.start() < i:
            continue
        out.append(text[i : m.start()])
        depth, j = 1, m.end()
        while j < len(text) and depth:
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        i = j
    out.append(text[i:])
    return "".join(out)


def expand_use(tree):
    """`a::{b, c::{d}}` -> [`a::b`, `a::c::d`]."""
    tree = re.sub(r"\s+", "", tree)
    brace = tree.find("{")
    if brace < 0:
        return [tree.split(" as ")[0]]
    prefix, inner = tree[:brace], tree[brace + 1 : tree.rfind("}")]
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        depth += {"{": 1, "}": -1}.get(ch, 0)
        cur += ch
    parts.append(cur)
    out = []
    for p in parts:
        if p in ("", "self"):
            if p == "self":
                out.append(prefix.rstrip(":"))
            continue
        out.extend(expand_use(prefix + p))
    return out


class Crate:
    def __init__(self, root_file):
        self.files = {}  # module path tuple -> file
        self.walk((), Path(root_file))

    def walk(self, path, file):
        self.files[path] = file
        text = strip_comments(file.read_text())
        tests = set(TEST_MOD_DECL.findall(text))
        base = file.parent if file.name in ("lib.rs", "main.rs", "mod.rs") else file.parent / file.stem
        for name in MOD_DECL.findall(text):
            if name in tests:
                continue
            for cand in (base / f"{name}.rs", base / name / "mod.rs"):
                if cand.exists():
                    self.walk(path + (name,), cand)
                    break

    def resolve(self, here, segments):
        """The module a path names (its longest module prefix)."""
        head, rest = segments[0], segments[1:]
        if head == "crate":
            cur = ()
        elif head == "self":
            cur = here
        else:  # super, possibly repeated
            cur = here[:-1]
            while rest and rest[0] == "super":
                cur, rest = cur[:-1], rest[1:]
        for s in rest:
            if cur + (s,) in self.files:
                cur = cur + (s,)
            else:
                break
        return cur

    def edges(self):
        out = {}
        for mod, file in self.files.items():
            text = strip_inline_tests(strip_comments(file.read_text()))
            paths = []
            for u in USE.findall(text):
                paths.extend(expand_use(u))
            for m in PATH.finditer(text):
                paths.append(m.group(1) + m.group(2))
            for p in paths:
                target = self.resolve(mod, p.split("::"))
                n = 0
                while n < min(len(mod), len(target)) and mod[n] == target[n]:
                    n += 1
                if n == len(mod) or n == len(target):
                    continue  # ancestor or descendant
                a, b = mod[: n + 1], target[: n + 1]
                out.setdefault(a, {}).setdefault(b, set()).add((file, p))
        return out


def cycles(edges):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]
    nodes = set(edges) | {b for bs in edges.values() for b in bs}

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return found


def crate_roots(workspace):
    roots = []
    for manifest in sorted(workspace.rglob("Cargo.toml")):
        parts = manifest.relative_to(workspace).parts
        if any(p == "target" or p.startswith(".") for p in parts[:-1]):
            continue
        text = manifest.read_text()
        if "[package]" not in text:
            continue
        lib = re.search(r'\[lib\][^\[]*?path\s*=\s*"([^"]+)"', text, re.S)
        for rel in ([lib.group(1)] if lib else []) + ["src/lib.rs", "src/main.rs"]:
            f = manifest.parent / rel
            if f.exists() and f not in roots:
                roots.append(f)
    return roots


def check(roots, workspace):
    failed = False
    for root in roots:
        crate = Crate(root)
        e = crate.edges()
        for comp in cycles(e):
            failed = True
            names = ["::".join(m) or "(root)" for m in comp]
            print(f"error: modules of {root.relative_to(workspace)} import each other in a cycle: {', '.join(names)}")
            for a in comp:
                for b in comp:
                    for file, path in sorted(e.get(a, {}).get(b, ()))[:2]:
                        print(f"  {'::'.join(a)} -> {'::'.join(b)}: `{path}` in {file.relative_to(workspace)}")
    return failed


FILE_LIMIT = 700
CLI_LIMIT = 400
TEST_FILES = ("tests.rs", "test_support.rs", "testing.rs")


def code_lines(file):
    """Lines of a file that are not test code."""
    if file.name in TEST_FILES or "tests" in file.parts or "benches" in file.parts:
        return 0
    return strip_inline_tests(file.read_text()).count("\n")


def check_sizes(roots, workspace, report=print):
    failed = False
    for root in roots:
        for file in sorted(set(Crate(root).files.values())):
            rel = file.relative_to(workspace)
            limit = CLI_LIMIT if rel.parts[:2] == ("src", "cli") else FILE_LIMIT
            n = code_lines(file)
            if n > limit:
                failed = True
                report(f"error: {rel} has {n} lines of non-test code, over the limit of {limit}; split it by concern")
    return failed


FUNCTION_LIMIT = 120
FN_START = re.compile(r"^\s*(?:pub(?:\([a-z]+\))?\s+)?(?:const\s+)?(?:async\s+)?(?:unsafe\s+)?fn\s+([A-Za-z_][A-Za-z0-9_]*)")


def blank_literals(line):
    """The line with string and character literals emptied, so their braces do not count."""
    line = re.sub(r'"(?:\\.|[^"\\])*"', '""', line)
    return re.sub(r"b?'(?:\\.|[^'\\])'", "''", line)


def long_functions(text, limit=FUNCTION_LIMIT):
    """(name, first line, length) of every function body over `limit` lines, test modules left out."""
    lines = strip_comments(strip_inline_tests(text)).split("\n")
    found, i = [], 0
    while i < len(lines):
        m = FN_START.match(lines[i])
        if not m:
            i += 1
            continue
        depth, opened, j = 0, False, i
        while j < len(lines):
            code = blank_literals(lines[j])
            if not opened and ";" in code and "{" not in code:
                break  # a declaration without a body
            depth += code.count("{") - code.count("}")
            opened = opened or "{" in code
            if opened and depth <= 0:
                break
            j += 1
        if opened and j - i + 1 > limit:
            found.append((m.group(1), i + 1, j - i + 1))
        i = j + 1 if opened else i + 1
    return found


def check_functions(roots, workspace, report=print):
    failed = False
    for root in roots:
        for file in sorted(set(Crate(root).files.values())):
            rel = file.relative_to(workspace)
            if rel.parts[0] != "engine" or code_lines(file) == 0:
                continue
            for name, line, n in long_functions(file.read_text()):
                failed = True
                report(f"error: {rel}:{line}: `{name}` is {n} lines, over the limit of {FUNCTION_LIMIT}; split it into steps")
    return failed


def self_test():
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "src"
        (src / "scene").mkdir(parents=True)
        (src / "lib.rs").write_text("pub mod scene;\npub mod a;\npub mod b;\n#[cfg(test)]\nmod tests;\n")
        (src / "tests.rs").write_text("use crate::a::x;\n")
        (src / "a.rs").write_text("use crate::{scene::Scene, b::y};\npub fn x() {}\n#[cfg(test)]\nmod tests {\n use crate::b::*;\n}\n")
        (src / "b.rs").write_text("pub fn y() { crate::scene::load(); }\n")
        (src / "scene" / "mod.rs").write_text("mod nerfstudio;\nmod dataset;\npub use nerfstudio::load;\npub struct Scene;\n")
        (src / "scene" / "nerfstudio.rs").write_text("use super::dataset::asin;\nuse super::Scene;\npub fn load() {}\n")
        (src / "scene" / "dataset.rs").write_text("pub fn asin() { super::nerfstudio::load() }\n")
        e = Crate(src / "lib.rs").edges()
        found = cycles(e)
        assert found == [[("scene", "dataset"), ("scene", "nerfstudio")]], found
        (src / "b.rs").write_text("pub fn y() { crate::a::x(); }\n")
        found = cycles(Crate(src / "lib.rs").edges())
        assert [("a",), ("b",)] in found, found
        (src / "b.rs").write_text("pub fn y() {}\n" * (FILE_LIMIT + 1) + "#[cfg(test)]\nmod tests {\n" + "\n" * 5000 + "}\n")
        assert code_lines(src / "b.rs") == FILE_LIMIT + 2, code_lines(src / "b.rs")
        assert check_sizes([src / "lib.rs"], Path(d), report=lambda _: None)
        body = "    let x = b'{';\n    // }\n" + "    f();\n" * (FUNCTION_LIMIT - 4)
        short = "fn short() {\n" + body + "}\n"
        assert long_functions(short) == [], long_functions(short)
        long = "pub(crate) fn long(a: u8) -> u8 {\n" + body + "    g();\n    h();\n}\nfn after() {}\n"
        assert long_functions(long) == [("long", 1, FUNCTION_LIMIT + 2)], long_functions(long)
        assert long_functions("#[cfg(test)]\nmod tests {\n" + long + "}\n") == []
    print("check-layout: self-test passed")


if __name__ == "__main__":
    workspace = Path(__file__).resolve().parent.parent
    if "--self-test" in sys.argv:
        self_test()
        sys.exit(0)
    roots = crate_roots(workspace)
    failed = check(roots, workspace)
    failed = check_sizes(roots, workspace) or failed
    failed = check_functions(roots, workspace) or failed
    if failed:
        sys.exit(1)
    print(
        f"check-layout: {len(roots)} crate roots, no module import cycles, no file over {FILE_LIMIT} lines (CLI modules {CLI_LIMIT}), "
        f"no engine function over {FUNCTION_LIMIT}"
    )
