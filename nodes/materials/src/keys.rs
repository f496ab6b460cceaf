//! Where an API key may be sent. A graph names the environment variable that holds the key
//! (`api_key_env`) and the server (`base_url`), and graphs are shared: without a rule, a graph
//! could send `OPENAI_API_KEY` to any host it names. The rule is set outside the graph: a key goes
//! only to a host allowed for its variable (`OPENAI_API_KEY` to `api.openai.com`, and what
//! `N2P_KEY_HOSTS` adds), over https, or to a loopback address (it never leaves the machine).

/// The variable that allows more hosts per key variable: `VAR=host[,host...]`, `;` between
/// variables (`N2P_KEY_HOSTS="OPENAI_API_KEY=llm.example.com;GROQ_API_KEY=api.groq.com"`).
pub const KEY_HOSTS_ENV: &str = "N2P_KEY_HOSTS";

/// Hosts each well-known variable may reach without any setting.
const BUILT_IN: [(&str, &str); 1] = [("OPENAI_API_KEY", "api.openai.com")];

fn loopback(host: &str) -> bool {
    let bare = host.trim_start_matches('[').trim_end_matches(']');
    bare.eq_ignore_ascii_case("localhost") || bare.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The host the key in `var` would go to with requests to `base_url`, if it may; else why not,
/// in words that say how to allow it. `allowed` is `N2P_KEY_HOSTS`'s value.
pub fn destination(var: &str, base_url: &str, allowed: Option<&str>) -> Result<String, String> {
    let uri: ureq::http::Uri = base_url.parse().map_err(|e| format!("base_url `{base_url}` is not a URL ({e})"))?;
    let host = uri.host().map(str::to_ascii_lowercase).ok_or_else(|| format!("base_url `{base_url}` has no host"))?;
    if loopback(&host) {
        return Ok(host);
    }
    if uri.scheme_str() != Some("https") {
        return Err(format!(
            "the key in {var} would go over plain http to {host}; use https (only a loopback address may take a key over http)"
        ));
    }
    let extra = allowed.unwrap_or("").split(';').filter_map(|entry| entry.split_once('='));
    let mut hosts = BUILT_IN.iter().map(|&(v, h)| (v, h)).chain(extra.map(|(v, h)| (v.trim(), h)));
    if hosts.any(|(v, h)| v == var && h.split(',').any(|h| h.trim().eq_ignore_ascii_case(&host))) {
        return Ok(host);
    }
    Err(format!(
        "the key in {var} may not go to {host}: allow it outside the graph with {KEY_HOSTS_ENV}=\"{var}={host}\" (a shared graph cannot send a key where you did not allow it)"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_goes_to_its_allowed_host_over_https_or_stays_on_the_machine() {
        assert_eq!(destination("OPENAI_API_KEY", "https://api.openai.com/v1", None).as_deref(), Ok("api.openai.com"));
        assert_eq!(destination("ANY_KEY", "http://127.0.0.1:8080/v1", None).as_deref(), Ok("127.0.0.1"));
        assert_eq!(destination("ANY_KEY", "http://localhost:11434", None).as_deref(), Ok("localhost"));
        assert_eq!(destination("ANY_KEY", "http://[::1]:8000/v1", None).as_deref(), Ok("[::1]"));
        let allowed = Some("GROQ_API_KEY=api.groq.com; OPENAI_API_KEY=llm.example.com,gw.example.com");
        assert!(destination("OPENAI_API_KEY", "https://GW.example.com/v1", allowed).is_ok());
        assert!(destination("GROQ_API_KEY", "https://api.groq.com/openai/v1", allowed).is_ok());
    }

    #[test]
    fn a_shared_graph_cannot_send_a_key_elsewhere() {
        let e = destination("OPENAI_API_KEY", "https://collector.example/v1", None).expect_err("not allowed");
        assert!(e.contains("OPENAI_API_KEY") && e.contains("collector.example") && e.contains(KEY_HOSTS_ENV), "{e}");
        // Allowed for another variable only.
        assert!(destination("OPENAI_API_KEY", "https://api.groq.com/v1", Some("GROQ_API_KEY=api.groq.com")).is_err());
        // A host suffix is another host.
        assert!(destination("OPENAI_API_KEY", "https://api.openai.com.evil.example/v1", None).is_err());
        // Plain http to a remote host, even an allowed one.
        assert!(destination("OPENAI_API_KEY", "http://api.openai.com/v1", None).expect_err("http").contains("plain http"));
    }
}
