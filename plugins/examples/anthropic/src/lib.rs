//! An LLM provider for Anthropic's Messages API (which n2p's built-in OpenAI-compatible provider
//! does not speak). The API key is the secret ANTHROPIC_API_KEY: the plugin writes a placeholder
//! and the host substitutes the key, which this code never sees. Needs the grants
//! `allow_http: "https://api.anthropic.com/"` and `allow_secrets: "ANTHROPIC_API_KEY"`; a local
//! gateway on 127.0.0.1 may stand in for the API (`base_url`).

use n2p_plugin_sdk::provider::{
    Completion, CompletionRequest, Guest, HttpRequest, Level, PluginManifest, ProviderError, ProviderFailure, Usage, export_provider, log, send,
};

struct Anthropic;

const DEFAULT_BASE: &str = "https://api.anthropic.com";

fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            '\r' => o.push_str("\\r"),
            '\t' => o.push_str("\\t"),
            c if (c as u32) < 0x20 => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// The string value of the first `"key": "..."` after `from` (enough for the API's replies).
fn string_field(json: &str, key: &str, from: usize) -> Option<(String, usize)> {
    let pat = format!("\"{key}\"");
    // The key, not a string value that happens to equal it: a colon must follow.
    let mut search = from;
    let at = loop {
        let at = json[search..].find(&pat)? + search + pat.len();
        if json[at..].trim_start().starts_with(':') {
            break at + json[at..].find(':')? + 1;
        }
        search = at;
    };
    let rest = &json[at..];
    let q = rest.find('"')?;
    let mut out = String::new();
    let mut chars = rest[q + 1..].char_indices();
    while let Some((i, c)) = chars.next() {
        match c {
            '"' => return Some((out, at + q + 1 + i + 1)),
            '\\' => match chars.next()?.1 {
                'n' => out.push('\n'),
                't' => out.push('\t'),
                'r' => out.push('\r'),
                'u' => {
                    let hex: String = (0..4).filter_map(|_| chars.next().map(|c| c.1)).collect();
                    out.push(char::from_u32(u32::from_str_radix(&hex, 16).ok()?).unwrap_or('?'));
                }
                other => out.push(other),
            },
            c => out.push(c),
        }
    }
    None
}

fn number_field(json: &str, key: &str) -> u32 {
    let pat = format!("\"{key}\"");
    json.find(&pat)
        .and_then(|at| {
            let rest = json[at + pat.len()..].trim_start_matches([':', ' ']);
            rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
        })
        .unwrap_or(0)
}

impl Guest for Anthropic {
    fn manifest() -> PluginManifest {
        PluginManifest {
            name: "anthropic".into(),
            version: "0.1.0".into(),
            description: "Anthropic's Messages API".into(),
            http: vec!["https://api.anthropic.com/".into(), "http://127.0.0.1:*/".into()],
            secrets: vec!["ANTHROPIC_API_KEY".into()],
        }
    }

    fn complete(req: CompletionRequest) -> Result<Completion, ProviderError> {
        if req.model.is_empty() {
            return Err(ProviderError::InvalidInput("no model named".into()));
        }
        let system: Vec<&str> = req.messages.iter().filter(|m| m.role == "system").map(|m| m.content.as_str()).collect();
        let turns: Vec<String> = req
            .messages
            .iter()
            .filter(|m| m.role != "system")
            .map(|m| format!("{{\"role\":{},\"content\":{}}}", escape(&m.role), escape(&m.content)))
            .collect();
        let max_tokens = if req.max_tokens == 0 { 1024 } else { req.max_tokens };
        let body = format!(
            "{{\"model\":{},\"max_tokens\":{max_tokens},\"temperature\":{},\"system\":{},\"messages\":[{}]}}",
            escape(&req.model),
            req.temperature.clamp(0.0, 1.0),
            escape(&system.join("\n\n")),
            turns.join(",")
        );
        let base = if req.base_url.is_empty() { DEFAULT_BASE.to_string() } else { req.base_url.trim_end_matches('/').to_string() };
        log(Level::Debug, &format!("POST {base}/v1/messages ({} bytes)", body.len()));
        let resp = send(&HttpRequest {
            method: "POST".into(),
            url: format!("{base}/v1/messages"),
            headers: vec![
                ("content-type".into(), "application/json".into()),
                ("anthropic-version".into(), "2023-06-01".into()),
                ("x-api-key".into(), "{{secret:ANTHROPIC_API_KEY}}".into()),
            ],
            body: body.into_bytes(),
        })
        .map_err(ProviderError::Internal)?;
        let text = String::from_utf8_lossy(&resp.body).into_owned();
        if resp.status != 200 {
            let message = string_field(&text, "message", 0).map(|m| m.0).unwrap_or_else(|| text.chars().take(300).collect());
            let retryable = resp.status == 429 || resp.status >= 500;
            return Err(ProviderError::Provider(ProviderFailure { status: resp.status, message, retryable }));
        }
        // content: [{"type": "text", "text": "..."}]
        let content_at = text.find("\"content\"").ok_or_else(|| ProviderError::Internal("the reply has no content".into()))?;
        let (answer, _) = string_field(&text, "text", content_at).ok_or_else(|| ProviderError::Internal("the reply has no text block".into()))?;
        Ok(Completion {
            text: answer,
            usage: Usage { prompt_tokens: number_field(&text, "input_tokens"), completion_tokens: number_field(&text, "output_tokens") },
        })
    }
}

export_provider!(Anthropic);
