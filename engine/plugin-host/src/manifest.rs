//! What a plugin says of itself, held to a shape before n2p prints or keys on it: the name an
//! identifier (it becomes a tracing target and a file name), the version semver, the description
//! one line of printable text.

use crate::Manifest;

/// Longest name and description n2p takes.
const MAX_NAME: usize = 64;
const MAX_DESCRIPTION: usize = 500;

/// Whether `name` may name a plugin: a lowercase letter, then lowercase letters, digits, `_` or
/// `-`, at most 64 in all; the error says so.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = name.len() <= MAX_NAME
        && name.chars().next().is_some_and(|c| c.is_ascii_lowercase())
        && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
    if ok {
        return Ok(());
    }
    Err(format!(
        "{} is not an identifier (a lowercase letter, then up to {} lowercase letters, digits, `_` or `-`)",
        quoted(name),
        MAX_NAME - 1
    ))
}

/// Why a manifest is refused, naming the field; `Ok` when every field has its shape.
pub fn validate(m: &Manifest) -> Result<(), String> {
    check_name(&m.name).map_err(|e| format!("its manifest's name {e}"))?;
    semver::Version::parse(&m.version)
        .map_err(|e| format!("its manifest's version {} is not a semantic version such as 0.1.0 ({e})", quoted(&m.version)))?;
    if m.description.chars().count() > MAX_DESCRIPTION || m.description.chars().any(char::is_control) {
        return Err(format!(
            "its manifest's description is not one line of printable text of at most {MAX_DESCRIPTION} characters: {}",
            quoted(&m.description.chars().take(80).collect::<String>())
        ));
    }
    Ok(())
}

/// A foreign string in backquotes, its control characters escaped: safe to print.
pub fn quoted(s: &str) -> String {
    format!("`{}`", printable(s))
}

/// `s` with control characters (a terminal's escape sequences, line breaks) written as escapes.
pub fn printable(s: &str) -> String {
    s.chars().map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(name: &str, version: &str, description: &str) -> Manifest {
        Manifest { name: name.into(), version: version.into(), description: description.into(), http: vec![], secrets: vec![] }
    }

    #[test]
    fn the_shipped_shapes_pass_and_each_bad_field_is_named() {
        for name in ["youngs_modulus", "house_style", "hostile-trap", "p2"] {
            assert_eq!(validate(&manifest(name, "0.1.0", "Young's modulus in GPa")), Ok(()), "{name}");
        }
        assert_eq!(validate(&manifest("x", "1.2.3-beta.1+build.5", "")), Ok(()));
        let e = validate(&manifest("Bad Name", "0.1.0", "")).expect_err("name");
        assert!(e.contains("name `Bad Name` is not an identifier"), "{e}");
        let e = validate(&manifest("evil\u{1b}[2J", "0.1.0", "")).expect_err("escape");
        assert!(e.contains("`evil\\u{1b}[2J`"), "the name is printed escaped: {e}");
        let e = validate(&manifest("ok", "one", "")).expect_err("version");
        assert!(e.contains("version `one` is not a semantic version"), "{e}");
        let e = validate(&manifest("ok", "0.1.0", "line one\nline two")).expect_err("description");
        assert!(e.contains("description is not one line") && e.contains("line one\\nline two"), "{e}");
        assert!(validate(&manifest("ok", "0.1.0", &"x".repeat(501))).is_err());
        assert!(validate(&manifest(&"a".repeat(65), "0.1.0", "")).is_err());
    }
}
