//! A hostile test plugin: allocates 1 GiB in parse. The host must stop it with a clear error and stay unharmed.

use n2p_plugin_sdk::property::{Guest, PluginManifest, ParseResult, PropertyDef, export_property};

struct Hostile;

impl Guest for Hostile {
    fn manifest() -> PluginManifest {
        PluginManifest { name: "hostile_hog".into(), version: "0.1.0".into(), description: "allocates 1 GiB in parse".into(), http: Vec::new(), secrets: Vec::new() }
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
        let v = vec![7u8; 1 << 30]; ParseResult::Invalid(format!("{} {}", reply, v[std::hint::black_box(12345)]))
    }
}

export_property!(Hostile);
