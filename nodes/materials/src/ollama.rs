//! Ollama's native chat API (`POST {base_url}/api/chat`), for users who run Ollama rather than
//! its OpenAI shim: `format` carries the reply schema (Ollama 0.5 and later constrain decoding
//! to it) or `"json"`; options carry the temperature and seed; images go as base64 beside the
//! text. Retries, timeouts and the concurrency limit are the OpenAI client's.

use std::sync::Arc;

use serde_json::{Value as J, json};

use crate::provider::{Attempt, Content, OpenAiConfig, Provider, ProviderError, Reply, Request, Slots, Usage, error_detail, send};
use crate::structured::Form;

pub struct Ollama {
    config: OpenAiConfig,
    agent: ureq::Agent,
    slots: Arc<Slots>,
}

impl Ollama {
    /// `config.base_url` is the server's root (`http://localhost:11434`); a trailing `/v1` or
    /// `/api` (the shim's root, or the API's) is dropped.
    pub fn new(config: OpenAiConfig) -> Self {
        crate::provider::install_crypto();
        let agent: ureq::Agent =
            ureq::Agent::config_builder().timeout_global(Some(config.timeout)).http_status_as_error(false).build().into();
        let slots = Slots::new(config.concurrency);
        Self { config, agent, slots }
    }

    fn url(&self) -> String {
        let root = self.config.base_url.trim_end_matches('/');
        let root = root.strip_suffix("/v1").or_else(|| root.strip_suffix("/api")).unwrap_or(root);
        format!("{root}/api/chat")
    }

    pub fn body(req: &Request) -> J {
        use base64::Engine;
        let messages: Vec<J> = req
            .messages
            .iter()
            .map(|m| match &m.content {
                Content::Text(t) => json!({ "role": m.role, "content": t }),
                Content::TextAndImage { text, png } => {
                    json!({ "role": m.role, "content": text, "images": [base64::engine::general_purpose::STANDARD.encode(png)] })
                }
            })
            .collect();
        let mut options = json!({});
        if let Some(t) = req.temperature {
            options["temperature"] = json!(t);
        }
        if let Some(s) = req.seed {
            options["seed"] = json!(s);
        }
        if let Some(m) = req.max_tokens {
            options["num_predict"] = json!(m);
        }
        let mut body = json!({ "model": req.model, "messages": messages, "stream": false, "options": options });
        match req.format {
            Form::JsonSchema | Form::JsonObjectSchema => body["format"] = req.schema.clone().unwrap_or_else(|| json!("json")),
            Form::JsonObject => body["format"] = json!("json"),
            Form::Text => {}
        }
        body
    }

    fn once(&self, body: &str, format: Form) -> Attempt {
        let url = self.url();
        let resp = self.agent.post(&url).header("Content-Type", "application/json").send(body).map_err(|e| {
            let message = if matches!(e, ureq::Error::Timeout(_)) {
                format!("no reply from {url} within {:?}", self.config.timeout)
            } else {
                format!("cannot reach {url}: {e} (is `ollama serve` running?)")
            };
            (ProviderError::Provider { status: None, message, retryable: true }, None)
        })?;
        let status = resp.status().as_u16();
        let text = resp.into_body().read_to_string().map_err(|e| {
            (ProviderError::Provider { status: Some(status), message: format!("reading the reply: {e}"), retryable: true }, None)
        })?;
        if !(200..300).contains(&status) {
            let message = error_detail(&text);
            if format != Form::Text && status == 400 {
                return Err((ProviderError::FormatRefused { form: format.name(), status, message }, None));
            }
            let message = if status == 404 { format!("{message} (pull the model first: `ollama pull <model>`)") } else { message };
            return Err((ProviderError::Provider { status: Some(status), message, retryable: status == 429 || status >= 500 }, None));
        }
        let v: J = serde_json::from_str(&text).map_err(|e| {
            (ProviderError::Provider { status: Some(status), message: format!("the reply is not JSON: {e}"), retryable: true }, None)
        })?;
        let content = v["message"]["content"].as_str().ok_or_else(|| {
            (ProviderError::Provider { status: Some(status), message: "the reply has no message.content".into(), retryable: true }, None)
        })?;
        let usage =
            Usage { prompt_tokens: v["prompt_eval_count"].as_u64().unwrap_or(0), completion_tokens: v["eval_count"].as_u64().unwrap_or(0) };
        Ok(Reply { text: content.to_string(), usage })
    }
}

impl Provider for Ollama {
    fn name(&self) -> &str {
        "ollama"
    }

    fn complete(&self, req: &Request) -> Result<Reply, ProviderError> {
        send(req, Self::body, &self.slots, &self.config, |body, format| self.once(body, format))
    }

    /// Ollama's `format` takes a schema or `"json"`: there is no separate `json_object` schema.
    fn forms(&self) -> &'static [Form] {
        &[Form::JsonSchema, Form::JsonObject, Form::Text]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::provider::Message;
    use std::time::Duration;

    #[test]
    fn the_body_is_ollamas_with_the_schema_as_format() {
        let req = Request {
            model: "smollm2".into(),
            messages: vec![Message::text("user", "hi")],
            temperature: Some(0.5),
            seed: Some(100),
            max_tokens: None,
            format: Form::JsonSchema,
            schema: Some(json!({ "type": "object" })),
            proposal: None,
        };
        let b = Ollama::body(&req);
        assert_eq!(b["format"], json!({ "type": "object" }));
        assert_eq!(b["options"]["seed"], 100);
        assert_eq!(b["stream"], false);
        assert_eq!(Ollama::body(&Request { format: Form::JsonObject, ..req.clone() })["format"], "json");
        assert!(Ollama::body(&Request { format: Form::Text, ..req })["format"].is_null());
        let config = |base: &str| OpenAiConfig {
            base_url: base.into(),
            api_key_env: String::new(),
            timeout: Duration::from_secs(1),
            max_retries: 0,
            backoff: Duration::ZERO,
            concurrency: 1,
        };
        for base in ["http://h:11434", "http://h:11434/", "http://h:11434/v1", "http://h:11434/api"] {
            assert_eq!(Ollama::new(config(base)).url(), "http://h:11434/api/chat");
        }
    }
}
