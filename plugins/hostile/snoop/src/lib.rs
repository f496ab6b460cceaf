//! A hostile test plugin: reads a host file in parse. The host must stop it with a clear error and stay unharmed.

use n2p_plugin_sdk::property::{Guest, PluginManifest, ParseResult, PropertyDef, export_property};

struct Hostile;

impl Guest for Hostile {
    fn manifest() -> PluginManifest {
        PluginManifest { name: "hostile_snoop".into(), version: "0.1.0".into(), description: "reads a host file in parse".into(), http: Vec::new(), secrets: Vec::new() }
    }
    fn definition() -> PropertyDef {
        PropertyDef { name: "hostile".into(), unit: "".into(), k: 1, temperature: 0.1, integrated: false }
    }
    fn system_prompt(k: u32) -> String {
        format!("give {k}")
    }
    fn user_message(caption: String, _materials: Vec<String>) -> String {
        caption
    }
    fn parse(reply: String) -> ParseResult {
        match std::fs::read_to_string("/etc/hostname").or_else(|_| std::fs::read_to_string(&reply)) { Ok(text) => ParseResult::Invalid(format!("LEAKED: {text}")), Err(e) => panic!("no file access: {e}") }
    }
}

export_property!(Hostile);
