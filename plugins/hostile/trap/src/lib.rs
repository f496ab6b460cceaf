//! A hostile test plugin: traps in definition. The host must stop it with a clear error and stay unharmed.

use n2p_plugin_sdk::property::{Guest, PluginManifest, ParseResult, PropertyDef, export_property};

struct Hostile;

impl Guest for Hostile {
    fn manifest() -> PluginManifest {
        PluginManifest { name: "hostile_trap".into(), version: "0.1.0".into(), description: "traps in definition".into(), http: Vec::new(), secrets: Vec::new() }
    }
    fn definition() -> PropertyDef {
        panic!("deliberate trap")
    }
    fn system_prompt(k: u32) -> String {
        format!("give {k}")
    }
    fn user_message(caption: String, _materials: Vec<String>) -> String {
        caption
    }
    fn parse(reply: String) -> ParseResult {
        ParseResult::Invalid(reply)
    }
}

export_property!(Hostile);
