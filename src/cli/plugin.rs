//! `n2p plugin list|check|install|new|build|try`: sandboxed plugins. `new` writes the files under
//! `templates/`, each the literal text a user gets but for its `{{placeholder}}`s, against the
//! SDK this binary carries (`sdk.rs`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::exit;
use crate::output;

#[derive(clap::Subcommand)]
pub(crate) enum PluginCommand {
    /// The plugins in ./plugins, target/n2p-assets/plugins, $N2P_PLUGIN_PATH and the user data directory.
    List,
    /// Load a component, check it against the n2p:plugin@0.1.0 worlds, print its manifest.
    Check { file: PathBuf },
    /// Check a component and copy it into the user data directory's n2p/plugins as
    /// `<manifest name>.wasm`, so graphs can name it (`Node(kind: "plugin", params: { "name": .. })`).
    Install {
        file: PathBuf,
        /// Replace an installed plugin of the same name.
        #[arg(long)]
        force: bool,
    },
    /// Scaffold a plugin crate (in any folder: the SDK comes with n2p).
    New {
        name: String,
        #[arg(long, value_parser = ["property", "prompt", "provider"])]
        kind: String,
        /// Another SDK crate (a path), instead of the one this n2p writes to its data directory.
        #[arg(long)]
        sdk: Option<PathBuf>,
    },
    /// Build a plugin crate for wasm32-wasip2 and check the component.
    Build {
        #[arg(default_value = ".")]
        dir: PathBuf,
    },
    /// Run a plugin's part without a graph: a property's messages and reply parsing, a prompt
    /// plugin's transform, a provider's completion against --base-url.
    Try(super::plugin_try::TryArgs),
}

const CARGO_TOML: &str = include_str!("templates/Cargo.toml.txt");
const PROPERTY_RS: &str = include_str!("templates/property.rs.txt");
const PROMPT_RS: &str = include_str!("templates/prompt.rs.txt");
const PROVIDER_RS: &str = include_str!("templates/provider.rs.txt");
const PROPERTY_TESTS: &str = include_str!("templates/property_tests.rs.txt");
const PROMPT_TESTS: &str = include_str!("templates/prompt_tests.rs.txt");
const PROVIDER_TESTS: &str = include_str!("templates/provider_tests.rs.txt");

fn describe_plugin(path: &Path) -> std::result::Result<String, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let p = n2p_kinds::plugin::load_component(&bytes, &path.display().to_string()).map_err(|e| e.to_string())?;
    for warning in super::plugin_try::placeholders_left(&p) {
        output::eprint_line(&format!("warning: {}: {warning}", path.display()));
    }
    let m = &p.manifest;
    let caps = |v: &[String]| if v.is_empty() { "none".to_string() } else { v.join(", ") };
    // A property's unit, read as the grammar will read its replies.
    let unit = match p.kind {
        n2p_plugin_host::PluginKind::Property => match p.definition() {
            Ok(d) => format!("\n  unit {}", n2p_materials::reply_units::describe_declared(&d.unit)),
            Err(e) => return Err(e.to_string()),
        },
        _ => String::new(),
    };
    Ok(format!(
        "{} {} ({} plugin, world {}-plugin of {})\n  {}\n  digest {}\n  http: {}\n  secrets: {}{unit}",
        m.name,
        m.version,
        p.kind.as_str(),
        p.kind.as_str(),
        n2p_plugin_host::WIT_PACKAGE,
        m.description,
        p.digest,
        caps(&m.http),
        caps(&m.secrets)
    ))
}

pub(crate) fn plugin_command(cmd: PluginCommand) -> Result<u8> {
    match cmd {
        PluginCommand::List => {
            let by_name = n2p_kinds::plugin::installed_dirs();
            let mut dirs = vec![PathBuf::from("plugins"), PathBuf::from("target/n2p-assets/plugins")];
            dirs.extend(by_name.iter().cloned());
            // One listing per directory, however it was spelled.
            let mut seen = std::collections::BTreeSet::new();
            dirs.retain(|d| seen.insert(d.canonicalize().unwrap_or_else(|_| d.clone())));
            let mut found = 0;
            for d in dirs {
                let Ok(entries) = std::fs::read_dir(&d) else { continue };
                let mut files: Vec<PathBuf> =
                    entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "wasm")).collect();
                files.sort();
                for f in files {
                    found += 1;
                    match describe_plugin(&f) {
                        Ok(text) => println!("{}: {}", f.display(), text.lines().next().unwrap_or("")),
                        Err(e) => println!("{}: BROKEN: {e}", f.display()),
                    }
                }
            }
            if found == 0 {
                println!(
                    "no plugins found (looked in ./plugins, target/n2p-assets/plugins, $N2P_PLUGIN_PATH and the user data directory's n2p/plugins)"
                );
            }
            let shown: Vec<String> = by_name.iter().map(|d| d.display().to_string()).collect();
            println!("graphs find plugins by name (`\"name\": ..` on a `plugin` node) in: {}", shown.join(", "));
            Ok(exit::OK)
        }
        PluginCommand::Install { file, force } => {
            let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let plugin = match n2p_kinds::plugin::load_component(&bytes, &file.display().to_string()) {
                Ok(p) => p,
                Err(e) => {
                    output::eprint_line(&format!("error: {e}"));
                    return Ok(exit::ERROR);
                }
            };
            let left = super::plugin_try::placeholders_left(&plugin);
            if !left.is_empty() {
                output::eprint_line(&format!("error: {} is not ready to install: {}", file.display(), left.join("; ")));
                return Ok(exit::ERROR);
            }
            let Some(dir) = n2p_kinds::plugin::install_dir() else {
                output::eprint_line("error: no user data directory (set XDG_DATA_HOME or HOME)");
                return Ok(exit::ERROR);
            };
            // The name comes from the plugin itself: only a plain identifier becomes a file name.
            let name = n2p_kinds::plugin::normalise_name(&plugin.manifest.name);
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_') {
                output::eprint_line(&format!(
                    "error: plugin {} names itself `{}`; an installed plugin's name must be letters, digits, `-` and `_`",
                    file.display(),
                    plugin.manifest.name
                ));
                return Ok(exit::ERROR);
            }
            let to = dir.join(format!("{name}.wasm"));
            if to.exists() && !force {
                output::eprint_line(&format!("error: {} is installed already; --force replaces it", to.display()));
                return Ok(exit::ERROR);
            }
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            // Copy then rename, so a graph never loads a half-written component.
            let tmp = dir.join(format!(".{name}.wasm.partial"));
            std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, &to).with_context(|| format!("installing {}", to.display()))?;
            println!(
                "installed `{}` {} ({} plugin) as {}; a graph names it with `\"name\": \"{name}\"` on a `plugin` node",
                plugin.manifest.name,
                plugin.manifest.version,
                plugin.kind.as_str(),
                to.display()
            );
            Ok(exit::OK)
        }
        PluginCommand::Check { file } => match describe_plugin(&file) {
            Ok(text) => {
                println!("ok: {text}");
                Ok(exit::OK)
            }
            Err(e) => {
                output::eprint_line(&format!("error: {e}"));
                Ok(exit::ERROR)
            }
        },
        PluginCommand::New { name, kind, sdk } => {
            // The name becomes the manifest's, which load holds to an identifier.
            n2p_plugin_host::manifest::check_name(&name).map_err(|e| anyhow::anyhow!("the plugin name {e}"))?;
            let dir = PathBuf::from(&name);
            if dir.exists() {
                bail!("{} exists already", dir.display());
            }
            let crate_name = name.replace('_', "-");
            let ident = name.replace('-', "_");
            let sdk_path = match sdk {
                Some(p) => pathdiff(&p, &dir),
                None => super::sdk::ensure()?,
            };
            std::fs::create_dir_all(dir.join("src"))?;
            std::fs::write(dir.join("Cargo.toml"), cargo_toml(&crate_name, &sdk_path.display().to_string(), &kind))?;
            std::fs::write(dir.join("src/lib.rs"), plugin_template(&kind, &ident))?;
            std::fs::write(dir.join("src/tests.rs"), fill(tests_template(&kind), &[("name", &ident)]))?;
            println!(
                "wrote {}/ ({kind} plugin for {}, SDK {}); fill in its placeholders, test it natively with `cargo test`, build it with \
                 `n2p plugin build {}`, try it with `n2p plugin try`",
                dir.display(),
                n2p_plugin_host::WIT_PACKAGE,
                sdk_path.display(),
                dir.display()
            );
            Ok(exit::OK)
        }
        PluginCommand::Try(args) => super::plugin_try::plugin_try(args),
        PluginCommand::Build { dir } => {
            if let Some(missing) = missing_wasm_target(&dir) {
                output::eprint_line(&format!("error: {missing}"));
                return Ok(exit::ERROR);
            }
            // Cargo names the components it built (wherever CARGO_TARGET_DIR puts them) on
            // stdout; its diagnostics go to our stderr as cargo renders them.
            let colour = if std::io::IsTerminal::is_terminal(&std::io::stderr()) { "always" } else { "never" };
            let run = std::process::Command::new("cargo")
                .args(["build", "--release", "--target", "wasm32-wasip2", "--message-format=json-render-diagnostics"])
                .arg(format!("--color={colour}"))
                .current_dir(&dir)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::inherit())
                .output()
                .context("running cargo (is a Rust toolchain installed? https://rustup.rs)")?;
            if !run.status.success() {
                output::eprint_line("error: the plugin did not build (cargo's errors are above)");
                return Ok(exit::ERROR);
            }
            let components: Vec<PathBuf> = String::from_utf8_lossy(&run.stdout)
                .lines()
                .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .filter(|m| m["reason"] == "compiler-artifact")
                .flat_map(|m| m["filenames"].as_array().cloned().unwrap_or_default())
                .filter_map(|f| f.as_str().map(PathBuf::from))
                .filter(|p| p.extension().is_some_and(|x| x == "wasm"))
                .collect();
            if components.is_empty() {
                output::eprint_line(&format!("error: cargo built no component in {} (is its crate-type cdylib?)", dir.display()));
                return Ok(exit::ERROR);
            }
            for p in components {
                match describe_plugin(&p) {
                    Ok(text) => println!("built {}: {}", p.display(), text.lines().next().unwrap_or("")),
                    Err(e) => {
                        output::eprint_line(&format!("error: {e}"));
                        return Ok(exit::ERROR);
                    }
                }
            }
            Ok(exit::OK)
        }
    }
}

/// Why `cargo build --target wasm32-wasip2` cannot work in `dir`, when the toolchain there lacks
/// the target's standard library.
fn missing_wasm_target(dir: &Path) -> Option<String> {
    let out = std::process::Command::new("rustc").args(["--print", "target-libdir", "--target", "wasm32-wasip2"]).current_dir(dir).output();
    match out {
        Ok(o) if o.status.success() => {
            let libdir = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
            (!libdir.is_dir()).then(|| {
                "the Rust target wasm32-wasip2 is not installed (plugins are built for it): run `rustup target add wasm32-wasip2`"
                    .to_string()
            })
        }
        Ok(o) => Some(format!(
            "rustc does not know the target wasm32-wasip2 ({}): plugins need Rust 1.82 or later with `rustup target add wasm32-wasip2`",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => {
            Some(format!("cannot run rustc ({e}): install a Rust toolchain (https://rustup.rs), then `rustup target add wasm32-wasip2`"))
        }
    }
}

/// `to` relative to `from` when both are relative paths (the scaffold's SDK dependency).
fn pathdiff(to: &Path, from: &Path) -> PathBuf {
    if to.is_absolute() {
        return to.to_path_buf();
    }
    let up = from.components().count();
    let mut p = PathBuf::new();
    for _ in 0..up {
        p.push("..");
    }
    p.join(to)
}

/// The scaffold's Cargo.toml: the crate, the SDK at `sdk` with the feature of `kind`.
fn cargo_toml(crate_name: &str, sdk: &str, kind: &str) -> String {
    fill(CARGO_TOML, &[("crate_name", crate_name), ("wit", n2p_plugin_host::WIT_PACKAGE), ("sdk", sdk), ("kind", kind)])
}

/// The scaffold's native tests (`cargo test` on the host: the plugin's logic without wasm).
fn tests_template(kind: &str) -> &'static str {
    match kind {
        "property" => PROPERTY_TESTS,
        "prompt" => PROMPT_TESTS,
        _ => PROVIDER_TESTS,
    }
}

/// The scaffold's src/lib.rs for a plugin `kind` named `name` (an identifier).
fn plugin_template(kind: &str, name: &str) -> String {
    let template = match kind {
        "property" => PROPERTY_RS,
        "prompt" => PROMPT_RS,
        _ => PROVIDER_RS,
    };
    fill(template, &[("name", name)])
}

/// Replaces each `{{key}}` of `vars` in `template`. One pass, so a value is never filled in
/// turn; any other `{{..}}` (the SDK's `{{secret:NAME}}` in the provider) stays as written.
fn fill(template: &str, vars: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len());
    let mut rest = template;
    while let Some(i) = rest.find("{{") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 2..];
        let value = after.find("}}").and_then(|j| vars.iter().find(|(key, _)| *key == &after[..j]).map(|&(_, v)| (j, v)));
        match value {
            Some((j, v)) => {
                out.push_str(v);
                rest = &after[j + 2..];
            }
            None => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `{{word}}`s left in `text`: placeholders, unlike the SDK's `{{secret:NAME}}`.
    fn placeholders(text: &str) -> Vec<String> {
        text.match_indices("{{")
            .filter_map(|(i, _)| {
                let after = &text[i + 2..];
                let key = &after[..after.find("}}")?];
                (!key.is_empty() && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')).then(|| key.to_string())
            })
            .collect()
    }

    #[test]
    fn every_template_is_filled_completely() {
        for kind in ["property", "prompt", "provider"] {
            let text = plugin_template(kind, "my_plugin");
            assert_eq!(placeholders(&text), Vec::<String>::new(), "{kind}");
            assert!(text.contains("my_plugin"), "{kind}");
            let toml = cargo_toml("my-plugin", "../plugins/sdk", kind);
            assert_eq!(placeholders(&toml), Vec::<String>::new(), "{kind}");
        }
        // The placeholders are really there before filling.
        for template in [PROPERTY_RS, PROMPT_RS, PROVIDER_RS] {
            assert_eq!(placeholders(template).first().map(String::as_str), Some("name"));
        }
        assert_eq!(placeholders(CARGO_TOML), ["wit", "crate_name", "sdk", "kind"]);
        for kind in ["property", "prompt", "provider"] {
            assert_eq!(placeholders(&fill(tests_template(kind), &[("name", "p")])), Vec::<String>::new(), "{kind} tests");
        }
    }

    #[test]
    fn fill_leaves_values_and_unknown_braces_alone() {
        assert_eq!(fill("{{a}} {{b}} {{secret:K}} {x}", &[("a", "{{b}}"), ("b", "2")]), "{{b}} 2 {{secret:K}} {x}");
        assert!(plugin_template("provider", "p").contains("\"Bearer {{secret:EXAMPLE_API_KEY}}\""));
    }

    #[test]
    fn cargo_toml_is_as_documented() {
        let expected = concat!(
            "# A plugin for n2p's plugin interface n2p:plugin@0.1.0: `n2p plugin check` refuses a component built for\n",
            "# another version.\n",
            "[package]\nname = \"my-plugin\"\nversion = \"0.1.0\"\nedition = \"2024\"\n\n[lib]\ncrate-type = [\"cdylib\"]\n\n",
            "[dependencies]\nn2p-plugin-sdk = { path = \"../plugins/sdk\", features = [\"prompt\"] }\n\n",
            "[profile.release]\nopt-level = \"s\"\nlto = true\nstrip = true\npanic = \"abort\"\n\n[workspace]\n"
        );
        assert_eq!(cargo_toml("my-plugin", "../plugins/sdk", "prompt"), expected);
    }
}
