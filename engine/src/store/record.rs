//! How an action record is stored, so that builds of different versions can share one bucket
//! and a fleet can refuse records nobody in it wrote.
//!
//! ```text
//! n2p-action/2 check=<blake3 of the body, lowercase hex> [mac=<keyed blake3 of the body>]\n
//! <the record as pretty JSON>
//! ```
//!
//! The first line is the stable part: every later format keeps `n2p-action/N check=...`, so a
//! reader can always tell damage (the body does not hash to its check) from a record another
//! build wrote (a format it does not know, or a body it cannot parse). Only damage is removed;
//! another build's record is skipped and counted. Readers ignore fields they do not know, so a
//! build that adds a field stays readable by the builds before it.

use super::ActionRecord;
use crate::Digest;

/// The format this build writes.
pub const RECORD_FORMAT: u32 = 2;
const MAGIC: &str = "n2p-action/";

/// The secret a fleet shares to sign the action records it writes to a bucket; when a reader
/// has one, a record without a valid signature is refused. Derived from the secret's text, so
/// any length of secret gives a full-strength key.
#[derive(Clone)]
pub struct RecordKey([u8; 32]);

impl RecordKey {
    /// The shortest secret accepted, in bytes.
    pub const MIN_SECRET: usize = 16;

    pub fn from_secret(secret: &str) -> Option<Self> {
        (secret.len() >= Self::MIN_SECRET).then(|| Self(blake3::derive_key("n2p 2026-12 action record signature", secret.as_bytes())))
    }

    fn mac(&self, body: &[u8]) -> String {
        Digest(*blake3::keyed_hash(&self.0, body).as_bytes()).hex()
    }
}

impl std::fmt::Debug for RecordKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RecordKey(..)")
    }
}

/// Why stored bytes gave no record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// The bytes do not match their own check: damage, safe to remove.
    #[error("damaged: {0}")]
    Damaged(String),
    /// Intact, but written by a build that this one cannot read (a newer format, or fields it
    /// lacks): skipped, never removed, since that build still reads it.
    #[error("written by another n2p version: {0}")]
    Foreign(String),
    /// Intact, but not signed with the fleet's key (see `N2P_CACHE_SECRET`): refused.
    #[error("not signed by this fleet: {0}")]
    Unsigned(String),
}

/// The stored bytes of a record body in `format`, with its check and, given a key, its
/// signature. Public so that tests can write what another build would.
pub fn frame(format: u32, body: &[u8], key: Option<&RecordKey>) -> Vec<u8> {
    let mut head = format!("{MAGIC}{format} check={}", Digest::of(body).hex());
    if let Some(key) = key {
        head.push_str(&format!(" mac={}", key.mac(body)));
    }
    head.push('\n');
    let mut out = head.into_bytes();
    out.extend_from_slice(body);
    out
}

impl ActionRecord {
    /// The bytes a backend stores, signed when a key is given.
    pub fn seal(&self, key: Option<&RecordKey>) -> Result<Vec<u8>, serde_json::Error> {
        Ok(frame(RECORD_FORMAT, &serde_json::to_vec_pretty(self)?, key))
    }

    /// The bytes a backend stores, unsigned.
    pub fn encode(&self) -> Result<Vec<u8>, serde_json::Error> {
        self.seal(None)
    }

    /// The record in `bytes` if they are intact, readable by this build, name `key`, and carry
    /// a valid signature when `signer` is given; else why not.
    pub fn open(bytes: &[u8], key: &Digest, signer: Option<&RecordKey>) -> Result<ActionRecord, RecordError> {
        let Some(rest) = bytes.strip_prefix(MAGIC.as_bytes()) else {
            return legacy(bytes, key, signer);
        };
        let damaged = |why: &str| RecordError::Damaged(why.to_string());
        let newline = rest.iter().position(|&b| b == b'\n').ok_or_else(|| damaged("its first line never ends"))?;
        let (head, body) = (&rest[..newline], &rest[newline + 1..]);
        let head = std::str::from_utf8(head).map_err(|_| damaged("its first line is not text"))?;
        let mut words = head.split(' ');
        let format = words.next().unwrap_or_default();
        // Exactly the digits a writer prints: a flipped bit must not parse to the same number.
        let format_number: u32 =
            format.parse().ok().filter(|n: &u32| n.to_string() == format).ok_or_else(|| damaged("no format number"))?;
        let check = words.next().and_then(|w| w.strip_prefix("check=")).ok_or_else(|| damaged("no check"))?;
        // Compared as text, so an upper-case digit (one flipped bit) is damage too.
        if check != Digest::of(body).hex() {
            return Err(damaged("its content does not match its check digest"));
        }
        if format_number != RECORD_FORMAT {
            return Err(RecordError::Foreign(format!("record format {format_number}, this build reads {RECORD_FORMAT}")));
        }
        let mac = match words.next() {
            None => None,
            Some(w) => Some(w.strip_prefix("mac=").ok_or_else(|| damaged("an unknown word in its first line"))?),
        };
        if words.next().is_some() {
            return Err(damaged("an unknown word in its first line"));
        }
        if let Some(signer) = signer {
            match mac {
                None => return Err(RecordError::Unsigned("it has no signature".into())),
                Some(mac) if mac != signer.mac(body) => {
                    return Err(RecordError::Unsigned("its signature does not match the fleet's key".into()));
                }
                Some(_) => {}
            }
        } else if mac.is_some_and(|m| m.len() != 64 || m.bytes().any(|b| !matches!(b, b'0'..=b'9' | b'a'..=b'f'))) {
            return Err(damaged("a malformed signature"));
        }
        let rec: ActionRecord =
            serde_json::from_slice(body).map_err(|e| RecordError::Foreign(format!("this build cannot read it ({e})")))?;
        if rec.key != *key || rec.components.key() != *key {
            // Intact bytes under another key's name: nobody's damage to clean up, and no hit.
            return Err(RecordError::Foreign("it does not match its key".into()));
        }
        Ok(rec)
    }

    /// The record the bytes hold, unchecked, for bookkeeping that must not fail on another
    /// version's record (garbage collection reads which blobs a record names).
    pub fn peek(bytes: &[u8]) -> Option<ActionRecord> {
        let body = match bytes.strip_prefix(MAGIC.as_bytes()) {
            Some(rest) => &rest[rest.iter().position(|&b| b == b'\n')? + 1..],
            None => bytes,
        };
        serde_json::from_slice(body).ok()
    }

    /// [`ActionRecord::open`] without a fleet key, with the reason in words.
    pub fn decode(bytes: &[u8], key: &Digest) -> Result<ActionRecord, String> {
        Self::open(bytes, key, None).map_err(|e| e.to_string())
    }
}

/// The JSON builds before format 2 wrote: the record and a check over its compact encoding.
#[derive(serde::Serialize, serde::Deserialize)]
struct LegacySealed<'a> {
    #[serde(flatten)]
    record: std::borrow::Cow<'a, ActionRecord>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    check: Option<Digest>,
}

/// A record as builds before format 2 wrote it: JSON with an optional `"check"` field over this
/// build's re-encoding, so only the exact bytes this build would write are accepted. Anything
/// else may be another build's (its fields differ), so it is skipped, not removed.
fn legacy(bytes: &[u8], key: &Digest, signer: Option<&RecordKey>) -> Result<ActionRecord, RecordError> {
    let foreign = |why: String| RecordError::Foreign(format!("an unversioned record {why}"));
    // No build writes anything but JSON without the first line.
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| RecordError::Damaged(format!("unreadable ({e})")))?;
    let sealed: LegacySealed<'static> = serde_json::from_value(value).map_err(|e| foreign(format!("this build cannot read ({e})")))?;
    if signer.is_some() {
        return Err(RecordError::Unsigned("it is from before records were signed".into()));
    }
    let check = sealed.check;
    let rec = sealed.record.into_owned();
    if rec.key != *key || rec.components.key() != *key {
        return Err(foreign("that does not match its key".into()));
    }
    let plain = serde_json::to_vec_pretty(&rec).map_err(|e| foreign(e.to_string()))?;
    let canonical = match check {
        None => plain,
        Some(check) => {
            let compact = serde_json::to_vec(&rec).map_err(|e| foreign(e.to_string()))?;
            if Digest::of(&compact) != check {
                return Err(foreign("whose content does not match its check digest".into()));
            }
            serde_json::to_vec_pretty(&LegacySealed { record: std::borrow::Cow::Borrowed(&rec), check: Some(check) })
                .map_err(|e| foreign(e.to_string()))?
        }
    };
    if canonical != bytes {
        return Err(foreign("whose bytes differ from the record they encode".into()));
    }
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::key::KeyComponents;
    use crate::schema::{ArtifactType, Determinism, NodeSchema};
    use crate::store::OutputRecord;

    fn record() -> ActionRecord {
        let comps = KeyComponents::new(&NodeSchema::new("k", 1, ""), &BTreeMap::new(), BTreeMap::new());
        ActionRecord {
            key: comps.key(),
            components: comps,
            determinism: Determinism::Recorded,
            outputs: BTreeMap::from([("out".into(), OutputRecord { digest: Digest::of(b"x"), ty: ArtifactType::known("text"), size: 1 })]),
            duration_ms: 1234,
            notes: vec!["caf\u{e9} 1e5".into()],
        }
    }

    fn body_with(rec: &ActionRecord, field: &str, value: serde_json::Value) -> Vec<u8> {
        let mut v = serde_json::to_value(rec).expect("value");
        v.as_object_mut().expect("object").insert(field.into(), value);
        serde_json::to_vec_pretty(&v).expect("body")
    }

    #[test]
    fn a_field_another_build_added_is_read_and_a_newer_format_is_skipped_not_damage() {
        let rec = record();
        let added = frame(RECORD_FORMAT, &body_with(&rec, "host", "build-b".into()), None);
        assert_eq!(ActionRecord::open(&added, &rec.key, None), Ok(rec.clone()));
        let newer = frame(RECORD_FORMAT + 1, &serde_json::to_vec(&rec).expect("body"), None);
        assert!(matches!(ActionRecord::open(&newer, &rec.key, None), Err(RecordError::Foreign(_))));
        // A body this build cannot parse (a field it needs is gone) is another build's, not damage.
        let mut v = serde_json::to_value(&rec).expect("value");
        v.as_object_mut().expect("object").remove("determinism");
        let lacking = frame(RECORD_FORMAT, &serde_json::to_vec(&v).expect("body"), None);
        assert!(matches!(ActionRecord::open(&lacking, &rec.key, None), Err(RecordError::Foreign(_))));
        let mut flipped = added.clone();
        let last = flipped.len() - 3;
        flipped[last] ^= 1;
        assert!(matches!(ActionRecord::open(&flipped, &rec.key, None), Err(RecordError::Damaged(_))));
    }

    #[test]
    fn a_fleet_key_refuses_unsigned_and_forged_records() {
        let rec = record();
        let fleet = RecordKey::from_secret("a fleet secret of some length").expect("long enough");
        let other = RecordKey::from_secret("somebody else's secret text").expect("long enough");
        assert!(RecordKey::from_secret("short").is_none());
        let signed = rec.seal(Some(&fleet)).expect("seal");
        assert_eq!(ActionRecord::open(&signed, &rec.key, Some(&fleet)), Ok(rec.clone()));
        assert_eq!(ActionRecord::open(&signed, &rec.key, None), Ok(rec.clone()), "a reader without the key still reads it");
        let unsigned = rec.encode().expect("encode");
        assert!(matches!(ActionRecord::open(&unsigned, &rec.key, Some(&fleet)), Err(RecordError::Unsigned(_))));
        let forged = rec.seal(Some(&other)).expect("seal");
        assert!(matches!(ActionRecord::open(&forged, &rec.key, Some(&fleet)), Err(RecordError::Unsigned(_))));
        // A signed record whose outputs were changed afterwards, check recomputed: still refused.
        let mut changed = rec.clone();
        changed.outputs.get_mut("out").expect("out").digest = Digest::of(b"forged");
        let body = serde_json::to_vec_pretty(&changed).expect("body");
        let mut spliced = frame(RECORD_FORMAT, &body, None);
        let head_end = spliced.iter().position(|&b| b == b'\n').expect("line");
        let mac = String::from_utf8(signed[..signed.iter().position(|&b| b == b'\n').expect("line")].to_vec()).expect("text");
        let mac = mac.rsplit(' ').next().expect("mac").to_string();
        spliced.splice(head_end..head_end, format!(" {mac}").into_bytes());
        assert!(matches!(ActionRecord::open(&spliced, &rec.key, Some(&fleet)), Err(RecordError::Unsigned(_))));
    }

    #[test]
    fn a_record_from_before_formats_still_loads() {
        let rec = record();
        let plain = serde_json::to_vec_pretty(&rec).expect("plain");
        assert_eq!(ActionRecord::open(&plain, &rec.key, None), Ok(rec.clone()));
        let check = Some(Digest::of(&serde_json::to_vec(&rec).expect("compact")));
        let checked = serde_json::to_vec_pretty(&LegacySealed { record: std::borrow::Cow::Borrowed(&rec), check }).expect("checked");
        assert_eq!(ActionRecord::open(&checked, &rec.key, None), Ok(rec.clone()));
        assert!(matches!(ActionRecord::open(b"{ truncated", &rec.key, None), Err(RecordError::Damaged(_))));
        assert!(matches!(
            ActionRecord::open(&checked, &rec.key, Some(&RecordKey::from_secret("a fleet secret of some length").expect("key"))),
            Err(RecordError::Unsigned(_))
        ));
    }
}
