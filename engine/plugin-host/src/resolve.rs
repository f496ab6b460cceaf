//! Name resolution for a provider's requests: the allow-list compares host names, so the address
//! a name resolves to is checked too, once, and the connection goes to the address checked (the
//! resolver hands ureq the addresses it approved; there is no second lookup to rebind).
//!
//! A name must resolve to public addresses only: loopback, private, link-local (the cloud
//! metadata service at 169.254.169.254), unique-local, shared, multicast and unspecified ones are
//! refused. To reach one, the grant names it: a literal address (`http://127.0.0.1:*/`, then that
//! address is the user's choice) or `localhost`, which must then resolve to loopback only.

use std::net::{IpAddr, Ipv4Addr};
use std::sync::{Arc, Mutex};

use ureq::config::Config;
use ureq::http::Uri;
use ureq::unversioned::resolver::{DefaultResolver, ResolvedSocketAddrs, Resolver};
use ureq::unversioned::transport::NextTimeout;
use url::Host;

/// Why an address is not public, if it is not.
fn special(ip: IpAddr) -> Option<&'static str> {
    match ip {
        IpAddr::V4(v4) => special_v4(v4),
        IpAddr::V6(v6) => {
            // An IPv4 address inside IPv6 (mapped, or NAT64) is that address.
            if let Some(v4) = v6.to_ipv4_mapped() {
                return special_v4(v4);
            }
            let s = v6.segments();
            if s[0] == 0x64 && s[1] == 0xff9b && s[2..6] == [0, 0, 0, 0] {
                return special_v4(Ipv4Addr::new((s[6] >> 8) as u8, s[6] as u8, (s[7] >> 8) as u8, s[7] as u8));
            }
            if v6.is_loopback() {
                Some("loopback")
            } else if v6.is_unspecified() {
                Some("unspecified")
            } else if v6.is_multicast() {
                Some("multicast")
            } else if s[0] & 0xfe00 == 0xfc00 {
                Some("unique-local")
            } else if s[0] & 0xffc0 == 0xfe80 {
                Some("link-local")
            } else {
                None
            }
        }
    }
}

fn special_v4(v4: Ipv4Addr) -> Option<&'static str> {
    let o = v4.octets();
    if v4.is_loopback() {
        Some("loopback")
    } else if v4.is_private() {
        Some("private")
    } else if v4.is_link_local() {
        Some("link-local (the cloud metadata service lives there)")
    } else if o[0] == 0 {
        Some("unspecified")
    } else if o[0] == 100 && o[1] & 0xc0 == 64 {
        Some("shared (carrier-grade NAT)")
    } else if v4.is_multicast() || v4.is_broadcast() || o[0] >= 240 {
        Some("multicast or reserved")
    } else {
        None
    }
}

/// Whether a request to `host` may go to `addresses`; `Err` says why not.
pub(crate) fn admissible(host: &Host<String>, addresses: &[IpAddr]) -> Result<(), String> {
    match host {
        // The grant named this address itself.
        Host::Ipv4(_) | Host::Ipv6(_) => Ok(()),
        Host::Domain(name) if name.eq_ignore_ascii_case("localhost") => match addresses.iter().find(|ip| !ip.is_loopback()) {
            Some(ip) => Err(format!("`localhost` resolves to {ip}, which is not a loopback address")),
            None => Ok(()),
        },
        Host::Domain(name) => match addresses.iter().find_map(|&ip| special(ip).map(|kind| (ip, kind))) {
            Some((ip, kind)) => Err(format!("{name} resolves to {ip}, a {kind} address; to reach it, grant the address itself")),
            None => Ok(()),
        },
    }
}

/// ureq's resolver, then [`admissible`]; a refusal is kept for the host to report.
#[derive(Debug)]
pub(crate) struct CheckedResolver {
    pub host: Host<String>,
    pub refusal: Arc<Mutex<Option<String>>>,
}

impl Resolver for CheckedResolver {
    fn resolve(&self, uri: &Uri, config: &Config, timeout: NextTimeout) -> Result<ResolvedSocketAddrs, ureq::Error> {
        let addresses = DefaultResolver::default().resolve(uri, config, timeout)?;
        let ips: Vec<IpAddr> = addresses.iter().map(|a| a.ip()).collect();
        if let Err(why) = admissible(&self.host, &ips) {
            if let Ok(mut r) = self.refusal.lock() {
                *r = Some(why.clone());
            }
            return Err(ureq::Error::Io(std::io::Error::new(std::io::ErrorKind::PermissionDenied, why)));
        }
        Ok(addresses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::Ipv6Addr;

    fn domain(name: &str) -> Host<String> {
        Host::Domain(name.into())
    }

    fn ips(list: &[&str]) -> Vec<IpAddr> {
        list.iter().map(|s| s.parse().expect("an address")).collect()
    }

    #[test]
    fn a_name_that_resolves_inside_is_refused() {
        for inside in [
            "127.0.0.1",
            "10.1.2.3",
            "172.16.0.9",
            "192.168.1.1",
            "169.254.169.254",
            "100.64.0.1",
            "0.0.0.0",
            "::1",
            "fd00::1",
            "fe80::1",
            "::ffff:127.0.0.1",
            "64:ff9b::a9fe:a9fe",
        ] {
            let e = admissible(&domain("api.example.com"), &ips(&["93.184.216.34", inside])).expect_err(inside);
            assert!(e.contains("api.example.com") && e.contains("grant the address itself"), "{e}");
        }
        assert!(admissible(&domain("api.example.com"), &ips(&["93.184.216.34", "2606:2800:220:1::1"])).is_ok());
    }

    #[test]
    fn localhost_must_be_loopback_and_a_literal_address_is_the_users_choice() {
        assert!(admissible(&domain("localhost"), &ips(&["127.0.0.1", "::1"])).is_ok());
        assert!(admissible(&domain("LOCALHOST"), &ips(&["10.0.0.5"])).expect_err("rebound").contains("not a loopback"));
        assert!(admissible(&Host::Ipv4(Ipv4Addr::LOCALHOST), &ips(&["127.0.0.1"])).is_ok());
        assert!(admissible(&Host::Ipv6(Ipv6Addr::LOCALHOST), &ips(&["::1"])).is_ok());
    }
}
