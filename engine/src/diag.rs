//! Renderer-agnostic diagnostics: a message with labelled byte spans into a source file, notes and
//! help. The CLI renders them (like rustc); the engine only builds them.

use std::fmt;
use std::ops::Range;
use std::sync::Arc;

/// A source text that diagnostics point into (a graph file, or a `--set` override).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SourceFile {
    /// The name shown to the user: the path as given, or `--set name=value`.
    pub name: String,
    pub text: Arc<str>,
}

impl SourceFile {
    pub fn new(name: impl Into<String>, text: impl Into<Arc<str>>) -> Self {
        Self { name: name.into(), text: text.into() }
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..floor_char_boundary(&self.text, offset)];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, col)
    }

    /// Byte offset of a 1-based line and column.
    pub fn offset_of(&self, line: usize, col: usize) -> usize {
        let mut offset = 0;
        for (i, l) in self.text.split_inclusive('\n').enumerate() {
            if i + 1 == line {
                let within: usize = l.chars().take(col.saturating_sub(1)).map(char::len_utf8).sum();
                return offset + within;
            }
            offset += l.len();
        }
        self.text.len()
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Severity {
    Error,
    Warning,
}

/// Which source a label points into.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum SourceId {
    /// The graph file itself.
    Graph,
    /// The n-th `--set` override.
    Override(usize),
    /// A graph file the graph uses (`Use(graph: ..)`), by the path it was read from.
    File(Arc<str>),
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Label {
    pub source: SourceId,
    pub span: Range<usize>,
    pub message: String,
    pub primary: bool,
}

/// One problem, with everything a renderer needs and nothing about how it is drawn.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Diagnostic {
    pub severity: Severity,
    /// A stable code such as `E0003`, documented in docs/dsl.md.
    pub code: &'static str,
    pub message: String,
    pub labels: Vec<Label>,
    pub notes: Vec<String>,
    pub help: Option<String>,
}

impl Diagnostic {
    pub fn error(code: &'static str, message: impl Into<String>) -> Self {
        Self { severity: Severity::Error, code, message: message.into(), labels: Vec::new(), notes: Vec::new(), help: None }
    }

    pub fn with_primary(mut self, source: SourceId, span: Range<usize>, message: impl Into<String>) -> Self {
        self.labels.push(Label { source, span, message: message.into(), primary: true });
        self
    }

    pub fn with_secondary(mut self, source: SourceId, span: Range<usize>, message: impl Into<String>) -> Self {
        self.labels.push(Label { source, span, message: message.into(), primary: false });
        self
    }

    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }

    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// Shorthand for a primary label in the graph file.
    pub fn at(self, span: Range<usize>, message: impl Into<String>) -> Self {
        self.with_primary(SourceId::Graph, span, message)
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "error[{}]: {}", self.code, self.message)
    }
}

/// "did you mean" for a misspelt name, if any candidate is close enough.
pub fn did_you_mean<'a>(given: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    candidates
        .into_iter()
        .map(|c| (strsim::jaro_winkler(given, c), c))
        .filter(|(score, _)| *score > 0.8)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_round_trips() {
        let f = SourceFile::new("g.ron", "ab\ncdé\nf");
        assert_eq!(f.line_col(0), (1, 1));
        assert_eq!(f.line_col(3), (2, 1));
        assert_eq!(f.line_col(7), (2, 4));
        assert_eq!(f.offset_of(2, 4), 7);
        assert_eq!(f.offset_of(3, 1), 8);
    }

    #[test]
    fn suggests_close_names_only() {
        assert_eq!(did_you_mean("iteratons", ["iterations", "seed"]), Some("iterations".into()));
        assert_eq!(did_you_mean("zzz", ["iterations", "seed"]), None);
    }
}
