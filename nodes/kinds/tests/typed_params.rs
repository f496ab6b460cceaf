//! Every built-in kind declares its parameters once, as a `kind_params!` struct (issue 29, part
//! 2): the schema's list, the values `run` uses and those `derived_key_inputs` sees come from it.
//! No kind reads a parameter by a string name, so renaming one is a compile error where it is
//! used (and a failing `graph check` of every graph naming the old one), never a failure an hour
//! into a run.

use std::path::{Path, PathBuf};

/// Ways of reading or declaring a parameter by its name as a string.
const BY_NAME: [&str; 7] = ["str_param(", "f64_param(", "i64_param(", "ctx.param(", ".param(\"", "params.get(\"", "find_param(\""];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("nodes/kinds/src") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_kind_reads_or_declares_a_parameter_by_a_string_name() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &mut files);
    let mut found = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("source");
        // Test code may build parameter maps by hand.
        let code = text.split("#[cfg(test)]").next().unwrap_or("");
        if f.ends_with("test_support.rs") || f.file_name().is_some_and(|n| n.to_string_lossy().ends_with("_tests.rs")) {
            continue;
        }
        for (i, line) in code.lines().enumerate() {
            let trimmed = line.trim_start();
            if trimmed.starts_with("//") {
                continue;
            }
            if BY_NAME.iter().any(|p| line.contains(p)) {
                found.push(format!("{}:{}: {}", f.strip_prefix(&root).unwrap_or(f).display(), i + 1, trimmed));
            }
        }
    }
    assert!(
        found.is_empty(),
        "parameters read or declared by name (declare them in the kind's `kind_params!` struct):\n{}",
        found.join("\n")
    );
    assert!(files.len() > 20, "the scan found {} source files", files.len());
}
