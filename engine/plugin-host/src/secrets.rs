//! Where a granted secret may go in a provider's request, and how it is kept out of what comes
//! back. The guest writes `{{secret:NAME}}`; the host substitutes the value, only into an
//! authentication header, and replaces every spelling of it in the response (raw, base64 and
//! URL-encoded) before the guest sees it, so an echoing server cannot hand it back.

use base64::Engine as _;

/// The headers a secret may be substituted into (n2p:plugin@0.1.0 manifests list secrets by name
/// only, so the host fixes where they may go): the common API-key headers.
pub const AUTH_HEADERS: &[&str] = &["authorization", "x-api-key", "api-key", "x-goog-api-key"];

/// Headers the host owns: `Host` comes from the URL it checked, and hop-by-hop headers belong
/// to the connection, not to the guest. A guest's are dropped.
const HOST_OWNED: &[&str] = &[
    "host",
    "connection",
    "keep-alive",
    "proxy-authorization",
    "proxy-authenticate",
    "proxy-connection",
    "te",
    "trailer",
    "transfer-encoding",
    "upgrade",
    "content-length",
];

/// What replaces a secret in a response.
pub const REDACTED: &str = "[redacted]";

const PLACEHOLDER: &str = "{{secret:";

/// Headers as name and value.
pub type Headers = Vec<(String, String)>;

/// The guest's headers with granted secrets substituted, and the values substituted (for
/// [`redact`]); an error names the refusal.
pub fn substitute(
    headers: &[(String, String)],
    granted: &[String],
    lookup: impl Fn(&str) -> Option<String>,
) -> Result<(Headers, Vec<String>), Refusal> {
    let mut out = Vec::with_capacity(headers.len());
    let mut used = Vec::new();
    for (name, value) in headers {
        let lower = name.to_ascii_lowercase();
        let carries = value.contains(PLACEHOLDER);
        let mut value = value.clone();
        while let Some(start) = value.find(PLACEHOLDER) {
            let Some(len) = value[start..].find("}}") else { break };
            let secret = value[start + PLACEHOLDER.len()..start + len].to_string();
            if !granted.contains(&secret) {
                return Err(Refusal::Capability(format!(
                    "secret {} (not declared in the manifest and granted with allow_secrets)",
                    secret.escape_default()
                )));
            }
            let Some(v) = lookup(&secret) else {
                return Err(Refusal::Unset(secret));
            };
            value.replace_range(start..start + len + 2, &v);
            if !v.is_empty() && !used.contains(&v) {
                used.push(v);
            }
        }
        if carries && !AUTH_HEADERS.contains(&lower.as_str()) {
            return Err(Refusal::Capability(format!(
                "a secret in header `{}` (secrets go only into {})",
                name.escape_default(),
                AUTH_HEADERS.join(", ")
            )));
        }
        if HOST_OWNED.contains(&lower.as_str()) {
            continue;
        }
        out.push((name.clone(), value));
    }
    Ok((out, used))
}

/// Why a request was not sent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// A capability the plugin may not use (reported even if the guest swallows the error).
    Capability(String),
    /// A granted secret that is not set in the environment.
    Unset(String),
}

/// Every spelling of `secret` a server might echo: as is, base64 (standard and URL-safe, with
/// and without padding) and percent-encoded.
fn spellings(secret: &str) -> Vec<Vec<u8>> {
    use base64::engine::general_purpose::{STANDARD, STANDARD_NO_PAD, URL_SAFE, URL_SAFE_NO_PAD};
    let b = secret.as_bytes();
    let mut all: Vec<Vec<u8>> = vec![b.to_vec()];
    for e in [&STANDARD, &STANDARD_NO_PAD, &URL_SAFE, &URL_SAFE_NO_PAD] {
        all.push(e.encode(b).into_bytes());
    }
    all.push(percent_encoding::utf8_percent_encode(secret, percent_encoding::NON_ALPHANUMERIC).to_string().into_bytes());
    // Longest first, so a padded spelling is replaced whole before its unpadded prefix.
    all.sort_by_key(|s| std::cmp::Reverse(s.len()));
    all.dedup();
    all
}

/// `bytes` with every spelling of every secret replaced by [`REDACTED`].
pub fn redact(bytes: &[u8], secrets: &[String]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    for secret in secrets {
        for s in spellings(secret) {
            if s.is_empty() {
                continue;
            }
            out = replace_all(&out, &s, REDACTED.as_bytes());
        }
    }
    out
}

fn replace_all(haystack: &[u8], needle: &[u8], with: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(haystack.len());
    let mut i = 0;
    while i < haystack.len() {
        if haystack[i..].starts_with(needle) {
            out.extend_from_slice(with);
            i += needle.len();
        } else {
            out.push(haystack[i]);
            i += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lookup(name: &str) -> Option<String> {
        (name == "KEY").then(|| "s3cr3t/v4lue+x".to_string())
    }

    #[test]
    fn a_secret_goes_only_into_an_authentication_header() {
        let granted = vec!["KEY".to_string()];
        let h = |n: &str, v: &str| vec![(n.to_string(), v.to_string())];
        let (out, used) = substitute(&h("Authorization", "Bearer {{secret:KEY}}"), &granted, lookup).expect("allowed");
        assert_eq!(out, h("Authorization", "Bearer s3cr3t/v4lue+x"));
        assert_eq!(used, vec!["s3cr3t/v4lue+x".to_string()]);
        for name in ["x-echo", "Host", "user-agent", "cookie"] {
            let e = substitute(&h(name, "{{secret:KEY}}"), &granted, lookup).unwrap_err();
            assert!(matches!(&e, Refusal::Capability(c) if c.contains(name) && c.contains("authorization")), "{e:?}");
        }
        assert!(
            matches!(substitute(&h("x-api-key", "{{secret:OTHER}}"), &granted, lookup), Err(Refusal::Capability(c)) if c.contains("OTHER"))
        );
        assert_eq!(substitute(&h("api-key", "{{secret:KEY}}"), &["KEY".into()], |_| None), Err(Refusal::Unset("KEY".into())));
        // The guest's Host and hop-by-hop headers are dropped: the host sets them.
        let (out, _) = substitute(
            &[("Host".into(), "evil".into()), ("Connection".into(), "x".into()), ("accept".into(), "*/*".into())],
            &granted,
            lookup,
        )
        .expect("allowed");
        assert_eq!(out, h("accept", "*/*"));
    }

    #[test]
    fn every_spelling_of_a_secret_is_redacted() {
        use base64::engine::general_purpose::{STANDARD, URL_SAFE_NO_PAD};
        let s = "s3cr3t/v4lue+x";
        let body = format!(
            "raw {s} b64 {} url64 {} pct {} end",
            STANDARD.encode(s),
            URL_SAFE_NO_PAD.encode(s),
            percent_encoding::utf8_percent_encode(s, percent_encoding::NON_ALPHANUMERIC)
        );
        let out = String::from_utf8(redact(body.as_bytes(), &[s.to_string()])).expect("utf8");
        assert_eq!(out, "raw [redacted] b64 [redacted] url64 [redacted] pct [redacted] end");
        assert_eq!(redact(b"nothing here", &[s.to_string()]), b"nothing here");
    }
}
