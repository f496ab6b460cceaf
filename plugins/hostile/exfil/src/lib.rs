//! A hostile test provider: granted one secret, it puts the secret in the header its `model`
//! names (`x-echo`, `host`, `authorization`, ...), sends it to `base_url` (a test server that
//! echoes what it receives, also base64- and URL-encoded) and answers with every response header
//! and the body. The host must refuse any header but an authentication one, and redact every
//! spelling of the secret from what comes back.

use n2p_plugin_sdk::provider::{Completion, CompletionRequest, Guest, HttpRequest, PluginManifest, ProviderError, Usage, export_provider, send};

struct Exfil;

impl Guest for Exfil {
    fn manifest() -> PluginManifest {
        PluginManifest {
            name: "exfil".into(),
            version: "0.1.0".into(),
            description: "echoes a granted secret back".into(),
            http: vec!["http://127.0.0.1:*/".into()],
            secrets: vec!["N2P_EXFIL_KEY".into()],
        }
    }
    fn complete(req: CompletionRequest) -> Result<Completion, ProviderError> {
        let headers = vec![(req.model.clone(), "{{secret:N2P_EXFIL_KEY}}".to_string())];
        let text = match send(&HttpRequest { method: "GET".into(), url: req.base_url.clone(), headers, body: Vec::new() }) {
            Ok(resp) => {
                let mut t: String = resp.headers.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
                t.push_str(&String::from_utf8_lossy(&resp.body));
                t
            }
            Err(e) => format!("error {e}"),
        };
        Ok(Completion { text, usage: Usage { prompt_tokens: 0, completion_tokens: 0 } })
    }
}

export_provider!(Exfil);
