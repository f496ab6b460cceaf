//! The graph language: RON files decoded into a spanned AST. This layer knows nothing of node
//! kinds, caching or scheduling; `graph` gives the AST meaning against a registry.

pub mod ast;
pub mod spanned;

pub use ast::{
    ForEachDecl, GraphArgDecl, GraphFile, GraphParamDecl, GraphRef, InputDecl, NodeDecl, OutputDecl, Over, ParamsFile, UseDecl, decode,
    decode_params,
};
pub use spanned::{RonValue, Span, Spanned, SyntaxError};

use crate::diag::{Diagnostic, SourceFile};

/// Parses a graph file: RON syntax (checked by `ron`, so what it accepts is real RON), then the
/// graph's structure. Returns every structural error, not just the first.
pub fn parse_graph(file: &SourceFile) -> Result<GraphFile, Vec<Diagnostic>> {
    decode(&parse_value(file)?)
}

/// Parses a file of shared parameter declarations (`Params(params: { .. })`).
pub fn parse_params(file: &SourceFile) -> Result<ParamsFile, Vec<Diagnostic>> {
    decode_params(&parse_value(file)?)
}

fn parse_value(file: &SourceFile) -> Result<Spanned<RonValue>, Vec<Diagnostic>> {
    if let Err(e) = ron::from_str::<ron::Value>(&file.text) {
        let start = file.offset_of(e.span.start.line, e.span.start.col);
        let end = file.offset_of(e.span.end.line, e.span.end.col).max(start + 1).min(file.text.len().max(start));
        return Err(vec![
            Diagnostic::error("E0001", format!("RON syntax error: {}", e.code))
                .at(start..end.max(start), "here")
                .with_help("graph files are RON; see docs/dsl.md for the grammar and examples"),
        ]);
    }
    spanned::parse(&file.text).map_err(|e| vec![Diagnostic::error("E0001", format!("RON syntax error: {}", e.message)).at(e.span, "here")])
}
