//! OpenCLIP's tokenizer: text cleaning (HTML unescaping, ftfy's common repairs, whitespace
//! collapsing, lower case), byte-level BPE over the 49 408-token vocabulary
//! (`bpe_simple_vocab_16e6.txt.gz`), start and end tokens, truncation and zero padding to 77.

use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

use unicode_normalization::UnicodeNormalization;

pub const CONTEXT: usize = 77;
pub const START: i64 = 49406;
pub const END: i64 = 49407;

#[derive(Debug, thiserror::Error)]
pub enum TokenizerError {
    #[error("the CLIP vocabulary {path}: {problem}")]
    Vocab { path: String, problem: String },
}

pub struct Tokenizer {
    encoder: HashMap<String, i64>,
    ranks: HashMap<(String, String), usize>,
    byte_encoder: [char; 256],
    pattern: regex::Regex,
    cache: std::sync::Mutex<HashMap<String, Vec<i64>>>,
}

/// GPT-2's reversible map from bytes to printable characters, and the bytes in vocabulary order
/// (printable ones first).
fn bytes_to_unicode() -> ([char; 256], Vec<u8>) {
    let mut printable: Vec<u32> = (b'!' as u32..=b'~' as u32).chain(0xA1..=0xAC).chain(0xAE..=0xFF).collect();
    let mut chars: Vec<u32> = printable.clone();
    let mut n = 0;
    for b in 0..256u32 {
        if !printable.contains(&b) {
            printable.push(b);
            chars.push(256 + n);
            n += 1;
        }
    }
    let mut out = [' '; 256];
    for (b, c) in printable.iter().zip(chars) {
        out[*b as usize] = char::from_u32(c).unwrap_or(' ');
    }
    (out, printable.into_iter().map(|b| b as u8).collect())
}

impl Tokenizer {
    /// Reads `bpe_simple_vocab_16e6.txt.gz` (or its uncompressed text).
    pub fn from_file(path: &Path) -> Result<Self, TokenizerError> {
        let err = |problem: String| TokenizerError::Vocab { path: path.display().to_string(), problem };
        let raw = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let text = if raw.starts_with(&[0x1f, 0x8b]) {
            let mut s = String::new();
            flate2::read::GzDecoder::new(&raw[..]).read_to_string(&mut s).map_err(|e| err(format!("not a gzip of text: {e}")))?;
            s
        } else {
            String::from_utf8(raw).map_err(|_| err("not UTF-8 text".into()))?
        };
        Self::from_merges(&text).map_err(err)
    }

    pub fn from_merges(text: &str) -> Result<Self, String> {
        let lines: Vec<&str> = text.split('\n').collect();
        // The first line is a header; OpenCLIP uses the next 49 152 - 256 - 2 merges.
        let count = 49152 - 256 - 2;
        if lines.len() < count + 1 {
            return Err(format!("it has {} merges, CLIP's has {count}", lines.len().saturating_sub(1)));
        }
        let merges: Vec<(String, String)> = lines[1..=count]
            .iter()
            .map(|l| {
                let mut it = l.split(' ');
                (it.next().unwrap_or("").to_string(), it.next().unwrap_or("").to_string())
            })
            .collect();
        let (byte_encoder, order) = bytes_to_unicode();
        let mut vocab: Vec<String> = order.iter().map(|b| byte_encoder[*b as usize].to_string()).collect();
        vocab.extend(order.iter().map(|b| format!("{}</w>", byte_encoder[*b as usize])));
        vocab.extend(merges.iter().map(|(a, b)| format!("{a}{b}")));
        vocab.push("<start_of_text>".into());
        vocab.push("<end_of_text>".into());
        let encoder: HashMap<String, i64> = vocab.into_iter().enumerate().map(|(i, v)| (v, i as i64)).collect();
        if encoder.len() != 49408 {
            return Err(format!("it builds {} tokens, CLIP has 49 408", encoder.len()));
        }
        let ranks = merges.into_iter().enumerate().map(|(i, m)| (m, i)).collect();
        let pattern = regex::Regex::new(r"(?i)<start_of_text>|<end_of_text>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+")
            .map_err(|e| e.to_string())?;
        Ok(Self { encoder, ranks, byte_encoder, pattern, cache: Default::default() })
    }

    fn bpe(&self, token: &str) -> Vec<i64> {
        if let Some(hit) = self.cache.lock().ok().and_then(|c| c.get(token).cloned()) {
            return hit;
        }
        let chars: Vec<char> = token.chars().collect();
        let mut word: Vec<String> = chars.iter().map(|c| c.to_string()).collect();
        if let Some(last) = word.last_mut() {
            last.push_str("</w>");
        }
        loop {
            // The lowest-ranked adjacent pair merges first, everywhere it occurs.
            let mut best: Option<(usize, usize)> = None;
            for i in 0..word.len().saturating_sub(1) {
                if let Some(&r) = self.ranks.get(&(word[i].clone(), word[i + 1].clone()))
                    && best.is_none_or(|(br, _)| r < br)
                {
                    best = Some((r, i));
                }
            }
            let Some((_, at)) = best else { break };
            let (a, b) = (word[at].clone(), word[at + 1].clone());
            let mut merged = Vec::with_capacity(word.len());
            let mut i = 0;
            while i < word.len() {
                if i + 1 < word.len() && word[i] == a && word[i + 1] == b {
                    merged.push(format!("{a}{b}"));
                    i += 2;
                } else {
                    merged.push(word[i].clone());
                    i += 1;
                }
            }
            word = merged;
            if word.len() == 1 {
                break;
            }
        }
        let ids: Vec<i64> = word.iter().filter_map(|w| self.encoder.get(w).copied()).collect();
        if let Ok(mut c) = self.cache.lock() {
            c.insert(token.to_string(), ids.clone());
        }
        ids
    }

    /// Token ids of `text` without start and end tokens.
    pub fn encode(&self, text: &str) -> Vec<i64> {
        let cleaned = clean(text);
        let mut out = Vec::new();
        for m in self.pattern.find_iter(&cleaned) {
            let token: String = m.as_str().bytes().map(|b| self.byte_encoder[b as usize]).collect();
            out.extend(self.bpe(&token));
        }
        out
    }

    /// The 77 ids the text tower takes: start, the text's tokens (truncated so the end token
    /// fits), end, zero padding.
    pub fn tokenize(&self, text: &str) -> Vec<i64> {
        let mut ids = vec![START];
        ids.extend(self.encode(text));
        ids.push(END);
        if ids.len() > CONTEXT {
            ids.truncate(CONTEXT);
            ids[CONTEXT - 1] = END;
        }
        ids.resize(CONTEXT, 0);
        ids
    }
}

/// OpenCLIP's cleaning: ftfy's repairs that matter for captions and material names (NFC,
/// curly quotes, ligatures, full-width forms), HTML unescaping (twice, as OpenCLIP), whitespace
/// collapsed, lower case.
pub fn clean(text: &str) -> String {
    let mut s: String = text.nfc().collect();
    s = s
        .chars()
        .map(|c| match c {
            '\u{2018}' | '\u{2019}' | '\u{201A}' | '\u{201B}' | '\u{2032}' => '\'',
            '\u{201C}' | '\u{201D}' | '\u{201E}' | '\u{201F}' | '\u{2033}' => '"',
            '\u{FF01}'..='\u{FF5E}' => char::from_u32(c as u32 - 0xFF01 + 0x21).unwrap_or(c),
            '\u{3000}' => ' ',
            c => c,
        })
        .collect();
    for (lig, rep) in [("\u{FB00}", "ff"), ("\u{FB01}", "fi"), ("\u{FB02}", "fl"), ("\u{FB03}", "ffi"), ("\u{FB04}", "ffl")] {
        s = s.replace(lig, rep);
    }
    s = html_unescape(&html_unescape(&s));
    s.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

/// The common HTML entities and numeric character references.
fn html_unescape(s: &str) -> String {
    if !s.contains('&') {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        let end = after.find(';').filter(|e| *e <= 10);
        let decoded = end.and_then(|e| {
            let name = &after[..e];
            let c = match name {
                "amp" => Some('&'),
                "lt" => Some('<'),
                "gt" => Some('>'),
                "quot" => Some('"'),
                "apos" | "#39" => Some('\''),
                "nbsp" => Some('\u{a0}'),
                n if n.starts_with("#x") || n.starts_with("#X") => u32::from_str_radix(&n[2..], 16).ok().and_then(char::from_u32),
                n if n.starts_with('#') => n[1..].parse().ok().and_then(char::from_u32),
                _ => None,
            };
            c.map(|c| (c, e))
        });
        match decoded {
            Some((c, e)) => {
                out.push(c);
                rest = &after[e + 1..];
            }
            None => {
                out.push('&');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vocabulary ships in PyPI's `open_clip_torch`; `scripts/setup.sh` extracts it and
    /// `scripts/test.sh` names it in `N2P_CLIP_VOCAB`.
    fn tokenizer() -> Tokenizer {
        let path = std::env::var("N2P_CLIP_VOCAB")
            .unwrap_or_else(|_| panic!("set N2P_CLIP_VOCAB to bpe_simple_vocab_16e6.txt.gz (scripts/setup.sh fetches it)"));
        Tokenizer::from_file(Path::new(&path)).expect("the vocabulary loads")
    }

    #[test]
    fn token_ids_match_openclip_for_every_fixture_string() {
        let t = tokenizer();
        let fixture = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/clip_tokens.json");
        let cases: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(fixture).expect("fixture")).expect("json");
        assert!(cases.len() >= 10);
        for c in cases {
            let text = c["text"].as_str().expect("text");
            let want: Vec<i64> = c["ids"].as_array().expect("ids").iter().map(|v| v.as_i64().expect("id")).collect();
            assert_eq!(t.tokenize(text), want, "{text:?}");
        }
        assert_eq!(&t.tokenize("wood")[..3], &[49406, 1704, 49407]);
    }

    #[test]
    fn cleaning_unescapes_uncurls_and_collapses() {
        assert_eq!(clean("  Tom &amp;amp; \u{201C}Jerry\u{201D}\t\nOK "), "tom & \"jerry\" ok");
        assert_eq!(clean("\u{FF21}\u{FF22}"), "ab");
    }
}
