//! `object_store` errors turned into the cache's own: each failure a user can act on gets its
//! own variant (and the CLI its exit code), without repeating request headers or credentials.

use n2p_engine::store::StoreError;
use object_store::client::{HttpError, HttpErrorKind};

/// What went wrong with a request to the bucket at `location`.
pub fn classify(location: &str, bucket: &str, timeout_s: u64, e: &object_store::Error) -> StoreError {
    let location = location.to_string();
    let mut http_kind = None;
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        if let Some(h) = c.downcast_ref::<HttpError>() {
            http_kind = Some(h.kind());
        }
        cause = c.source();
    }
    // The request error type that holds the status is private to object_store; its message
    // ("... status code: 404 Not Found: <body>") is what it offers.
    let body = e.to_string();
    let status = body.split_once("status code: ").and_then(|(_, rest)| rest.get(..3)).and_then(|code| code.parse::<u16>().ok());
    let detail = short_detail(e, status, &body);
    if body.contains("NoSuchBucket") {
        return StoreError::MissingBucket { location, bucket: bucket.to_string() };
    }
    match (e, status, http_kind) {
        (object_store::Error::PermissionDenied { .. } | object_store::Error::Unauthenticated { .. }, _, _) | (_, Some(401 | 403), _) => {
            StoreError::Denied { location, detail }
        }
        (_, _, Some(HttpErrorKind::Timeout)) => StoreError::Timeout { location, seconds: timeout_s, detail },
        (_, None, Some(HttpErrorKind::Connect | HttpErrorKind::Request | HttpErrorKind::Interrupted)) => {
            StoreError::Unreachable { location, detail }
        }
        _ => StoreError::Remote { location, detail },
    }
}

/// The status and the service's own error code (`<Code>...</Code>` in S3's XML), or the error's
/// first line: enough to act on, and no request dump.
fn short_detail(e: &object_store::Error, status: Option<u16>, body: &str) -> String {
    let code = body.split_once("<Code>").and_then(|(_, rest)| rest.split_once("</Code>")).map(|(c, _)| c.to_string());
    match (status, code) {
        (Some(s), Some(c)) => format!("HTTP {s}: {c}"),
        (Some(s), None) => format!("HTTP {s}"),
        _ => {
            let mut text = e.to_string();
            let mut cause = std::error::Error::source(e);
            while let Some(c) = cause {
                text = c.to_string();
                cause = c.source();
            }
            text.lines().next().unwrap_or_default().chars().take(200).collect()
        }
    }
}
