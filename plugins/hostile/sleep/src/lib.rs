//! A hostile test plugin: sleeps for a day in parse. Sleeping is a blocking call the host runs,
//! out of reach of fuel; under a pure plugin's frozen clock it must end at once.

use n2p_plugin_sdk::property::{Guest, PluginManifest, ParseResult, PropertyDef, export_property};

struct Hostile;

impl Guest for Hostile {
    fn manifest() -> PluginManifest {
        PluginManifest { name: "hostile_sleep".into(), version: "0.1.0".into(), description: "sleeps for a day in parse".into(), http: Vec::new(), secrets: Vec::new() }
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
        std::thread::sleep(std::time::Duration::from_secs(86_400));
        ParseResult::Invalid(format!("woke after {reply}"))
    }
}

export_property!(Hostile);
