//! Structured random testing of the graph reader: arbitrary text, and the shipped graphs with
//! random bytes deleted, inserted or replaced, must give a graph or diagnostics, never a panic,
//! and every diagnostic's spans must lie inside the text. `PROPTEST_CASES` scales the run (CI
//! uses the default below; the closing note of issue 15 reports a long run).

use std::path::PathBuf;

use n2p_engine::diag::SourceFile;
use n2p_engine::dsl::parse_graph;
use proptest::prelude::*;

/// The shipped graphs' text, read once.
fn shipped() -> &'static [String] {
    static GRAPHS: std::sync::LazyLock<Vec<String>> = std::sync::LazyLock::new(read_shipped);
    &GRAPHS
}

fn read_shipped() -> Vec<String> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs");
    let mut out: Vec<String> = std::fs::read_dir(&dir)
        .expect("graphs/")
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "ron"))
        .map(|e| std::fs::read_to_string(e.path()).expect("read"))
        .collect();
    out.sort();
    out
}

fn check(text: &str) -> Result<(), TestCaseError> {
    let file = SourceFile::new("fuzz.ron", text);
    if let Err(diags) = parse_graph(&file) {
        prop_assert!(!diags.is_empty(), "an error with no diagnostic");
        for d in &diags {
            for l in &d.labels {
                prop_assert!(l.span.end <= text.len() && l.span.start <= l.span.end, "span {:?} outside {} bytes", l.span, text.len());
            }
        }
    }
    Ok(())
}

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, String),
    Replace(usize, char),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let one = prop_oneof![
        (any::<usize>(), 1usize..40).prop_map(|(at, n)| Edit::Delete(at, n)),
        (any::<usize>(), "[(){}\\[\\]:,\"'#0-9a-z.\\-eE+ \\n\\\\]{1,8}").prop_map(|(at, s)| Edit::Insert(at, s)),
        (any::<usize>(), any::<char>()).prop_map(|(at, c)| Edit::Replace(at, c)),
    ];
    prop::collection::vec(one, 1..6)
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for e in edits {
        let n = chars.len().max(1);
        match e {
            Edit::Delete(at, len) => {
                let start = at % n;
                let end = (start + len).min(chars.len());
                chars.drain(start.min(end)..end);
            }
            Edit::Insert(at, s) => {
                let at = at % (chars.len() + 1);
                chars.splice(at..at, s.chars());
            }
            Edit::Replace(at, c) => {
                if !chars.is_empty() {
                    let at = at % chars.len();
                    chars[at] = *c;
                }
            }
        }
    }
    chars.into_iter().collect()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(512),
        ..ProptestConfig::default()
    })]

    #[test]
    fn arbitrary_text_gives_diagnostics_not_panics(s in "\\PC{0,400}") {
        check(&s)?;
    }

    #[test]
    fn mutated_shipped_graphs_give_diagnostics_not_panics(which in any::<prop::sample::Index>(), e in edits()) {
        let graphs = shipped();
        let text = apply(&graphs[which.index(graphs.len())], &e);
        check(&text)?;
    }
}
