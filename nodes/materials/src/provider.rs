//! LLM providers: the `Provider` interface and its requests, and the OpenAI-compatible
//! chat-completions client (OpenAI, vLLM, llama.cpp's server, Ollama's `/v1`, LM Studio). The
//! offline knowledge base is another provider (`offline`); messages are composed in `prompt`.

use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{Value as J, json};

use crate::structured::Form;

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

    /// The message's text (without its image, if any).
    pub fn text_part(&self) -> &str {
        match &self.content {
            Content::Text(t) => t,
            Content::TextAndImage { text, .. } => text,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Request {
    pub model: String,
    pub messages: Vec<Message>,
    pub temperature: Option<f64>,
    pub seed: Option<i64>,
    pub max_tokens: Option<u32>,
    /// How the reply is asked for: `Text` sends no `response_format`; the JSON forms send
    /// `schema` as the form carries it ([`crate::structured`]).
    #[serde(default = "text_form")]
    pub format: Form,
    pub schema: Option<J>,
    /// What a proposal asks for, in structured form beside the prose; `None` for other requests
    /// (captions). Providers that read no prose (the offline knowledge base) answer from it.
    #[serde(default)]
    pub proposal: Option<Proposal>,
}

/// A proposal request's meaning: the property, K, the caption, and the materials named
/// (thickness, or a plugin property's fixed materials; empty when the provider chooses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    pub property: String,
    pub k: usize,
    pub caption: String,
    pub materials: Vec<String>,
}

fn text_form() -> Form {
    Form::Text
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
    /// The server refused the reply format asked for (not the request): the caller may ask
    /// again in a poorer form, without counting it as a failed try.
    #[error("the server refused response_format {form} (HTTP {status}): {message}")]
    FormatRefused { form: &'static str, status: u16, message: String },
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
    /// The reply forms this provider can ask its server for, richest first; the others are
    /// sent as [`Form::Text`]. Most providers have prose only.
    fn forms(&self) -> &'static [Form] {
        &[Form::Text]
    }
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
pub(crate) struct Slots {
    free: Mutex<usize>,
    cv: Condvar,
}

impl Slots {
    pub(crate) fn new(n: usize) -> Arc<Self> {
        Arc::new(Self { free: Mutex::new(n.max(1)), cv: Condvar::new() })
    }

    pub(crate) fn acquire(self: &Arc<Self>) -> SlotGuard {
        let mut free = self.free.lock().unwrap_or_else(|p| p.into_inner());
        while *free == 0 {
            free = self.cv.wait(free).unwrap_or_else(|p| p.into_inner());
        }
        *free -= 1;
        SlotGuard(self.clone())
    }
}

pub(crate) struct SlotGuard(Arc<Slots>);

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
        let schema = req.schema.clone().unwrap_or_else(|| json!({ "type": "object" }));
        match req.format {
            Form::JsonSchema => {
                body["response_format"] =
                    json!({ "type": "json_schema", "json_schema": { "name": "reply", "schema": schema, "strict": true } })
            }
            Form::JsonObjectSchema => body["response_format"] = json!({ "type": "json_object", "schema": schema }),
            Form::JsonObject => body["response_format"] = json!({ "type": "json_object" }),
            Form::Text => {}
        }
        body
    }

    fn once(&self, body: &str, format: Form) -> Attempt {
        let url = format!("{}/chat/completions", self.config.base_url.trim_end_matches('/'));
        let mut r = self.agent.post(&url).header("Content-Type", "application/json");
        if let Ok(key) = std::env::var(&self.config.api_key_env)
            && !key.is_empty()
        {
            // Only where the user allowed this variable to go (crate::keys), never where a
            // graph alone says.
            let allowed = std::env::var(crate::keys::KEY_HOSTS_ENV).ok();
            if let Err(why) = crate::keys::destination(&self.config.api_key_env, &self.config.base_url, allowed.as_deref()) {
                return Err((ProviderError::InvalidInput(why), None));
            }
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
            let detail = error_detail(&text);
            if format != Form::Text && crate::structured::is_format_refusal(status, &text) {
                return Err((ProviderError::FormatRefused { form: format.name(), status, message: detail }, None));
            }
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

/// What an error body says: OpenAI's and vLLM's `error.message` (or vLLM's top-level
/// `message`), FastAPI's `detail` (llama-cpp-python), Ollama's `error`, else its start.
pub(crate) fn error_detail(text: &str) -> String {
    let v = serde_json::from_str::<J>(text).unwrap_or(J::Null);
    let found =
        v["error"]["message"].as_str().or_else(|| v["error"].as_str()).or_else(|| v["message"].as_str()).map(String::from).or_else(|| {
            match &v["detail"] {
                J::String(s) => Some(s.clone()),
                J::Array(items) => Some(
                    items
                        .iter()
                        .map(|d| {
                            let loc: Vec<String> =
                                d["loc"].as_array().map(|l| l.iter().map(|x| x.to_string().replace('"', "")).collect()).unwrap_or_default();
                            format!("{}: {}", loc.join("."), d["msg"].as_str().unwrap_or(""))
                        })
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
                _ => None,
            }
        });
    found.unwrap_or_else(|| text.chars().take(200).collect())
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
        send(req, Self::body, &self.slots, &self.config, |body, format| self.once(body, format))
    }

    fn forms(&self) -> &'static [Form] {
        &Form::ALL
    }
}

/// What an HTTP provider's answer attempt returns: the reply, or the error and the server's
/// `Retry-After`.
pub(crate) type Attempt = Result<Reply, (ProviderError, Option<Duration>)>;

/// Sends a request's body (`body_of`) by `once` under the concurrency limit, with retries.
pub(crate) fn send(
    req: &Request,
    body_of: fn(&Request) -> J,
    slots: &Arc<Slots>,
    config: &OpenAiConfig,
    once: impl Fn(&str, Form) -> Attempt,
) -> Result<Reply, ProviderError> {
    if req.messages.is_empty() {
        return Err(ProviderError::InvalidInput("no messages".into()));
    }
    let body = body_of(req).to_string();
    let _slot = slots.acquire();
    with_retries(config, || once(&body, req.format))
}

/// Calls `once` until it succeeds, fails for good, or has failed retryably `max_retries` times
/// more, waiting between (the server's `Retry-After`, else the doubling backoff).
pub(crate) fn with_retries(config: &OpenAiConfig, mut once: impl FnMut() -> Attempt) -> Result<Reply, ProviderError> {
    let mut attempt = 0;
    loop {
        match once() {
            Ok(r) => return Ok(r),
            Err((e, retry_after)) if e.retryable() && attempt < config.max_retries => {
                let backoff = config.backoff.saturating_mul(1 << attempt.min(16)).min(Duration::from_secs(30));
                let wait = retry_after.unwrap_or(backoff);
                tracing::warn!("{e}; retrying in {:.1} s ({}/{})", wait.as_secs_f64(), attempt + 1, config.max_retries);
                std::thread::sleep(wait);
                attempt += 1;
            }
            Err((e, _)) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streamed_replies_are_joined() {
        let sse = "data: {\"choices\":[{\"delta\":{\"content\":\"(oak: \"}}]}\n\ndata: {\"choices\":[{\"delta\":{\"content\":\"600 kg/m^3)\"}}]}\n\ndata: [DONE]\n";
        assert_eq!(parse_stream(sse).expect("joins").text, "(oak: 600 kg/m^3)");
        assert!(parse_stream("data: nope\n").is_err());
    }
}
