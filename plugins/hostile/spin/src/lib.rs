//! A hostile test plugin: loops forever in parse. The host must stop it with a clear error and stay unharmed.

use n2p_plugin_sdk::property::{Guest, PluginManifest, ParseResult, PropertyDef, export_property};

struct Hostile;

impl Guest for Hostile {
    fn manifest() -> PluginManifest {
        PluginManifest { name: "hostile_spin".into(), version: "0.1.0".into(), description: "loops forever in parse".into(), http: Vec::new(), secrets: Vec::new() }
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
        let mut x = reply.len() as u64; loop { x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1)); if x == 42 { break; } } ParseResult::Invalid(x.to_string())
    }
}

export_property!(Hostile);
