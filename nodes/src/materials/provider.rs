//! LLM providers: an OpenAI-compatible chat-completions client (OpenAI, vLLM, llama.cpp's
//! server, Ollama's `/v1`, LM Studio) and the offline knowledge base, behind one interface.

use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{Value as J, json};

use super::kb;
use super::property::{self, PropertyDef};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Content {
    Text(String),
    /// Text and one image (PNG bytes), for vision-language models.
    TextAndImage {
        text: String,
        png: Vec<u8>,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Message {
    pub role: String,
    pub content: Content,
}

impl Message {
    pub fn text(role: &str, text: impl Into<String>) -> Self {
        Self { role: role.into(), content: Content::Text(text.into()) }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Request {
    pub model: String,
    pub messages: Vec<Message>,
    pub temperature: Option<f64>,
    pub seed: Option<i64>,
    pub max_tokens: Option<u32>,
    /// Ask for a JSON reply matching this schema, where the server supports it.
    pub json_schema: Option<J>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Usage {
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    pub text: String,
    pub usage: Usage,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProviderError {
    #[error("invalid request: {0}")]
    InvalidInput(String),
    #[error("provider error{}: {message}", status.map(|s| format!(" (HTTP {s})")).unwrap_or_default())]
    Provider { status: Option<u16>, message: String, retryable: bool },
    #[error("internal error: {0}")]
    Internal(String),
}

impl ProviderError {
    pub fn retryable(&self) -> bool {
        matches!(self, ProviderError::Provider { retryable: true, .. })
    }
}

pub trait Provider: Send + Sync {
    /// `offline`, `openai`: recorded with every reply.
    fn name(&self) -> &str;
    fn complete(&self, req: &Request) -> Result<Reply, ProviderError>;
}

/// Settings of the OpenAI-compatible provider. The API key is read from the environment variable
/// named here, never from a graph file, and never enters a cache key or a log line.
#[derive(Clone)]
pub struct OpenAiConfig {
    pub base_url: String,
    pub api_key_env: String,
    pub timeout: Duration,
    pub max_retries: u32,
    /// First backoff; doubles per retry, capped at 30 s. `Retry-After` wins when the server sends it.
    pub backoff: Duration,
    /// Requests in flight at once, per process.
    pub concurrency: usize,
}

impl std::fmt::Debug for OpenAiConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenAiConfig")
            .field("base_url", &self.base_url)
            .field("api_key_env", &self.api_key_env)
            .field("timeout", &self.timeout)
            .finish_non_exhaustive()
    }
}

/// A counting semaphore (requests in flight).
struct Slots {
    free: Mutex<usize>,
    cv: Condvar,
}

impl Slots {
    fn acquire(self: &Arc<Self>) -> SlotGuard {
        let mut free = self.free.lock().unwrap_or_else(|p| p.into_inner());
        while *free == 0 {
            free = self.cv.wait(free).unwrap_or_else(|p| p.into_inner());
        }
        *free -= 1;
        SlotGuard(self.clone())
    }
}

struct SlotGuard(Arc<Slots>);

impl Drop for SlotGuard {
    fn drop(&mut self) {
        let mut free = self.0.free.lock().unwrap_or_else(|p| p.into_inner());
        *free += 1;
        self.0.cv.notify_one();
    }
}

pub struct OpenAi {
    config: OpenAiConfig,
    agent: ureq::Agent,
    slots: Arc<Slots>,
}

pub(crate) fn install_crypto() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        // Another part of the process may have installed one already; either is fine. ring, not
        // aws-lc-rs: the latter needs cmake and minutes of C build, and ring serves HTTPS to LLM APIs.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
    });
}

impl OpenAi {
    pub fn new(config: OpenAiConfig) -> Self {
        install_crypto();
        let agent: ureq::Agent =
            ureq::Agent::config_builder().timeout_global(Some(config.timeout)).http_status_as_error(false).build().into();
        let slots = Arc::new(Slots { free: Mutex::new(config.concurrency.max(1)), cv: Condvar::new() });
        Self { config, agent, slots }
    }

    fn body(req: &Request) -> J {
        let messages: Vec<J> = req
            .messages
            .iter()
            .map(|m| match &m.content {
                Content::Text(t) => json!({ "role": m.role, "content": t }),
                Content::TextAndImage { text, png } => {
                    use base64::Engine;
                    let url = format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(png));
                    json!({ "role": m.role, "content": [ { "type": "text", "text": text }, { "type": "image_url", "image_url": { "url": url } } ] })
                }
            })
            .collect();
        let mut body = json!({ "model": req.model, "messages": messages, "stream": false });
        if let Some(t) = req.temperature {
            body["temperature"] = json!(t);
        }
        if let Some(s) = req.seed {
            body["seed"] = json!(s);
        }
        if let Some(m) = req.max_tokens {
            body["max_tokens"] = json!(m);
        }
        if let Some(schema) = &req.json_schema {
            body["response_format"] = json!({ "type": "json_schema", "json_schema": { "name": "materials", "schema": schema } });
        }
        body
    }

    fn once(&self, body: &str) -> Result<Reply, (ProviderError, Option<Duration>)> {
        let url = format!("{}/chat/completions", self.config.base_url.trim_end_matches('/'));
        let mut r = self.agent.post(&url).header("Content-Type", "application/json");
        if let Ok(key) = std::env::var(&self.config.api_key_env)
            && !key.is_empty()
        {
            r = r.header("Authorization", format!("Bearer {key}"));
        }
        let resp = match r.send(body) {
            Ok(resp) => resp,
            Err(e) => {
                let timeout = matches!(e, ureq::Error::Timeout(_));
                let message = if timeout {
                    format!("no reply from {url} within {:?}", self.config.timeout)
                } else {
                    format!("cannot reach {url}: {e}")
                };
                return Err((ProviderError::Provider { status: None, message, retryable: true }, None));
            }
        };
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .map(|s| Duration::from_secs_f64(s.clamp(0.0, 120.0)));
        let is_stream =
            resp.headers().get("content-type").and_then(|v| v.to_str().ok()).is_some_and(|c| c.starts_with("text/event-stream"));
        let text = resp.into_body().read_to_string().map_err(|e| {
            (ProviderError::Provider { status: Some(status), message: format!("reading the reply: {e}"), retryable: true }, None)
        })?;
        if !(200..300).contains(&status) {
            let detail = serde_json::from_str::<J>(&text)
                .ok()
                .and_then(|v| v["error"]["message"].as_str().map(String::from))
                .unwrap_or_else(|| text.chars().take(200).collect());
            let retryable = status == 429 || status >= 500;
            return Err((ProviderError::Provider { status: Some(status), message: detail, retryable }, retry_after));
        }
        if is_stream {
            return parse_stream(&text).map_err(|m| (ProviderError::Provider { status: Some(status), message: m, retryable: true }, None));
        }
        let v: J = serde_json::from_str(&text).map_err(|e| {
            (ProviderError::Provider { status: Some(status), message: format!("the reply is not JSON: {e}"), retryable: true }, None)
        })?;
        let content = v["choices"][0]["message"]["content"].as_str().ok_or_else(|| {
            (
                ProviderError::Provider {
                    status: Some(status),
                    message: "the reply has no choices[0].message.content".into(),
                    retryable: true,
                },
                None,
            )
        })?;
        let usage = Usage {
            prompt_tokens: v["usage"]["prompt_tokens"].as_u64().unwrap_or(0),
            completion_tokens: v["usage"]["completion_tokens"].as_u64().unwrap_or(0),
        };
        Ok(Reply { text: content.to_string(), usage })
    }
}

/// Server-sent events from a streamed reply: the concatenated `choices[0].delta.content`.
fn parse_stream(text: &str) -> Result<Reply, String> {
    let mut out = String::new();
    let mut usage = Usage::default();
    let mut any = false;
    for line in text.lines() {
        let Some(data) = line.strip_prefix("data:") else { continue };
        let data = data.trim();
        if data == "[DONE]" {
            break;
        }
        let v: J = serde_json::from_str(data).map_err(|e| format!("a streamed chunk is not JSON: {e}"))?;
        if let Some(t) = v["choices"][0]["delta"]["content"].as_str() {
            out.push_str(t);
            any = true;
        }
        if let Some(u) = v["usage"].as_object() {
            usage.prompt_tokens = u.get("prompt_tokens").and_then(J::as_u64).unwrap_or(0);
            usage.completion_tokens = u.get("completion_tokens").and_then(J::as_u64).unwrap_or(0);
        }
    }
    if !any {
        return Err("the streamed reply held no content".into());
    }
    Ok(Reply { text: out, usage })
}

impl Provider for OpenAi {
    fn name(&self) -> &str {
        "openai"
    }

    fn complete(&self, req: &Request) -> Result<Reply, ProviderError> {
        if req.messages.is_empty() {
            return Err(ProviderError::InvalidInput("no messages".into()));
        }
        let body = Self::body(req).to_string();
        let _slot = self.slots.acquire();
        let mut attempt = 0;
        loop {
            match self.once(&body) {
                Ok(r) => return Ok(r),
                Err((e, retry_after)) if e.retryable() && attempt < self.config.max_retries => {
                    let backoff = self.config.backoff.saturating_mul(1 << attempt.min(16)).min(Duration::from_secs(30));
                    let wait = retry_after.unwrap_or(backoff);
                    tracing::warn!("{e}; retrying in {:.1} s ({}/{})", wait.as_secs_f64(), attempt + 1, self.config.max_retries);
                    std::thread::sleep(wait);
                    attempt += 1;
                }
                Err((e, _)) => return Err(e),
            }
        }
    }
}

/// Answers from the knowledge base, reading the prompt like an LLM would: which property it asks
/// for, how many materials, the caption (and, for thickness, the materials named).
pub struct Offline;

impl Provider for Offline {
    fn name(&self) -> &str {
        "offline"
    }

    fn complete(&self, req: &Request) -> Result<Reply, ProviderError> {
        let system = req.messages.iter().filter(|m| m.role == "system").map(|m| match &m.content {
            Content::Text(t) => t.as_str(),
            Content::TextAndImage { text, .. } => text.as_str(),
        });
        let system: String = system.collect::<Vec<_>>().join("\n").to_lowercase();
        let user = req.messages.iter().rev().find(|m| m.role == "user").map(|m| match &m.content {
            Content::Text(t) => t.clone(),
            Content::TextAndImage { text, .. } => text.clone(),
        });
        let user = user.ok_or_else(|| ProviderError::InvalidInput("no user message".into()))?;
        let k = system
            .split("give me ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|n| n.parse::<usize>().ok())
            .or_else(|| system.split("list of ").nth(1).and_then(|s| s.split_whitespace().next()).and_then(|n| n.parse().ok()))
            .unwrap_or(5);
        let quoted: Vec<&str> = user.split('"').skip(1).step_by(2).collect();
        let caption = quoted.first().copied().unwrap_or(user.as_str());
        let line = |m: &kb::Known, kind: &str| -> String {
            match kind {
                "density" => format!("({}: {}-{} kg/m^3)", m.name, m.density.0, m.density.1),
                "friction" => format!("({}: {}-{})", m.name, m.friction.0, m.friction.1),
                "hardness" => format!("({}: {}-{}, Shore {})", m.name, m.shore.0, m.shore.1, m.shore.2),
                "thickness" => format!("({}: {}-{} cm)", m.name, m.thickness_cm.0, m.thickness_cm.1),
                "youngs_modulus" => format!("({}: {}-{} GPa)", m.name, m.youngs_modulus.0, m.youngs_modulus.1),
                _ => format!("({}: {}-{} W/mK)", m.name, m.thermal_conductivity.0, m.thermal_conductivity.1),
            }
        };
        let kind = if system.contains("thickness") {
            "thickness"
        } else if system.contains("friction") {
            "friction"
        } else if system.contains("hardness") || system.contains("shore") {
            "hardness"
        } else if system.contains("young") {
            "youngs_modulus"
        } else if system.contains("thermal conductivity") {
            "thermal_conductivity"
        } else if system.contains("densit") {
            "density"
        } else {
            return Err(ProviderError::InvalidInput(
                "the offline knowledge base cannot answer this prompt: it asks for no property it knows (density, friction, hardness, thickness, Young's modulus, thermal conductivity); configure an LLM provider".into(),
            ));
        };
        let text = if kind == "thickness" {
            // Thickness names its materials: answer for exactly those.
            let names: Vec<String> =
                quoted.get(1).map(|s| s.split(',').map(|n| n.trim().to_string()).filter(|n| !n.is_empty()).collect()).unwrap_or_default();
            if names.is_empty() {
                return Err(ProviderError::InvalidInput("a thickness prompt must name its materials: Materials: \"a, b, c\"".into()));
            }
            names
                .iter()
                .map(|n| match kb::find(n) {
                    Some(m) => line(m, kind).replacen(m.name, n, 1),
                    None => format!("({n}: 0.2-1.0 cm)"),
                })
                .collect::<Vec<_>>()
                .join(";")
        } else {
            kb::materials_for(caption, k).iter().map(|m| line(m, kind)).collect::<Vec<_>>().join(";")
        };
        Ok(Reply { text, usage: Usage::default() })
    }
}

/// The messages of a proposal for `prop` from a caption (the paper's prompt unless overridden).
pub fn proposal_messages(prop: &PropertyDef, caption: &str, prompt_override: Option<&str>) -> Vec<Message> {
    let system = match prompt_override {
        Some(p) => p.replace("{k}", &prop.k.to_string()),
        None => prop.system_prompt(),
    };
    vec![Message::text("system", system), Message::text("user", prop.user_message(caption))]
}

/// The thickness messages: the paper's system prompt, its four few-shot pairs, then the question.
pub fn thickness_messages(prop: &PropertyDef, caption: &str, materials: &[String], prompt_override: Option<&str>) -> Vec<Message> {
    let mut p = prop.clone();
    p.k = materials.len();
    let system = match prompt_override {
        Some(o) => o.replace("{k}", &p.k.to_string()),
        None => p.system_prompt(),
    };
    let mut out = vec![Message::text("system", system)];
    for (c, m, a) in property::THICKNESS_EXAMPLES {
        out.push(Message::text("user", format!("Caption: \"{c}\" Materials: \"{m}\"")));
        out.push(Message::text("assistant", a));
    }
    out.push(Message::text("user", property::thickness_user_message(caption, materials)));
    out
}

#[cfg(test)]
mod tests {
    use super::super::grammar::parse_reply;
    use super::super::property::{density, hardness, thickness};
    use super::*;

    #[test]
    fn the_offline_provider_answers_the_papers_prompts_in_their_format() {
        let req = Request {
            model: "kb".into(),
            messages: proposal_messages(&density(), "a wooden chair", None),
            temperature: None,
            seed: None,
            max_tokens: None,
            json_schema: None,
        };
        let r = Offline.complete(&req).expect("answers");
        let parsed = parse_reply(&r.text, &density(), Some(5)).expect("parses");
        assert_eq!(parsed[0].name, "oak wood");
        let req = Request { messages: proposal_messages(&hardness(), "a rubber mat", None), ..req.clone() };
        let parsed = parse_reply(&Offline.complete(&req).expect("answers").text, &hardness(), Some(3)).expect("parses");
        assert_eq!((parsed[0].name.as_str(), parsed[0].low), ("rubber", 50.0));
        let names = vec!["oak wood".to_string(), "mystery alloy".to_string()];
        let req = Request { messages: thickness_messages(&thickness(), "a chair", &names, None), ..req };
        let parsed = parse_reply(&Offline.complete(&req).expect("answers").text, &thickness(), Some(2)).expect("parses");
        assert_eq!(parsed.iter().map(|e| e.name.clone()).collect::<Vec<_>>(), names);
        assert!((parsed[0].low - 0.015).abs() < 1e-12);
    }

    #[test]
    fn streamed_replies_are_joined() {
        let sse = "data: {\"choices\":[{\"delta\":{\"content\":\"(oak: \"}}]}\n\ndata: {\"choices\":[{\"delta\":{\"content\":\"600 kg/m^3)\"}}]}\n\ndata: [DONE]\n";
        assert_eq!(parse_stream(sse).expect("joins").text, "(oak: 600 kg/m^3)");
        assert!(parse_stream("data: nope\n").is_err());
    }
}
