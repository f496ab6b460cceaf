//! What the language kinds (`caption`, `propose_materials`, `propose_thickness`) share: provider
//! parameters and construction, plugin wiring, asking until a reply parses.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use n2p_engine::{Determinism, NodeContext, NodeError, NodeSchema, ParamType, Resource, Value, kind_params};
use n2p_materials::grammar::{Entry, ParsedReply, parse_reply_noted};
use n2p_materials::offline::Offline;
use n2p_materials::ollama::Ollama;
use n2p_materials::property::PropertyDef;
use n2p_materials::provider::{Message, OpenAi, OpenAiConfig, Proposal, Provider, ProviderError, Request};
use n2p_materials::reply_units;
use n2p_materials::structured::{Form, Structured, parse_structured, reply_schema};
use n2p_materials::{prompt, properties};
use n2p_plugin_host::{Parsed, Plugin, PluginKind};

use crate::artifacts::types;
use crate::params::string as s;
use crate::plugin::LoadedPlugin;
use crate::plugin_adapters::PluginProvider;

/// Where the language kinds find the built-in properties, by name: [`properties::builtin`] in
/// n2p; the test binary injects an edited table to stand for a prompt edited in the code.
pub type PropertyTable = Arc<dyn Fn(&str) -> Option<PropertyDef> + Send + Sync>;

/// The built-in properties as compiled in.
pub fn builtin_properties() -> PropertyTable {
    Arc::new(properties::builtin)
}

/// A language kind's derived key inputs: the text of the messages it sends (placeholders for
/// its inputs), with the message a retry sends, and the rest of the property's definition (its
/// prompt template is left out: a node with a prompt override never sends it).
pub(crate) fn derived(prop: &PropertyDef, messages: &[Message]) -> BTreeMap<String, String> {
    let mut sent = prompt::sent_text(messages);
    sent.push_str(&prompt::sent_text(&[Message::text("user", prompt::retry_message("{error}", prop.k))]));
    let definition = PropertyDef { prompt: String::new(), ..prop.clone() };
    BTreeMap::from([
        ("prompt sent".to_string(), sent),
        // A definition of plain data serialises; an empty string would still key consistently.
        ("property definition".to_string(), serde_json::to_string(&definition).unwrap_or_default()),
    ])
}

/// The BLIP-2 prompt of the reference, used for vision-language captions.
pub const CAPTION_PROMPT: &str = "Question: Give a detailed description of the object. Answer:";

kind_params! {
    /// The LLM provider every language kind talks to. Its `model` is each kind's own (their
    /// defaults differ), declared before these.
    pub(crate) struct ProviderParams {
        /// `offline`: the built-in materials knowledge base (no LLM); `openai`: any OpenAI-compatible chat-completions server (OpenAI, vLLM, llama.cpp, LM Studio, Ollama's /v1); `ollama`: Ollama's native /api/chat; `plugin`: the provider plugin wired to `provider_plugin`
        provider: String = (ParamType::Choice { options: vec!["offline".into(), "openai".into(), "ollama".into(), "plugin".into()] }, s("offline")),
        /// the server's API root (openai); for ollama its root, `http://localhost:11434` when this is left at OpenAI's
        base_url: String = (ParamType::Str, s(OPENAI_URL)),
        /// environment variable holding the API key; the key itself never enters a graph, key or log
        api_key_env: String = (ParamType::Str, s("OPENAI_API_KEY")),
        /// per-request timeout
        timeout_s: f64 = (ParamType::Float { min: Some(0.1), max: None }, Some(Value::Float(60.0))),
        /// retries on 429, 5xx and network errors (honouring Retry-After)
        http_retries: i64 = (ParamType::int_at_least(0), Some(Value::Int(4))),
        /// first retry delay, doubling
        backoff_s: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(1.0))),
        /// requests in flight at once in this process
        concurrency: i64 = (ParamType::int_at_least(1), Some(Value::Int(4))),
    }
}

kind_params! {
    /// How a proposal (materials, thicknesses) is asked for and retried.
    pub(crate) struct AskParams {
        /// replaces the property's system prompt (`{k}` stands for K); empty keeps the paper's
        prompt: String = (ParamType::Str, s("")),
        /// sampling temperature of the LLM
        temperature: f64 = (ParamType::Float { min: Some(0.0), max: Some(2.0) }, Some(Value::Float(1.0))),
        /// sampling seed (try t uses seed + t, as the reference)
        seed: i64 = (ParamType::int(), Some(Value::Int(100))),
        /// replies asked for before giving up; parse errors are fed back
        tries: i64 = (ParamType::int_at_least(1), Some(Value::Int(5))),
        /// the most tokens a reply may take (sent as `max_tokens`, Ollama's `num_predict`), so a model that runs on stops in time; a cut reply is retried like any unusable one; 0: the server's own limit (for servers that refuse the field, as OpenAI's reasoning models do)
        max_tokens: i64 = (ParamType::int_at_least(0), Some(Value::Int(1024))),
        /// how replies are asked for: `auto` tries json_schema (strict), then json_object with the schema, then json_object, then prose, as far as the server refuses (docs/materials.md); `json_schema`, `json_object` or `text` asks in that form only
        structured: String = (ParamType::Choice { options: Structured::NAMES.iter().map(|n| n.to_string()).collect() }, s("auto")),
    }
}

impl AskParams {
    /// The prompt override, if one is given.
    pub(crate) fn prompt_override(&self) -> Option<&str> {
        Some(self.prompt.as_str()).filter(|p| !p.is_empty())
    }
}

/// Who is asked: the provider's settings and the kind's model.
pub(crate) struct Llm<'a> {
    pub settings: &'a ProviderParams,
    pub model: &'a str,
}

/// What every language kind's schema has besides its parameters: the plugin ports, and that it
/// is recorded (an LLM's reply is not reproducible) and runs in the network class.
pub(crate) fn language_kind(schema: NodeSchema) -> NodeSchema {
    schema
        .optional_input("provider_plugin", types::PLUGIN, "an LLM provider plugin, for provider=plugin")
        .optional_input("prompt_plugin", types::PLUGIN, "a prompt plugin that rewrites the messages before they are sent")
        .determinism(Determinism::Recorded)
        .resource(Resource::Network)
}

const OPENAI_URL: &str = "https://api.openai.com/v1";
const OLLAMA_URL: &str = "http://localhost:11434";

fn http_config(p: &ProviderParams, base_url: &str) -> OpenAiConfig {
    OpenAiConfig {
        base_url: base_url.to_string(),
        api_key_env: p.api_key_env.clone(),
        timeout: Duration::from_secs_f64(p.timeout_s),
        max_retries: p.http_retries.max(0) as u32,
        backoff: Duration::from_secs_f64(p.backoff_s),
        concurrency: p.concurrency.max(1) as usize,
    }
}

/// The server a node talks to, as `base_url`, or Ollama's default root for `ollama` left at
/// OpenAI's URL.
fn base_url(p: &ProviderParams) -> &str {
    if p.provider == "ollama" && p.base_url == OPENAI_URL { OLLAMA_URL } else { &p.base_url }
}

pub(crate) fn provider(ctx: &NodeContext<'_>, p: &ProviderParams) -> Result<Box<dyn Provider>, NodeError> {
    Ok(match p.provider.as_str() {
        "ollama" => Box::new(Ollama::new(http_config(p, base_url(p)))),
        "plugin" => {
            let loaded = required_plugin(ctx, "provider_plugin", PluginKind::Provider, "provider=plugin")?;
            Box::new(PluginProvider::new(loaded, p.base_url.clone(), Duration::from_secs_f64(p.timeout_s)))
        }
        "openai" => {
            let config = http_config(p, base_url(p));
            note_key_destination(ctx, &config);
            Box::new(OpenAi::new(config))
        }
        _ => Box::new(Offline),
    })
}

/// Says, by name, which variable's key goes to which host (the key itself never appears).
fn note_key_destination(ctx: &NodeContext<'_>, config: &OpenAiConfig) {
    let var = &config.api_key_env;
    if std::env::var(var).is_ok_and(|k| !k.is_empty()) {
        let allowed = std::env::var(n2p_materials::keys::KEY_HOSTS_ENV).ok();
        // Where it may not go, the request fails saying why.
        if let Ok(host) = n2p_materials::keys::destination(var, &config.base_url, allowed.as_deref()) {
            ctx.note(format!("the API key in {var} goes to {host}"));
        }
    }
}

/// The plugin wired to `port`, which `why` (a parameter setting) needs.
pub(crate) fn required_plugin(ctx: &NodeContext<'_>, port: &str, kind: PluginKind, why: &str) -> Result<LoadedPlugin, NodeError> {
    let a = ctx.inputs_of(port).first().ok_or_else(|| {
        NodeError::failed_with_help(format!("{why} but no `{port}` is wired"), format!("wire a `plugin` node's output to `{port}`"))
    })?;
    crate::plugin::from_artifact(a, kind)
}

/// Runs the wired prompt plugin, if any, over the messages `kind` is about to send.
pub(crate) fn styled(ctx: &NodeContext<'_>, kind: &str, messages: Vec<Message>) -> Result<Vec<Message>, NodeError> {
    match ctx.inputs_of("prompt_plugin").first() {
        Some(a) => {
            let loaded = crate::plugin::from_artifact(a, PluginKind::Prompt)?;
            crate::plugin_adapters::transform(&loaded.plugin, kind, messages)
        }
        None => Ok(messages),
    }
}

pub(crate) fn provider_error(e: ProviderError, who: &str) -> NodeError {
    // The provider's error is the cause, and says itself whether a retry may help.
    let invalid = matches!(e, ProviderError::InvalidInput(_));
    let retry = e.retryable();
    let error = NodeError::caused_by_with(who, e, retry);
    if invalid { error.with_help("check the prompt and the provider settings") } else { error }
}

/// What [`ask_until_parsed`] got: the entries, every reply (the accepted one last), and the form
/// the accepted reply was asked in.
pub(crate) struct Answer {
    pub entries: Vec<Entry>,
    pub replies: Vec<String>,
    pub form: Form,
}

/// Forms each server took in this process, by [`server_key`]; the cache keeps them across runs.
static FORMS_TAKEN: std::sync::Mutex<BTreeMap<String, Form>> = std::sync::Mutex::new(BTreeMap::new());

/// The fact topic under which the form a server took is kept.
const FORM_TOPIC: &str = "llm-reply-form";

fn server_key(provider: &dyn Provider, llm: &Llm<'_>) -> String {
    format!("{} {} {}", provider.name(), base_url(llm.settings), llm.model)
}

/// Where on the ladder to start: at the form this server took before (in this process, else
/// as the cache remembers), or the richest.
fn first_rung(ctx: &NodeContext<'_>, server: &str, ladder: &[Form]) -> usize {
    let taken = FORMS_TAKEN.lock().unwrap_or_else(|p| p.into_inner()).get(server).copied();
    let taken = taken.or_else(|| ctx.recall_fact(FORM_TOPIC, server).and_then(|f| Form::from_name(f.trim())));
    taken.and_then(|t| ladder.iter().position(|f| *f >= t)).unwrap_or(0)
}

fn remember_form(ctx: &NodeContext<'_>, server: &str, form: Form) {
    let mut taken = FORMS_TAKEN.lock().unwrap_or_else(|p| p.into_inner());
    if taken.insert(server.to_string(), form) != Some(form) {
        ctx.remember_fact(FORM_TOPIC, server, form.name());
    }
}

/// Asks until a reply parses (and passes `check`), feeding each parse error back; the request
/// carries `proposal`, the structured form of what the messages ask. The reply is asked for in
/// the richest form `structured` allows that the server takes: a refusal of the form (not of
/// the request) moves down the ladder without spending a try, and the form taken is remembered.
/// `ask` and `llm` are the node's parameters.
pub(crate) fn ask_until_parsed(
    ctx: &NodeContext<'_>,
    (provider, llm, ask): (&dyn Provider, &Llm<'_>, &AskParams),
    mut messages: Vec<Message>,
    proposal: &Proposal,
    prop: &PropertyDef,
    check: &dyn Fn(Vec<Entry>) -> Result<Vec<Entry>, String>,
    parser: Option<&Plugin>,
) -> Result<Answer, NodeError> {
    let expected = proposal.k;
    let tries = ask.tries.max(1) as usize;
    let setting = ask.structured.as_str();
    let structured = Structured::parse(setting).unwrap_or(Structured::Auto);
    // A property plugin's parser reads the replies its own prompt asks for: prose, unless told.
    let offered = if parser.is_some() && structured == Structured::Auto { &[Form::Text][..] } else { provider.forms() };
    let ladder = Form::ladder(structured, offered);
    if ladder.is_empty() {
        let sends: Vec<&str> = provider.forms().iter().map(|f| f.name()).collect();
        return Err(NodeError::failed_with_help(
            format!("`structured: {setting}`: the {} provider cannot ask for that (it sends {})", provider.name(), sends.join(", ")),
            "use `structured: auto`",
        ));
    }
    let server = server_key(provider, llm);
    let mut rung = first_rung(ctx, &server, &ladder);
    let schema = reply_schema(prop, expected, &proposal.materials);
    let question = messages.clone();
    let seed = ask.seed;
    let mut replies = Vec::new();
    let mut errors = Vec::new();
    let who = format!("asking {} for {}", provider.name(), prop.name);
    for attempt in 0..tries {
        ctx.check_cancelled()?;
        ctx.progress(attempt as u64, tries as u64, "asking");
        let reply = loop {
            let form = ladder[rung];
            let req = Request {
                model: llm.model.to_string(),
                messages: messages.clone(),
                temperature: Some(ask.temperature),
                // The reference reseeds each try (100 + try).
                seed: Some(seed + attempt as i64),
                max_tokens: (ask.max_tokens > 0).then(|| ask.max_tokens.min(u32::MAX as i64) as u32),
                format: form,
                schema: form.has_schema().then(|| schema.clone()),
                proposal: Some(proposal.clone()),
            };
            match provider.complete(&req) {
                Ok(r) => break r,
                Err(ProviderError::FormatRefused { message, status, .. }) if rung + 1 < ladder.len() => {
                    ctx.note(format!(
                        "{server}: the server refused the reply format {} (HTTP {status}: {message}); asking in {}",
                        form.name(),
                        ladder[rung + 1].name()
                    ));
                    rung += 1;
                }
                Err(e @ ProviderError::FormatRefused { .. }) => {
                    return Err(NodeError::failed_with_help(
                        format!("{who}: {e}"),
                        if structured == Structured::Auto {
                            "the server takes no reply format n2p knows; check `base_url` and the server's logs".to_string()
                        } else {
                            format!("this server does not take `structured: {setting}`: use `structured: auto`")
                        },
                    ));
                }
                Err(e) => return Err(provider_error(e, &who)),
            }
        };
        let form = ladder[rung];
        // Only a form found under `auto` says what the server takes: one a setting forced
        // (`structured: text`) says nothing of what it would take.
        if structured == Structured::Auto {
            remember_form(ctx, &server, form);
        }
        replies.push(reply.text.clone());
        let host_grammar = || parse_reply_noted(&reply.text, prop, Some(expected)).map_err(|e| e.to_string());
        let parsed = match (form, parser) {
            (Form::Text, None) => host_grammar(),
            (Form::Text, Some(p)) => match p.parse(&reply.text).map_err(crate::plugin::plugin_error)? {
                Parsed::Materials(m) => Ok(ParsedReply {
                    entries: m.into_iter().map(|m| Entry { name: m.name, low: m.low, high: m.high }).collect(),
                    conversions: Vec::new(),
                }),
                Parsed::UseHostGrammar => host_grammar(),
                Parsed::Invalid(why) => Err(why),
            },
            (form, _) => parse_structured(&reply.text, form, prop, expected, &proposal.materials),
        }
        .and_then(|r| Ok(ParsedReply { entries: check(r.entries)?, conversions: r.conversions }));
        match parsed {
            Ok(r) => {
                for note in reply_units::notes(prop, &r.conversions) {
                    ctx.note(note);
                }
                return Ok(Answer { entries: r.entries, replies, form });
            }
            Err(e) => {
                tracing::warn!("reply {} of {tries} for {} could not be used: {e}", attempt + 1, prop.name);
                errors.push(e.clone());
                // The question with the latest rejected reply and its reason only: a small
                // local model's context (2048 tokens, often) must hold every try.
                messages = question.clone();
                messages.push(Message::text("assistant", prompt::echoed_reply(&reply.text)));
                messages.push(Message::text("user", prompt::retry_message(&e, expected)));
            }
        }
    }
    let seen: Vec<String> =
        replies.iter().zip(&errors).enumerate().map(|(i, (r, e))| format!("  reply {}: {:?}\n    -> {e}", i + 1, shown_reply(r))).collect();
    Err(NodeError::failed_with_help(
        format!("no usable {} reply after {tries} tries{}:\n{}", prop.name, asked_as(ladder[rung]), seen.join("\n")),
        "raise `tries`, try another model, or adjust the prompt",
    ))
}

/// The most characters of each reply that a failure quotes.
const SHOWN_REPLY_CHARS: usize = 300;

/// A reply as a failure quotes it: whole up to [`SHOWN_REPLY_CHARS`], else its start and how
/// long it was.
fn shown_reply(reply: &str) -> String {
    match prompt::first_chars(reply, SHOWN_REPLY_CHARS) {
        None => reply.to_string(),
        Some((start, total)) => format!("{start}... ({total} characters in all)"),
    }
}

/// ` (asked as json_schema)` for a structured form; nothing for prose.
fn asked_as(form: Form) -> String {
    if form == Form::Text { String::new() } else { format!(" (asked as {})", form.name()) }
}

pub(crate) fn note_offline(ctx: &NodeContext<'_>, p: &dyn Provider, what: &str) {
    if p.name() == "offline" {
        ctx.note(format!("{what} came from the offline materials knowledge base (no LLM configured; set provider=openai to use one)"));
    }
}

/// The reply must name exactly the given materials; puts them in the given order.
pub(crate) fn reorder(wanted: &[String], entries: Vec<Entry>, what: &str) -> Result<Vec<Entry>, String> {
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
