//! The plugin SDK and its WIT package travel inside the binary and are written out on demand to
//! `<data dir>/n2p/sdk/<version>/` as a standalone crate (its own manifest, the WIT package
//! inside it), so `n2p plugin new` works in any folder, not only in a checkout of n2p.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The SDK crate's version; its folder under the data directory.
pub(crate) const SDK_VERSION: &str = "0.1.0";
/// The guest bindings generator the SDK is built with (the plugins workspace pins the same; a
/// test checks it).
pub(crate) const WIT_BINDGEN: &str = "=0.64.0";
/// The WIT package's folder name; the SDK's sources name it.
const WIT_FOLDER: &str = "n2p-plugin-0.1.0";
const SDK_LIB: &str = include_str!("../../plugins/sdk/src/lib.rs");
const WIT: &str = include_str!("../../plugins/wit/n2p-plugin-0.1.0/plugin.wit");
/// The unit table, which the SDK compiles in from the host's source (`#[path]` in its lib.rs):
/// its root and its modules, written out as `src/units/`.
const UNITS: [(&str, &str); 4] = [
    ("src/units/mod.rs", include_str!("../../nodes/units/src/lib.rs")),
    ("src/units/dimension.rs", include_str!("../../nodes/units/src/dimension.rs")),
    ("src/units/parse.rs", include_str!("../../nodes/units/src/parse.rs")),
    ("src/units/table.rs", include_str!("../../nodes/units/src/table.rs")),
];
const UNITS_PATH: &str = "\"../../../nodes/units/src/lib.rs\"";

/// Where this binary's SDK lives: `$XDG_DATA_HOME/n2p/sdk/<version>` (or the platform's data
/// directory).
pub(crate) fn sdk_dir() -> Option<PathBuf> {
    dirs::data_dir().map(|d| d.join("n2p").join("sdk").join(SDK_VERSION))
}

/// The files of the standalone SDK crate, by path inside its folder.
fn files() -> Vec<(&'static str, String)> {
    // In the plugins workspace the WIT package sits beside the crate; here it is inside it.
    let lib =
        SDK_LIB.replace(&format!("\"../wit/{WIT_FOLDER}\""), &format!("\"wit/{WIT_FOLDER}\"")).replace(UNITS_PATH, "\"units/mod.rs\"");
    let manifest = format!(
        "# Written by n2p {n2p}: the plugin SDK for n2p's plugin interface {wit}.\n\
         [package]\nname = \"n2p-plugin-sdk\"\nversion = \"{SDK_VERSION}\"\nedition = \"2024\"\nlicense = \"Apache-2.0\"\n\
         description = \"Write n2p plugins (properties, prompts, LLM providers) in a few lines\"\n\n\
         [dependencies]\nwit-bindgen = \"{WIT_BINDGEN}\"\n\n\
         # One world per plugin: enable the one you implement (each brings its component type).\n\
         [features]\nproperty = []\nprompt = []\nprovider = []\n",
        n2p = env!("CARGO_PKG_VERSION"),
        wit = n2p_plugin_host::WIT_PACKAGE,
    );
    let mut files = vec![("Cargo.toml", manifest), ("src/lib.rs", lib), ("wit/n2p-plugin-0.1.0/plugin.wit", WIT.to_string())];
    files.extend(UNITS.iter().map(|(rel, text)| (*rel, text.to_string())));
    files
}

/// The SDK folder, written (or rewritten, when a file differs from this binary's) first.
/// Written into a fresh folder and renamed into place, so a crate never sees half an SDK.
pub(crate) fn ensure() -> Result<PathBuf> {
    let dir = sdk_dir().context("no user data directory for the plugin SDK (set XDG_DATA_HOME or HOME), or give --sdk")?;
    let files = files();
    if files.iter().all(|(rel, text)| std::fs::read_to_string(dir.join(rel)).is_ok_and(|t| t == *text)) {
        return Ok(dir);
    }
    let parent = dir.parent().context("the SDK folder has a parent")?;
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let tmp = parent.join(format!(".{SDK_VERSION}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    for (rel, text) in &files {
        write(&tmp.join(rel), text)?;
    }
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("replacing {}", dir.display()))?;
    }
    std::fs::rename(&tmp, &dir).with_context(|| format!("writing {}", dir.display()))?;
    Ok(dir)
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_sdk_names_its_wit_inside_itself_and_pins_the_workspaces_bindgen() {
        let lib = &files()[1].1;
        assert!(!lib.contains("../"), "the SDK still points outside itself");
        assert!(lib.contains("#[path = \"units/mod.rs\"]") && SDK_LIB.contains(UNITS_PATH), "the unit table is not where the SDK looks");
        // Every module the unit table declares travels with it.
        for line in UNITS[0].1.lines() {
            if let Some(name) = line.strip_prefix("mod ").and_then(|l| l.strip_suffix(';')) {
                let rel = format!("src/units/{name}.rs");
                assert!(UNITS.iter().any(|(r, _)| *r == rel), "the SDK lacks {rel}, a module of nodes/units/src/lib.rs");
            }
        }
        assert_eq!(lib.matches(&format!("\"wit/{WIT_FOLDER}\"")).count(), SDK_LIB.matches("../wit/").count());
        assert!(
            WIT.contains(&format!("package {};", n2p_plugin_host::WIT_PACKAGE)),
            "the embedded WIT is not {}",
            n2p_plugin_host::WIT_PACKAGE
        );
        let workspace = include_str!("../../plugins/Cargo.toml");
        assert!(workspace.contains(&format!("wit-bindgen = \"{WIT_BINDGEN}\"")), "plugins/Cargo.toml pins another wit-bindgen");
        let sdk = include_str!("../../plugins/sdk/Cargo.toml");
        assert!(sdk.contains("property = []") && sdk.contains("prompt = []") && sdk.contains("provider = []"));
    }
}
