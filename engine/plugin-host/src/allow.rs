//! URL prefixes for a provider's HTTP: what a manifest declares, what a user grants, and the
//! check of every request against their intersection.
//!
//! A prefix is parsed as a URL and compared by parts, never as a string: the scheme (http or
//! https), the host and the port exactly (the `url` crate normalises case, percent-encoding and
//! IDNA first), and the path as a prefix on a segment boundary, so `https://api.example.com/v1`
//! admits `/v1/messages` but not `/v10`, and no prefix admits `api.example.com.evil.example` or
//! `127.0.0.1:1@evil.example`. A port written `*` (`http://127.0.0.1:*/`) admits any port, for
//! local test servers; `:*` anywhere else is not a wildcard. Requests with credentials in the
//! URL, or another scheme, are refused, and so are paths a server might read otherwise than the
//! check did: a percent-encoded `/`, `\` or `.`, a `;` segment parameter on a dot segment
//! (`..;/admin`), an empty segment inside the path (`//v1/x`). The URL sent is the one checked.

use url::{Host, Url};

#[derive(Debug, Clone, PartialEq, Eq)]
enum Port {
    Any,
    Is(u16),
}

/// One parsed URL prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UrlPrefix {
    scheme: String,
    host: Host<String>,
    port: Port,
    /// Path segments, without empty ones (a trailing slash changes nothing).
    path: Vec<String>,
}

fn segments(url: &Url) -> Vec<String> {
    url.path_segments().map(|s| s.filter(|p| !p.is_empty()).map(String::from).collect()).unwrap_or_default()
}

fn http_scheme(url: &Url) -> Result<(), String> {
    match url.scheme() {
        "http" | "https" => Ok(()),
        other => Err(format!("scheme `{other}` is not http or https")),
    }
}

fn no_userinfo(url: &Url) -> Result<(), String> {
    if url.username().is_empty() && url.password().is_none() { Ok(()) } else { Err("credentials (user@) in a URL are not allowed".into()) }
}

impl UrlPrefix {
    pub fn parse(text: &str) -> Result<Self, String> {
        let fail = |why: String| {
            format!("`{text}` is not a URL prefix ({why}); write one like https://api.example.com/v1/ or http://127.0.0.1:*/")
        };
        // `host:*` means any port; the url crate knows no such port, so it is cut out first.
        let authority_end = text.find("://").map(|i| i + 3).map(|start| text[start..].find('/').map_or(text.len(), |e| start + e));
        if authority_end.is_some_and(|e| text[..e].ends_with(':')) {
            return Err(fail("an empty port: write the port, or :* for any port".into()));
        }
        // Only as the port: right after the host, at the end of the authority.
        let (spelled, any_port) = match (text.find(":*"), authority_end) {
            (Some(i), Some(end)) if i + 2 == end => (format!("{}{}", &text[..i], &text[i + 2..]), true),
            (Some(_), _) => return Err(fail("`:*` means any port, right after the host, and nowhere else".into())),
            (None, _) => (text.to_string(), false),
        };
        let url = Url::parse(&spelled).map_err(|e| fail(e.to_string()))?;
        http_scheme(&url).map_err(fail)?;
        no_userinfo(&url).map_err(fail)?;
        let host = url.host().ok_or_else(|| fail("no host".into()))?.to_owned();
        if url.query().is_some() || url.fragment().is_some() {
            return Err(fail("a prefix has no query or fragment".into()));
        }
        let port = if any_port { Port::Any } else { Port::Is(url.port_or_known_default().unwrap_or(0)) };
        Ok(Self { scheme: url.scheme().to_string(), host, port, path: segments(&url) })
    }

    fn admits(&self, url: &Url) -> bool {
        let port_ok = match self.port {
            Port::Any => true,
            Port::Is(p) => url.port_or_known_default() == Some(p),
        };
        let path = segments(url);
        url.scheme() == self.scheme
            && url.host().map(|h| h.to_owned()).as_ref() == Some(&self.host)
            && port_ok
            && path.starts_with(&self.path)
    }

    /// What both prefixes admit, if anything: a declared prefix narrowed by a grant (or the
    /// other way round).
    pub fn intersect(&self, other: &UrlPrefix) -> Option<UrlPrefix> {
        if self.scheme != other.scheme || self.host != other.host {
            return None;
        }
        let port = match (&self.port, &other.port) {
            (Port::Any, p) | (p, Port::Any) => p.clone(),
            (Port::Is(a), Port::Is(b)) if a == b => Port::Is(*a),
            _ => return None,
        };
        let path = if self.path.starts_with(&other.path) {
            self.path.clone()
        } else if other.path.starts_with(&self.path) {
            other.path.clone()
        } else {
            return None;
        };
        Some(UrlPrefix { scheme: self.scheme.clone(), host: self.host.clone(), port, path })
    }
}

/// The prefixes a call may reach: every declared prefix narrowed by every grant. A grant that is
/// not a URL prefix is an error (it names the grant); a declared one was checked at load.
pub fn allowed(declared: &[String], granted: &[String]) -> Result<Vec<UrlPrefix>, String> {
    let grants = granted.iter().map(|g| UrlPrefix::parse(g).map_err(|e| format!("allow_http: {e}"))).collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    for d in declared {
        let Ok(d) = UrlPrefix::parse(d) else { continue };
        out.extend(grants.iter().filter_map(|g| d.intersect(g)));
    }
    Ok(out)
}

/// A path a server could resolve otherwise than the parsed segments say.
fn ambiguous_path(url: &Url) -> Option<&'static str> {
    let path = url.path().to_ascii_lowercase();
    if ["%2f", "%5c", "%2e"].iter().any(|e| path.contains(e)) {
        return Some("a percent-encoded `/`, `\\` or `.` in the path");
    }
    let segments: Vec<&str> = url.path_segments().map(|s| s.collect()).unwrap_or_default();
    if segments.iter().any(|s| s.split(';').next().is_some_and(|head| head == "." || head == "..") && s.contains(';')) {
        return Some("a `;` parameter on a dot segment (`..;`)");
    }
    // The last segment may be empty: that is a trailing slash.
    if segments.len() > 1 && segments[..segments.len() - 1].iter().any(|s| s.is_empty()) {
        return Some("an empty segment inside the path (`//`)");
    }
    None
}

/// Whether a request to `url` may leave; `Err` says why not. `Ok` holds the URL to send: the
/// parsed and normalised one the check compared, never the guest's spelling.
pub fn check_request(url: &str, allowed: &[UrlPrefix]) -> Result<Url, String> {
    let parsed = Url::parse(url).map_err(|e| format!("`{url}` is not a URL ({e})"))?;
    http_scheme(&parsed)?;
    no_userinfo(&parsed)?;
    if let Some(why) = ambiguous_path(&parsed) {
        return Err(format!("http to {url} ({why})"));
    }
    if allowed.iter().any(|p| p.admits(&parsed)) {
        Ok(parsed)
    } else {
        Err(format!("http to {url} (not declared in the manifest and granted with allow_http)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allow(declared: &[&str], granted: &[&str]) -> Vec<UrlPrefix> {
        let d: Vec<String> = declared.iter().map(|s| s.to_string()).collect();
        let g: Vec<String> = granted.iter().map(|s| s.to_string()).collect();
        allowed(&d, &g).expect("grants parse")
    }

    fn admitted(prefixes: &[UrlPrefix], url: &str) -> bool {
        check_request(url, prefixes).is_ok()
    }

    #[test]
    fn userinfo_is_refused_even_where_the_host_would_match() {
        let p = allow(&["http://127.0.0.1:*/"], &["http://127.0.0.1:*/"]);
        assert!(!admitted(&p, "http://127.0.0.1:1@evil.example/"), "the host of this URL is evil.example");
        assert!(check_request("http://user:pw@127.0.0.1:8080/", &p).expect_err("userinfo").contains("credentials"));
        assert!(admitted(&p, "http://127.0.0.1:8080/v1/messages"));
    }

    #[test]
    fn a_host_suffix_is_another_host() {
        let p = allow(&["https://api.example.com"], &["https://api.example.com"]);
        assert!(admitted(&p, "https://api.example.com/v1"));
        assert!(!admitted(&p, "https://api.example.com.evil.example/"));
        assert!(!admitted(&p, "https://evilapi.example.com/"));
    }

    #[test]
    fn the_port_must_match_unless_any_port_is_declared_and_granted() {
        let p = allow(&["https://api.example.com/"], &["https://api.example.com/"]);
        assert!(admitted(&p, "https://api.example.com:443/x"), "the default port is the port");
        assert!(!admitted(&p, "https://api.example.com:8443/x"));
        let local = allow(&["http://127.0.0.1:*/"], &["http://127.0.0.1:9000/"]);
        assert!(admitted(&local, "http://127.0.0.1:9000/x"));
        assert!(!admitted(&local, "http://127.0.0.1:9001/x"), "the grant narrows any port to one");
    }

    #[test]
    fn a_path_prefix_ends_on_a_segment_boundary() {
        let p = allow(&["https://api.example.com/v1"], &["https://api.example.com/"]);
        assert!(admitted(&p, "https://api.example.com/v1"));
        assert!(admitted(&p, "https://api.example.com/v1/messages"));
        assert!(!admitted(&p, "https://api.example.com/v10/messages"));
        assert!(!admitted(&p, "https://api.example.com/v2"));
        assert!(!admitted(&p, "https://api.example.com/v1/../admin"), "dot segments are resolved before comparing");
    }

    #[test]
    fn case_and_percent_encoding_are_normalised_before_comparing() {
        let p = allow(&["HTTPS://API.Example.COM/v1/"], &["https://api.example.com/"]);
        assert!(admitted(&p, "https://api.example.com/v1/x"));
        assert!(admitted(&p, "HTTPS://Api.Example.Com/v1/x"));
        assert!(admitted(&p, "https://api%2Eexample%2Ecom/v1/x"), "a percent-encoded dot is a dot");
        assert!(!admitted(&p, "https://api%2Eexample%2Ecom%2Eevil%2Eexample/v1/x"));
    }

    /// Regression (issue 28): the check parsed the URL but the raw `req.url` was sent, so a
    /// server could resolve `%2f`, `..;` or `//` past the prefix the check compared.
    #[test]
    fn paths_a_server_could_read_another_way_are_refused() {
        let p = allow(&["https://api.example.com/v1"], &["https://api.example.com/"]);
        for url in [
            "https://api.example.com/v1/..%2fadmin",
            "https://api.example.com/v1/%2e%2e/admin",
            "https://api.example.com/v1/..%5cadmin",
            "https://api.example.com/v1/..;/admin",
            "https://api.example.com/v1/.;/x",
            "https://api.example.com//v1/x",
            "https://api.example.com/v1//x",
        ] {
            assert!(!admitted(&p, url), "{url}");
        }
        assert!(admitted(&p, "https://api.example.com/v1/"), "a trailing slash is not an empty segment");
        assert!(admitted(&p, "https://api.example.com/v1/x;v=2"), "a parameter on an ordinary segment is the server's business");
        // What is sent is what was checked: normalised, dot segments resolved.
        let sent = check_request("HTTPS://API.example.com:443/v1/a/../b", &p).expect("admitted");
        assert_eq!(sent.as_str(), "https://api.example.com/v1/b");
    }

    #[test]
    fn any_port_is_only_a_port() {
        assert!(UrlPrefix::parse("http://127.0.0.1:*/").is_ok());
        assert!(UrlPrefix::parse("http://127.0.0.1:*").is_ok());
        for text in ["http://127.0.0.1/:*/", "http://127.0.0.1/v1:*", "http://a:*.example/"] {
            assert!(UrlPrefix::parse(text).expect_err(text).contains("any port"), "{text}");
        }
    }

    #[test]
    fn other_schemes_and_undeclared_grants_admit_nothing() {
        let p = allow(&["https://api.example.com/"], &["https://api.example.com/"]);
        assert!(check_request("file:///etc/passwd", &p).is_err());
        assert!(check_request("ftp://api.example.com/", &p).is_err());
        assert!(!admitted(&p, "http://api.example.com/"), "http is not https");
        // A grant wider than the declaration gives only the declaration; a grant of another
        // host gives nothing.
        let narrow = allow(&["https://api.example.com/v1/"], &["https://api.example.com/"]);
        assert!(!admitted(&narrow, "https://api.example.com/v2"));
        assert!(allow(&["https://api.example.com/"], &["https://other.example/"]).is_empty());
        assert!(allowed(&["https://a.example/".into()], &["not a url".into()]).expect_err("bad grant").contains("allow_http"));
        assert!(UrlPrefix::parse("http://127.0.0.1:").expect_err("empty port").contains(":* for any port"));
        assert!(UrlPrefix::parse("https://api.example.com/?q=1").is_err());
    }
}
