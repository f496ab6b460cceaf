//! The container the bulk-data formats share, and f32 sections.

use serde::{Deserialize, Serialize};

use n2p_engine::NodeError;

/// A container for artifacts with bulk data: a JSON header and named binary sections.
///
/// ```text
/// b"N2PBNDL1" | u64 header length | header JSON | u64 section count |
///   per section: u64 name length | name | u64 data length | data        (all little-endian)
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bundle {
    pub header: Vec<u8>,
    pub sections: Vec<(String, Vec<u8>)>,
}

const BUNDLE_MAGIC: &[u8; 8] = b"N2PBNDL1";

impl Bundle {
    pub fn new<T: Serialize>(header: &T) -> Result<Self, NodeError> {
        let header = serde_json::to_vec(header).map_err(|e| NodeError::failed(format!("serialising an artifact header: {e}")))?;
        Ok(Self { header, sections: Vec::new() })
    }

    pub fn push(&mut self, name: impl Into<String>, data: Vec<u8>) {
        self.sections.push((name.into(), data));
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let total: usize = 24 + self.header.len() + self.sections.iter().map(|(n, d)| 16 + n.len() + d.len()).sum::<usize>();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(BUNDLE_MAGIC);
        out.extend_from_slice(&(self.header.len() as u64).to_le_bytes());
        out.extend_from_slice(&self.header);
        out.extend_from_slice(&(self.sections.len() as u64).to_le_bytes());
        for (name, data) in &self.sections {
            out.extend_from_slice(&(name.len() as u64).to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&(data.len() as u64).to_le_bytes());
            out.extend_from_slice(data);
        }
        out
    }

    pub fn from_bytes(bytes: &[u8], what: &str) -> Result<Self, NodeError> {
        let bad = |why: &str| NodeError::failed(format!("{what} is not a valid n2p bundle: {why}"));
        let mut r = Reader { bytes, pos: 0 };
        if r.take(8).ok_or_else(|| bad("too short"))? != BUNDLE_MAGIC {
            return Err(bad("wrong magic"));
        }
        let hl = r.u64().ok_or_else(|| bad("truncated header length"))? as usize;
        let header = r.take(hl).ok_or_else(|| bad("truncated header"))?.to_vec();
        let n = r.u64().ok_or_else(|| bad("truncated section count"))? as usize;
        let mut sections = Vec::with_capacity(n.min(1 << 16));
        for _ in 0..n {
            let nl = r.u64().ok_or_else(|| bad("truncated section"))? as usize;
            let name = String::from_utf8(r.take(nl).ok_or_else(|| bad("truncated section name"))?.to_vec())
                .map_err(|_| bad("section name is not UTF-8"))?;
            let dl = r.u64().ok_or_else(|| bad("truncated section"))? as usize;
            let data = r.take(dl).ok_or_else(|| bad("truncated section data"))?.to_vec();
            sections.push((name, data));
        }
        if r.pos != bytes.len() {
            return Err(bad("trailing bytes"));
        }
        Ok(Self { header, sections })
    }

    pub fn header<T: for<'de> Deserialize<'de>>(&self, what: &str) -> Result<T, NodeError> {
        serde_json::from_slice(&self.header).map_err(|e| NodeError::failed(format!("{what} has an unreadable header: {e}")))
    }

    pub fn section(&self, name: &str) -> Option<&[u8]> {
        self.sections.iter().find(|(n, _)| n == name).map(|(_, d)| d.as_slice())
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }

    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    }
}

/// f32 slices as little-endian bytes and back.
pub fn f32s_to_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn bytes_to_f32s(b: &[u8]) -> Option<Vec<f32>> {
    if !b.len().is_multiple_of(4) {
        return None;
    }
    Some(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundles_round_trip_and_reject_truncation() {
        let mut b = Bundle::new(&serde_json::json!({"a": 1})).expect("header");
        b.push("x", vec![1, 2, 3]);
        b.push("empty", Vec::new());
        let bytes = b.to_bytes();
        assert_eq!(Bundle::from_bytes(&bytes, "t").expect("parses"), b);
        assert_eq!(b.section("x"), Some(&[1u8, 2, 3][..]));
        for cut in [0, 7, 12, bytes.len() - 1] {
            assert!(Bundle::from_bytes(&bytes[..cut], "t").is_err(), "cut at {cut}");
        }
        let floats = [1.5f32, -2.0, 0.0];
        assert_eq!(bytes_to_f32s(&f32s_to_bytes(&floats)).as_deref(), Some(&floats[..]));
    }
}
