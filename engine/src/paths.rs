//! Where a path parameter's value came from, and the rule that made it absolute: a path typed
//! on the command line (`--set`) is relative to the working directory, as every command-line
//! tool's is; a path written in a graph file is relative to that file's folder; an absolute path
//! is taken as it is. The working directory is a planner input; paths never enter keys.

use std::path::{Path, PathBuf};

use crate::value::{ParamType, Value};

/// The folders relative paths are resolved against: the graph file's (paths written in it) and
/// the working directory (paths given with `--set`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct PathDirs {
    pub graph: PathBuf,
    pub cwd: PathBuf,
}

/// How a path parameter was made absolute.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathRule {
    /// Given with `--set`: against the current directory.
    CurrentDir,
    /// Written in the graph file: against its folder.
    GraphDir,
    /// Absolute as written.
    Absolute,
    /// Built by `Fmt` from other parameters.
    Template,
}

/// A path parameter's text as given and the rule that resolved it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PathOrigin {
    pub raw: String,
    pub rule: PathRule,
}

impl PathOrigin {
    pub fn new(raw: &str, relative_rule: PathRule) -> Self {
        let rule = if Path::new(raw).is_absolute() { PathRule::Absolute } else { relative_rule };
        Self { raw: raw.to_string(), rule }
    }

    /// In words, for a path that does not exist: "`data/mug` from --set, resolved against the
    /// current directory: /w/data/mug does not exist".
    pub fn explain_missing(&self, resolved: &str) -> String {
        let how = match self.rule {
            PathRule::CurrentDir => format!("`{}` from --set, resolved against the current directory", self.raw),
            PathRule::GraphDir => format!("`{}` written in the graph, resolved against the graph file's folder", self.raw),
            PathRule::Absolute => format!("`{}`, an absolute path", self.raw),
            PathRule::Template => format!("`{}`, built by `Fmt` from the graph's parameters", self.raw),
        };
        format!("{how}: {resolved} does not exist")
    }
}

/// Each of a node's path parameters (`origins`, resolved in `params`) that does not exist, explained by its rule; with a failure
/// `message`, only those it names (an output folder not made yet is no cause of a failure).
pub fn missing_paths(
    origins: &std::collections::BTreeMap<String, PathOrigin>,
    params: &std::collections::BTreeMap<String, Value>,
    message: Option<&str>,
) -> Vec<String> {
    origins
        .iter()
        .filter_map(|(name, origin)| {
            let Some(Value::Str(resolved)) = params.get(name) else { return None };
            let named = !resolved.is_empty() && message.is_none_or(|m| m.contains(resolved.trim_end_matches('/')));
            (named && !Path::new(resolved).exists()).then(|| format!("{name} = {}", origin.explain_missing(resolved)))
        })
        .collect()
}

/// `v` with every path made absolute against `dir` (lists of paths item by item).
pub fn resolve_path(v: Value, ty: &ParamType, dir: &Path) -> Value {
    match (ty, v) {
        (ParamType::Path, Value::Str(s)) => Value::Str(dir.join(s).to_string_lossy().into_owned()),
        (ParamType::List { item }, Value::List(items)) => Value::List(items.into_iter().map(|v| resolve_path(v, item, dir)).collect()),
        (_, v) => v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_resolve_against_the_folder_their_rule_names() {
        let base = Path::new("/g");
        let p = |s: &str| resolve_path(Value::Str(s.into()), &ParamType::Path, base);
        assert_eq!(p("data/x"), Value::Str("/g/data/x".into()));
        assert_eq!(p("/abs"), Value::Str("/abs".into()));
        assert_eq!(p(""), Value::Str("/g/".into()), "written in a graph, an empty path is the graph's folder");
        assert_eq!(PathOrigin::new("/abs", PathRule::CurrentDir).rule, PathRule::Absolute);
        let o = PathOrigin::new("data/mug", PathRule::CurrentDir);
        assert_eq!(
            o.explain_missing("/w/data/mug"),
            "`data/mug` from --set, resolved against the current directory: /w/data/mug does not exist"
        );
    }
}
