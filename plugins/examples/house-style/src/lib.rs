//! A prompt plugin: appends a house style to the system message of every LLM call (plain decimal
//! numbers, no thousands separators, no prose), which makes small models easier to parse.

use n2p_plugin_sdk::prompt::{Guest, Level, PluginManifest, Message, export_prompt, log};

struct HouseStyle;

const STYLE: &str = "Write numbers as plain decimals (650, not 650.0e0 or 6,50); never use thousands separators; write nothing but the list.";

impl Guest for HouseStyle {
    fn manifest() -> PluginManifest {
        PluginManifest {
            name: "house_style".into(),
            version: "0.1.0".into(),
            description: "Asks for plain decimal numbers and no prose".into(),
            http: Vec::new(),
            secrets: Vec::new(),
        }
    }

    fn transform(node_kind: String, mut messages: Vec<Message>) -> Vec<Message> {
        match messages.iter_mut().find(|m| m.role == "system") {
            Some(m) => {
                m.content.push_str("\n\n");
                m.content.push_str(STYLE);
            }
            None => messages.insert(0, Message { role: "system".into(), content: STYLE.into() }),
        }
        log(Level::Debug, &format!("styled the prompt of {node_kind}"));
        messages
    }
}

export_prompt!(HouseStyle);
