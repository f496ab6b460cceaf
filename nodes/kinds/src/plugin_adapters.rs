//! Plugins behind the materials crate's interfaces: a property plugin as a `PropertyDef`, a
//! prompt plugin's transform, a provider plugin as a `Provider`.

use std::time::Duration;

use n2p_engine::NodeError;
use n2p_plugin_host::{Plugin, PluginError};

use crate::plugin::{LoadedPlugin, plugin_error};
use n2p_materials::property::PropertyDef;
use n2p_materials::provider::{Content, Message, Provider, ProviderError, Reply, Request, Usage};

/// A property plugin as a property definition (its prompts rendered by the plugin).
pub fn property_def(p: &Plugin, k_override: usize) -> Result<PropertyDef, NodeError> {
    let d = p.definition().map_err(plugin_error)?;
    let k = if k_override > 0 { k_override } else { d.k as usize };
    let prompt = p.system_prompt(k as u32).map_err(plugin_error)?;
    if n2p_materials::units::declared(&d.unit) == n2p_materials::units::Declared::Opaque
        && let Some(near) = n2p_materials::reply_units::suggestion(&d.unit, "")
    {
        tracing::warn!(
            "plugin {}: its unit `{}` is not in n2p's unit table, so replies must write it as declared; did you mean `{near}`?",
            p.manifest.name,
            d.unit
        );
    }
    Ok(PropertyDef {
        name: d.name,
        unit: d.unit.clone(),
        prompt,
        k,
        temperature: d.temperature as f64,
        integrated: d.integrated,
        // The declared unit converts by dimension (docs/units.md); an opaque one is matched as
        // written.
        units: Vec::new(),
        unit_required: false,
        bare_unit: String::new(),
        // The WIT 0.1.0 definition has neither; a plugin's own grammar may check values.
        examples: Vec::new(),
        limits: None,
    })
}

/// Applies a prompt plugin to the messages a node is about to send.
pub fn transform(p: &Plugin, node_kind: &str, messages: Vec<Message>) -> Result<Vec<Message>, NodeError> {
    let plain: Vec<n2p_plugin_host::Message> = messages
        .iter()
        .map(|m| n2p_plugin_host::Message {
            role: m.role.clone(),
            content: match &m.content {
                Content::Text(t) => t.clone(),
                _ => String::new(),
            },
        })
        .collect();
    if messages.iter().any(|m| !matches!(m.content, Content::Text(_))) {
        return Err(NodeError::failed("prompt plugins see text messages only; this node sends an image"));
    }
    Ok(p.transform(node_kind, &plain).map_err(plugin_error)?.into_iter().map(|m| Message::text(&m.role, m.content)).collect())
}

/// A provider plugin behind n2p's `Provider` interface.
pub struct PluginProvider {
    pub loaded: LoadedPlugin,
    pub base_url: String,
    pub timeout: Duration,
    name: String,
}

impl PluginProvider {
    pub fn new(loaded: LoadedPlugin, base_url: String, timeout: Duration) -> Self {
        let name = format!("plugin:{}@{}", loaded.plugin.manifest.name, loaded.plugin.manifest.version);
        Self { loaded, base_url, timeout, name }
    }
}

impl Provider for PluginProvider {
    fn name(&self) -> &str {
        &self.name
    }

    fn complete(&self, req: &Request) -> Result<Reply, ProviderError> {
        let mut messages = Vec::new();
        for m in &req.messages {
            match &m.content {
                Content::Text(t) => messages.push(n2p_plugin_host::Message { role: m.role.clone(), content: t.clone() }),
                _ => return Err(ProviderError::InvalidInput(format!("{} takes text messages only", self.name))),
            }
        }
        let r = n2p_plugin_host::CompletionRequest {
            base_url: self.base_url.clone(),
            model: req.model.clone(),
            messages,
            temperature: req.temperature.unwrap_or(1.0) as f32,
            max_tokens: req.max_tokens.unwrap_or(0),
            seed: req.seed,
        };
        match self.loaded.plugin.complete(&r, &self.loaded.grants, self.timeout) {
            Ok(c) => Ok(Reply {
                text: c.text,
                usage: Usage { prompt_tokens: c.prompt_tokens as u64, completion_tokens: c.completion_tokens as u64 },
            }),
            Err(PluginError::Provider { message, status, retryable, invalid_input, .. }) => Err(if invalid_input {
                ProviderError::InvalidInput(message)
            } else {
                ProviderError::Provider { status, message, retryable }
            }),
            Err(other) => Err(ProviderError::Internal(other.to_string())),
        }
    }
}
