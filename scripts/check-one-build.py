#!/usr/bin/env python3
"""Fails when the test build compiles a registry crate the binary's build already compiled.

`cargo build` and `cargo test` resolve features separately (resolver 2 and later): a
dev-dependency that turns on a feature of a shared crate gives that crate, and everything built
on it, a second build for the tests. On this workspace that was wasmtime, cranelift, wgpu and the
object store, minutes of a clean CI run. The workspace Cargo.toml asks for the same features in
the normal build instead (see `serde_core` there); this check keeps it so when a new
dev-dependency arrives.

Both inputs are the stdout of cargo with `--message-format=json-render-diagnostics`:

    cargo build --workspace --message-format=json-render-diagnostics > build.json
    cargo test --workspace --no-run --message-format=json-render-diagnostics > test.json
    python3 scripts/check-one-build.py build.json test.json
    python3 scripts/check-one-build.py --self-test

A test build that compiles nothing new (a warm target) passes trivially; the check bites on a
clean clone, which is what CI builds.
"""

import json
import sys
import tempfile
from pathlib import Path


def artifacts(path):
    """(package id, target name) -> set of output files, and the set compiled (not fresh)."""
    outputs, compiled = {}, set()
    for line in Path(path).read_text().splitlines():
        if not line.startswith("{"):
            continue
        message = json.loads(line)
        if message.get("reason") != "compiler-artifact":
            continue
        key = (message["package_id"], message["target"]["name"])
        outputs.setdefault(key, set()).update(message.get("filenames") or [])
        if not message.get("fresh", False):
            compiled.add(key)
    return outputs, compiled


def rebuilt_twice(build_json, test_json):
    """Registry crates the test build compiled although the build had them, with new outputs."""
    build_outputs, _ = artifacts(build_json)
    test_outputs, test_compiled = artifacts(test_json)
    twice = []
    for key in sorted(test_compiled):
        package_id, _target = key
        if not package_id.startswith("registry+") or key not in build_outputs:
            continue
        if not test_outputs.get(key, set()) <= build_outputs[key]:
            twice.append(key)
    return twice


def package_name(package_id):
    # "registry+https://...crates.io-index#wasmtime@48.0.11" -> "wasmtime@48.0.11"
    return package_id.rsplit("#", 1)[-1]


def self_test():
    def message(package_id, name, files, fresh):
        return json.dumps(
            {
                "reason": "compiler-artifact",
                "package_id": package_id,
                "target": {"name": name},
                "filenames": files,
                "fresh": fresh,
            }
        )

    shared = "registry+https://github.com/rust-lang/crates.io-index#shared@1.0.0"
    dev_only = "registry+https://github.com/rust-lang/crates.io-index#devonly@1.0.0"
    local = "path+file:///w/engine#n2p-engine@0.1.0"
    build = [
        message(shared, "shared", ["/t/libshared-aaaa.rlib"], False),
        message(local, "n2p_engine", ["/t/libn2p_engine-1111.rlib"], False),
    ]
    same_features = [
        message(shared, "shared", ["/t/libshared-aaaa.rlib"], True),
        message(dev_only, "devonly", ["/t/libdevonly-cccc.rlib"], False),
        message(local, "n2p_engine", ["/t/n2p_engine-2222"], False),
    ]
    other_features = [
        message(shared, "shared", ["/t/libshared-bbbb.rlib"], False),
        message(dev_only, "devonly", ["/t/libdevonly-cccc.rlib"], False),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for name, lines in [("build", build), ("same", same_features), ("other", other_features)]:
            paths[name] = Path(tmp) / f"{name}.json"
            paths[name].write_text("\n".join(lines) + "\n")
        assert rebuilt_twice(paths["build"], paths["same"]) == [], "one build each passes"
        assert rebuilt_twice(paths["build"], paths["other"]) == [(shared, "shared")], (
            "a shared crate compiled again with new outputs fails"
        )
    print("check-one-build self-test: ok")


def main(argv):
    if argv[1:] == ["--self-test"]:
        self_test()
        return 0
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    twice = rebuilt_twice(argv[1], argv[2])
    if not twice:
        print("one build: the test build reused every registry crate the build compiled")
        return 0
    names = sorted({package_name(package_id) for package_id, _ in twice})
    print(
        f"error: the test build compiled {len(names)} registry crate(s) a second time, with "
        f"other features than `cargo build` gave them: {', '.join(names)}\n"
        "help: a dev-dependency turns on a feature of a crate the binary also uses; find it with\n"
        "      `cargo tree -e features,normal,dev -i <crate>` and ask for the same features in a\n"
        "      normal dependency (the workspace Cargo.toml's `serde_core` entry does this)",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
