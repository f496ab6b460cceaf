//! `caption`, `propose_materials` and `propose_thickness`: the language stages.

use std::time::Duration;

use n2p_engine::registry::{NodeContext, Outputs};
use n2p_engine::{ArtifactType, Determinism, NodeError, NodeKind, NodeSchema, ParamType, Resource, Value};

use crate::materials::grammar::{Entry, parse_reply};
use crate::materials::property::{self, PropertyDef};
use crate::materials::provider::{
    Content, Message, Offline, OpenAi, OpenAiConfig, Provider, ProviderError, Request, proposal_messages, thickness_messages,
};
use crate::materials::{Caption, MaterialDict};
use crate::plugin_nodes::{LoadedPlugin, PLUGIN, PluginProvider};
use crate::scene::Scene;
use n2p_plugin_host::{Parsed, Plugin, PluginKind};

/// The BLIP-2 prompt of the reference, used for vision-language captions.
pub const CAPTION_PROMPT: &str = "Question: Give a detailed description of the object. Answer:";

fn s(v: &str) -> Option<Value> {
    Some(Value::Str(v.into()))
}

/// Parameters every LLM-calling kind shares.
fn with_provider_params(schema: NodeSchema, default_model: &str) -> NodeSchema {
    schema
        .param(
            "provider",
            ParamType::Choice { options: vec!["offline".into(), "openai".into(), "plugin".into()] },
            s("offline"),
            "`offline`: the built-in materials knowledge base (no LLM); `openai`: any OpenAI-compatible chat-completions server; `plugin`: the provider plugin wired to `provider_plugin`",
        )
        .param("base_url", ParamType::Str, s("https://api.openai.com/v1"), "the server's API root (openai provider)")
        .param("model", ParamType::Str, s(default_model), "model name (openai provider)")
        .param(
            "api_key_env",
            ParamType::Str,
            s("OPENAI_API_KEY"),
            "environment variable holding the API key; the key itself never enters a graph, key or log",
        )
        .param("timeout_s", ParamType::Float { min: Some(0.1), max: None }, Some(Value::Float(60.0)), "per-request timeout")
        .param(
            "http_retries",
            ParamType::int_at_least(0),
            Some(Value::Int(4)),
            "retries on 429, 5xx and network errors (honouring Retry-After)",
        )
        .param("backoff_s", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(1.0)), "first retry delay, doubling")
        .param("concurrency", ParamType::int_at_least(1), Some(Value::Int(4)), "requests in flight at once in this process")
        .optional_input("provider_plugin", PLUGIN, "an LLM provider plugin, for provider=plugin")
        .optional_input("prompt_plugin", PLUGIN, "a prompt plugin that rewrites the messages before they are sent")
        .determinism(Determinism::Recorded)
        .resource(Resource::Network)
}

fn provider(ctx: &NodeContext<'_>) -> Result<Box<dyn Provider>, NodeError> {
    Ok(match ctx.str_param("provider")? {
        "plugin" => {
            let loaded = required_plugin(ctx, "provider_plugin", PluginKind::Provider, "provider=plugin")?;
            Box::new(PluginProvider::new(
                loaded,
                ctx.str_param("base_url")?.to_string(),
                Duration::from_secs_f64(ctx.f64_param("timeout_s")?),
            ))
        }
        "openai" => Box::new(OpenAi::new(OpenAiConfig {
            base_url: ctx.str_param("base_url")?.to_string(),
            api_key_env: ctx.str_param("api_key_env")?.to_string(),
            timeout: Duration::from_secs_f64(ctx.f64_param("timeout_s")?),
            max_retries: ctx.i64_param("http_retries")? as u32,
            backoff: Duration::from_secs_f64(ctx.f64_param("backoff_s")?),
            concurrency: ctx.i64_param("concurrency")? as usize,
        })),
        _ => Box::new(Offline),
    })
}

/// The plugin wired to `port`, which `why` (a parameter setting) needs.
fn required_plugin(ctx: &NodeContext<'_>, port: &str, kind: PluginKind, why: &str) -> Result<LoadedPlugin, NodeError> {
    let a = ctx.inputs_of(port).first().ok_or_else(|| {
        NodeError::failed_with_help(format!("{why} but no `{port}` is wired"), format!("wire a `plugin` node's output to `{port}`"))
    })?;
    crate::plugin_nodes::from_artifact(a, kind)
}

/// Runs the wired prompt plugin, if any, over the messages `kind` is about to send.
fn styled(ctx: &NodeContext<'_>, kind: &str, messages: Vec<Message>) -> Result<Vec<Message>, NodeError> {
    match ctx.inputs_of("prompt_plugin").first() {
        Some(a) => {
            let loaded = crate::plugin_nodes::from_artifact(a, PluginKind::Prompt)?;
            crate::plugin_nodes::transform(&loaded.plugin, kind, messages)
        }
        None => Ok(messages),
    }
}

fn provider_error(e: ProviderError, who: &str) -> NodeError {
    match e {
        ProviderError::Provider { retryable: true, .. } => NodeError::retryable(format!("{who}: {e}")),
        ProviderError::InvalidInput(_) => NodeError::failed_with_help(format!("{who}: {e}"), "check the prompt and the provider settings"),
        other => NodeError::failed(format!("{who}: {other}")),
    }
}

pub struct CaptionKind {
    schema: NodeSchema,
}

impl CaptionKind {
    pub fn new() -> Self {
        let schema = NodeSchema::new("caption", 2, "A description of the object: from the scene's metadata, a fixed text, or a vision-language model shown the canonical view (75th percentile of mask area).")
            .param("source", ParamType::Choice { options: vec!["metadata".into(), "fixed".into(), "vlm".into()] }, s("metadata"), "`metadata`: the scene's own description; `fixed`: `text`; `vlm`: ask a vision-language model (openai provider settings)")
            .param("text", ParamType::Str, s(""), "the caption, for source `fixed`")
            .param("prompt", ParamType::Str, s(CAPTION_PROMPT), "the question asked of a vision-language model")
            .param("max_tokens", ParamType::int_at_least(1), Some(Value::Int(30)), "caption length limit (the reference: 30 new tokens)")
            .input("scene", ArtifactType::SCENE, "the scene whose canonical view is described")
            .output("caption", ArtifactType::CAPTION, "the text, the view it describes, and its source");
        Self { schema: with_provider_params(schema, "gpt-4o-mini") }
    }
}

impl Default for CaptionKind {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for CaptionKind {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let view = scene.header.canonical_view();
        let view_name = view.map(|i| scene.header.views[i].name.clone());
        if ctx.str_param("source")? != "vlm" && !ctx.inputs_of("prompt_plugin").is_empty() {
            ctx.note("the prompt plugin is not used: only a vision-language caption (source `vlm`) sends a prompt");
        }
        let (text, source) = match ctx.str_param("source")? {
            "fixed" => {
                let t = ctx.str_param("text")?.trim().to_string();
                if t.is_empty() {
                    return Err(NodeError::failed_with_help(
                        "caption source `fixed` needs `text`",
                        "set the node's `text` parameter, or use source `metadata` or `vlm`",
                    ));
                }
                (t, "fixed".to_string())
            }
            "vlm" => {
                let i = view.ok_or_else(|| NodeError::failed("the scene has no views to describe"))?;
                let img = scene.image(i)?;
                let mut png = std::io::Cursor::new(Vec::new());
                img.write_to(&mut png, image::ImageFormat::Png)
                    .map_err(|e| NodeError::failed(format!("encoding the canonical view: {e}")))?;
                // A prompt plugin sees the text; the view goes with the last user message after.
                let mut messages = styled(ctx, "caption", vec![Message::text("user", ctx.str_param("prompt")?)])?;
                let last_user = messages
                    .iter_mut()
                    .rev()
                    .find(|m| m.role == "user")
                    .ok_or_else(|| NodeError::failed("the prompt plugin returned no user message to attach the canonical view to"))?;
                let text = match &last_user.content {
                    Content::Text(t) => t.clone(),
                    _ => String::new(),
                };
                last_user.content = Content::TextAndImage { text, png: png.into_inner() };
                let req = Request {
                    model: ctx.str_param("model")?.to_string(),
                    messages,
                    temperature: Some(0.0),
                    seed: None,
                    max_tokens: Some(ctx.i64_param("max_tokens")? as u32),
                    json_schema: None,
                };
                let p = provider(ctx)?;
                if p.name() == "offline" {
                    return Err(NodeError::failed_with_help(
                        "caption source `vlm` needs a vision-language model",
                        "set provider=openai with a vision-capable model, or use source `metadata` or `fixed`",
                    ));
                }
                let reply = p.complete(&req).map_err(|e| provider_error(e, "captioning"))?;
                let t = reply.text.trim().to_string();
                if t.is_empty() {
                    return Err(NodeError::retryable("the vision-language model returned an empty caption"));
                }
                (t, format!("vlm:{}", ctx.str_param("model")?))
            }
            _ => match &scene.header.description {
                Some(d) => (d.clone(), "metadata".to_string()),
                None => {
                    return Err(NodeError::failed_with_help(
                        format!("scene `{}` has no description in its metadata", scene.header.name),
                        "use source `fixed` with a `text`, or `vlm` with a vision-language model",
                    ));
                }
            },
        };
        let c = Caption { format: 1, text, view, view_name, source };
        Ok(Outputs::from([("caption".to_string(), c.to_bytes()?)]))
    }
}

/// Asks, parses, and on a parse error asks again with the error fed back, at most `tries` times.
fn ask_until_parsed(
    ctx: &NodeContext<'_>,
    provider: &dyn Provider,
    mut messages: Vec<Message>,
    prop: &PropertyDef,
    expected: usize,
    check: &dyn Fn(Vec<Entry>) -> Result<Vec<Entry>, String>,
    parser: Option<&Plugin>,
) -> Result<(Vec<Entry>, Vec<String>), NodeError> {
    let tries = ctx.i64_param("tries")?.max(1) as usize;
    let json = ctx.param("json")?.as_bool() == Some(true);
    let seed = ctx.i64_param("seed")?;
    let mut replies = Vec::new();
    let mut errors = Vec::new();
    for attempt in 0..tries {
        ctx.check_cancelled()?;
        ctx.progress(attempt as u64, tries as u64, "asking");
        let req = Request {
            model: ctx.str_param("model")?.to_string(),
            messages: messages.clone(),
            temperature: Some(ctx.f64_param("temperature")?),
            // The reference reseeds each try (100 + try).
            seed: Some(seed + attempt as i64),
            max_tokens: None,
            json_schema: json.then(|| {
                serde_json::json!({"type": "array", "items": {"type": "object", "properties": {"name": {"type": "string"}, "low": {"type": "number"}, "high": {"type": "number"}}, "required": ["name", "low", "high"]}})
            }),
        };
        let reply = provider.complete(&req).map_err(|e| provider_error(e, &format!("asking {} for {}", provider.name(), prop.name)))?;
        replies.push(reply.text.clone());
        let host_grammar = || parse_reply(&reply.text, prop, Some(expected)).map_err(|e| e.to_string());
        let parsed = match parser {
            None => host_grammar(),
            Some(p) => match p.parse(&reply.text).map_err(crate::plugin_nodes::plugin_error)? {
                Parsed::Materials(m) => Ok(m.into_iter().map(|m| Entry { name: m.name, low: m.low, high: m.high }).collect()),
                Parsed::UseHostGrammar => host_grammar(),
                Parsed::Invalid(why) => Err(why),
            },
        }
        .and_then(check);
        match parsed {
            Ok(entries) => return Ok((entries, replies)),
            Err(e) => {
                tracing::warn!("reply {} of {tries} for {} could not be used: {e}", attempt + 1, prop.name);
                errors.push(e.clone());
                messages.push(Message::text("assistant", reply.text));
                messages.push(Message::text("user", format!("Your answer could not be parsed: {e}. Answer again with exactly {expected} (material: value) pairs in the required format and nothing else.")));
            }
        }
    }
    let seen: Vec<String> =
        replies.iter().zip(&errors).enumerate().map(|(i, (r, e))| format!("  reply {}: {r:?}\n    -> {e}", i + 1)).collect();
    Err(NodeError::failed_with_help(
        format!("no usable {} reply after {tries} tries:\n{}", prop.name, seen.join("\n")),
        "raise `tries`, try another model, or adjust the prompt",
    ))
}

fn proposal_params(schema: NodeSchema) -> NodeSchema {
    schema
        .param("prompt", ParamType::Str, s(""), "replaces the property's system prompt (`{k}` stands for K); empty keeps the paper's")
        .param(
            "temperature",
            ParamType::Float { min: Some(0.0), max: Some(2.0) },
            Some(Value::Float(1.0)),
            "sampling temperature of the LLM",
        )
        .param("seed", ParamType::int(), Some(Value::Int(100)), "sampling seed (try t uses seed + t, as the reference)")
        .param("tries", ParamType::int_at_least(1), Some(Value::Int(5)), "replies asked for before giving up; parse errors are fed back")
        .param("json", ParamType::Bool, Some(Value::Bool(false)), "ask for a JSON reply (servers supporting response_format)")
}

pub struct ProposeMaterials {
    schema: NodeSchema,
}

impl ProposeMaterials {
    pub fn new() -> Self {
        let mut names: Vec<String> = property::BUILTIN_NAMES.iter().filter(|n| **n != "thickness").map(|n| n.to_string()).collect();
        names.push("plugin".into());
        let schema = NodeSchema::new("propose_materials", 1, "Asks an LLM (or the offline knowledge base) for K candidate materials of the captioned object with their value ranges of a property.")
            .param("property", ParamType::Choice { options: names }, s("density"), "which property (its prompt, K, units and regression temperature); `plugin`: the property plugin wired to `plugin`")
            .param("k", ParamType::int_at_least(0), Some(Value::Int(0)), "how many materials; 0 takes the property's K (density 5, friction and hardness 3)")
            .input("caption", ArtifactType::CAPTION, "the object's description")
            .optional_input("plugin", PLUGIN, "a property plugin, for property=plugin")
            .optional_input("materials", ArtifactType::MATERIAL_DICT, "fix the materials to these (a plugin property asks for their values, as the paper does for Young's modulus)")
            .output("materials", ArtifactType::MATERIAL_DICT, "names and value ranges in the property's unit, with the raw replies");
        Self { schema: with_provider_params(proposal_params(schema), "gpt-3.5-turbo") }
    }
}

impl Default for ProposeMaterials {
    fn default() -> Self {
        Self::new()
    }
}

fn note_offline(ctx: &NodeContext<'_>, p: &dyn Provider, what: &str) {
    if p.name() == "offline" {
        ctx.note(format!("{what} came from the offline materials knowledge base (no LLM configured; set provider=openai to use one)"));
    }
}

impl NodeKind for ProposeMaterials {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let name = ctx.str_param("property")?;
        let k = ctx.i64_param("k")? as usize;
        let fixed = ctx.inputs_of("materials").first().map(MaterialDict::from_artifact).transpose()?.map(|d| d.names());
        let prompt = ctx.str_param("prompt")?;
        let (prop, messages, plugin) = if name == "plugin" {
            let loaded = required_plugin(ctx, "plugin", PluginKind::Property, "property=plugin")?;
            let k = fixed.as_ref().map_or(k, Vec::len);
            let prop = crate::plugin_nodes::property_def(&loaded.plugin, k)?;
            let system = if prompt.is_empty() { prop.system_prompt() } else { prompt.replace("{k}", &prop.k.to_string()) };
            let user =
                loaded.plugin.user_message(&caption.text, fixed.as_deref().unwrap_or(&[])).map_err(crate::plugin_nodes::plugin_error)?;
            (prop, vec![Message::text("system", system), Message::text("user", user)], Some(loaded.plugin))
        } else {
            if fixed.is_some() {
                return Err(NodeError::failed_with_help(
                    "the `materials` input fixes the materials of plugin properties",
                    "the built-in properties propose their own materials; drop the input",
                ));
            }
            let mut prop = property::builtin(name).ok_or_else(|| NodeError::failed(format!("unknown property `{name}`")))?;
            if k > 0 {
                prop.k = k;
            }
            let messages = proposal_messages(&prop, &caption.text, (!prompt.is_empty()).then_some(prompt));
            (prop, messages, None)
        };
        let messages = styled(ctx, "propose_materials", messages)?;
        let p = provider(ctx)?;
        let check = |entries: Vec<Entry>| match &fixed {
            Some(w) => reorder(w, entries, &prop.name),
            None => Ok(entries),
        };
        let (entries, replies) = ask_until_parsed(ctx, p.as_ref(), messages, &prop, prop.k, &check, plugin.as_deref())?;
        note_offline(ctx, p.as_ref(), &format!("the {} materials", prop.name));
        let dict = MaterialDict {
            format: 1,
            property: prop.name.clone(),
            unit: prop.unit.clone(),
            temperature: prop.temperature,
            integrated: prop.integrated,
            entries,
            provider: p.name().to_string(),
            model: if p.name() == "offline" { "knowledge-base".into() } else { ctx.str_param("model")?.to_string() },
            replies,
        };
        Ok(Outputs::from([("materials".to_string(), dict.to_bytes()?)]))
    }
}

/// The reply must name exactly the given materials; puts them in the given order.
fn reorder(wanted: &[String], entries: Vec<Entry>, what: &str) -> Result<Vec<Entry>, String> {
    let mut out = Vec::with_capacity(wanted.len());
    for w in wanted {
        let found = entries
            .iter()
            .find(|e| e.name.eq_ignore_ascii_case(w))
            .or_else(|| entries.iter().find(|e| e.name.to_lowercase().contains(&w.to_lowercase())));
        match found {
            Some(e) => out.push(Entry { name: w.clone(), low: e.low, high: e.high }),
            None => {
                return Err(format!(
                    "the reply gives no {what} for `{w}` (it names {})",
                    entries.iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join(", ")
                ));
            }
        }
    }
    Ok(out)
}

pub struct ProposeThickness {
    schema: NodeSchema,
}

impl ProposeThickness {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "propose_thickness",
            1,
            "Asks for the thickness of each proposed material (the paper's prompt and four few-shot examples), in metres.",
        )
        .input("caption", ArtifactType::CAPTION, "the object's description")
        .input("materials", ArtifactType::MATERIAL_DICT, "the materials to estimate thicknesses for")
        .output("thickness", ArtifactType::MATERIAL_DICT, "the same materials, in the same order, with thickness ranges in metres");
        Self { schema: with_provider_params(proposal_params(schema), "gpt-3.5-turbo") }
    }
}

impl Default for ProposeThickness {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ProposeThickness {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let materials = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let names = materials.names();
        let prop = property::thickness();
        let prompt = ctx.str_param("prompt")?;
        let messages = thickness_messages(&prop, &caption.text, &names, (!prompt.is_empty()).then_some(prompt));
        let p = provider(ctx)?;
        let messages = styled(ctx, "propose_thickness", messages)?;
        let check = |entries: Vec<Entry>| reorder(&names, entries, "thickness");
        let (entries, replies) = ask_until_parsed(ctx, p.as_ref(), messages, &prop, names.len(), &check, None)?;
        note_offline(ctx, p.as_ref(), "the thicknesses");
        let dict = MaterialDict {
            format: 1,
            property: prop.name.clone(),
            unit: prop.unit.clone(),
            temperature: materials.temperature,
            integrated: true,
            entries,
            provider: p.name().to_string(),
            model: if p.name() == "offline" { "knowledge-base".into() } else { ctx.str_param("model")?.to_string() },
            replies,
        };
        Ok(Outputs::from([("thickness".to_string(), dict.to_bytes()?)]))
    }
}
