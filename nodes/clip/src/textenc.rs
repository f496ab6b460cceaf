//! The offline text encoder: all-MiniLM-L6-v2 (BERT WordPiece tokenizer, mean pooling over the
//! attention mask, L2 normalisation, as sentence-transformers does) through ONNX Runtime. Its
//! weights ship on PyPI, so it works where no CLIP weights can be had; it embeds text only.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;

use ort::session::Session;
use ort::value::TensorRef;
use unicode_normalization::UnicodeNormalization;

use crate::runtime::{RuntimeError, normalize_rows};

pub const CLS: i64 = 101;
pub const SEP: i64 = 102;
pub const UNK: i64 = 100;
/// sentence-transformers truncates this model's input to 256 word pieces.
pub const MAX_TOKENS: usize = 256;
const MAX_WORD_CHARS: usize = 100;

/// BERT's uncased WordPiece tokenizer.
pub struct WordPiece {
    vocab: HashMap<String, i64>,
}

fn is_punctuation(c: char) -> bool {
    let u = c as u32;
    (33..=47).contains(&u) || (58..=64).contains(&u) || (91..=96).contains(&u) || (123..=126).contains(&u) || {
        // Unicode P* categories, approximated by the blocks BERT's vocabulary cares about.
        matches!(u, 0x00A1..=0x00BF | 0x2010..=0x2027 | 0x2030..=0x205E | 0x3001..=0x3003 | 0x3008..=0x3011 | 0xFF01..=0xFF0F)
            && !matches!(u, 0x00A2..=0x00A6 | 0x00A8..=0x00AA | 0x00AC..=0x00B5 | 0x00B8..=0x00BA | 0x00BC..=0x00BE)
    }
}

fn is_cjk(c: char) -> bool {
    matches!(c as u32, 0x4E00..=0x9FFF | 0x3400..=0x4DBF | 0x20000..=0x2A6DF | 0x2A700..=0x2B73F | 0x2B740..=0x2B81F | 0x2B820..=0x2CEAF | 0xF900..=0xFAFF | 0x2F800..=0x2FA1F)
}

impl WordPiece {
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Self::from_vocab(&text))
    }

    pub fn from_vocab(text: &str) -> Self {
        Self { vocab: text.lines().enumerate().map(|(i, l)| (l.to_string(), i as i64)).collect() }
    }

    /// Words after BERT's basic tokenization: cleaned, CJK characters spaced, lower-cased,
    /// accents stripped, split on whitespace and punctuation.
    fn words(text: &str) -> Vec<String> {
        let mut spaced = String::with_capacity(text.len());
        for c in text.chars() {
            let u = c as u32;
            if u == 0 || u == 0xFFFD || (c.is_control() && !c.is_whitespace()) {
                continue;
            }
            if is_cjk(c) {
                spaced.push(' ');
                spaced.push(c);
                spaced.push(' ');
            } else if c.is_whitespace() {
                spaced.push(' ');
            } else {
                spaced.push(c);
            }
        }
        let mut words = Vec::new();
        for token in spaced.split(' ').filter(|t| !t.is_empty()) {
            let lowered: String = token.to_lowercase().nfd().filter(|c| !unicode_normalization::char::is_combining_mark(*c)).collect();
            let mut cur = String::new();
            for c in lowered.chars() {
                if is_punctuation(c) {
                    if !cur.is_empty() {
                        words.push(std::mem::take(&mut cur));
                    }
                    words.push(c.to_string());
                } else {
                    cur.push(c);
                }
            }
            if !cur.is_empty() {
                words.push(cur);
            }
        }
        words
    }

    /// `[CLS] pieces [SEP]`, truncated to `MAX_TOKENS`.
    pub fn encode(&self, text: &str) -> Vec<i64> {
        let mut ids = vec![CLS];
        for w in Self::words(text) {
            let chars: Vec<char> = w.chars().collect();
            if chars.len() > MAX_WORD_CHARS {
                ids.push(UNK);
                continue;
            }
            let mut pieces = Vec::new();
            let mut start = 0;
            let mut bad = false;
            while start < chars.len() {
                let mut end = chars.len();
                let mut found = None;
                while start < end {
                    let mut s: String = chars[start..end].iter().collect();
                    if start > 0 {
                        s.insert_str(0, "##");
                    }
                    if let Some(&id) = self.vocab.get(&s) {
                        found = Some(id);
                        break;
                    }
                    end -= 1;
                }
                match found {
                    Some(id) => {
                        pieces.push(id);
                        start = end;
                    }
                    None => {
                        bad = true;
                        break;
                    }
                }
            }
            if bad {
                ids.push(UNK);
            } else {
                ids.extend(pieces);
            }
        }
        ids.truncate(MAX_TOKENS - 1);
        ids.push(SEP);
        ids
    }
}

/// all-MiniLM-L6-v2: 384-d sentence embeddings.
pub struct TextEncoder {
    pub name: String,
    session: Mutex<Session>,
    tokenizer: WordPiece,
}

impl TextEncoder {
    pub fn load(name: &str, model: &Path, vocab: &Path) -> Result<Self, RuntimeError> {
        let session = crate::runtime::session(model, crate::runtime::ExecutionProvider::Cpu, 0)?;
        let tokenizer = WordPiece::from_file(vocab).map_err(|m| RuntimeError::Model { path: vocab.to_path_buf(), message: m })?;
        Ok(Self { name: name.into(), session: Mutex::new(session), tokenizer })
    }

    /// L2-normalised mean-pooled embeddings, one row of `dim` per text.
    pub fn encode(&self, texts: &[String]) -> Result<(Vec<f32>, usize), RuntimeError> {
        let fail = |e: ort::Error| RuntimeError::Inference { model: self.name.clone(), tower: "text", message: e.to_string() };
        let ids: Vec<Vec<i64>> = texts.iter().map(|t| self.tokenizer.encode(t)).collect();
        let n = ids.len();
        let l = ids.iter().map(Vec::len).max().unwrap_or(2);
        let mut flat = vec![0i64; n * l];
        let mut mask = vec![0i64; n * l];
        for (i, row) in ids.iter().enumerate() {
            flat[i * l..i * l + row.len()].copy_from_slice(row);
            mask[i * l..i * l + row.len()].iter_mut().for_each(|m| *m = 1);
        }
        let mut s = self.session.lock().map_err(|_| RuntimeError::Inference {
            model: self.name.clone(),
            tower: "text",
            message: "a previous call panicked".into(),
        })?;
        let out = s
            .run(ort::inputs![
                "input_ids" => TensorRef::from_array_view(([n, l], flat.as_slice())).map_err(fail)?,
                "attention_mask" => TensorRef::from_array_view(([n, l], mask.as_slice())).map_err(fail)?,
            ])
            .map_err(fail)?;
        let (shape, hidden) = out[0].try_extract_tensor::<f32>().map_err(fail)?;
        if shape.len() != 3 || shape[0] != n as i64 || shape[1] != l as i64 {
            return Err(RuntimeError::Interface {
                model: self.name.clone(),
                tower: "text",
                message: format!("returned shape {:?}; [N, L, D] was expected", &shape[..]),
            });
        }
        let dim = shape[2] as usize;
        let mut pooled = vec![0.0f32; n * dim];
        for i in 0..n {
            let count = ids[i].len() as f32;
            for t in 0..ids[i].len() {
                let h = &hidden[(i * l + t) * dim..(i * l + t + 1) * dim];
                for (p, x) in pooled[i * dim..(i + 1) * dim].iter_mut().zip(h) {
                    *p += x / count;
                }
            }
        }
        normalize_rows(&mut pooled, dim);
        Ok((pooled, dim))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model_dir() -> std::path::PathBuf {
        std::path::PathBuf::from(
            std::env::var_os("N2P_TEXT_MODEL").expect("N2P_TEXT_MODEL names all-MiniLM-L6-v2: run the tests through scripts/test.sh"),
        )
    }

    #[test]
    fn wordpiece_ids_match_the_reference_tokenizer() {
        let wp = WordPiece::from_file(&model_dir().join("vocab.txt")).expect("vocab");
        let fixture = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/minilm_tokens.json")).expect("fixture");
        let cases: Vec<serde_json::Value> = serde_json::from_str(&fixture).expect("json");
        assert!(cases.len() > 10);
        for c in cases {
            let text = c["text"].as_str().expect("text");
            let want: Vec<i64> = c["ids"].as_array().expect("ids").iter().map(|v| v.as_i64().expect("id")).collect();
            assert_eq!(wp.encode(text), want, "{text:?}");
        }
    }

    #[test]
    fn sentence_embeddings_rank_materials_by_meaning() {
        let dir = model_dir();
        let enc = TextEncoder::load("all-MiniLM-L6-v2", &dir.join("model.onnx"), &dir.join("vocab.txt")).expect("loads");
        let texts: Vec<String> =
            ["a wooden dining table", "a red mug made of ceramic", "oak wood", "ceramic", "stainless steel"].map(String::from).to_vec();
        let (e, dim) = enc.encode(&texts).expect("encodes");
        assert_eq!(dim, 384);
        let cos = |a: usize, b: usize| e[a * dim..(a + 1) * dim].iter().zip(&e[b * dim..(b + 1) * dim]).map(|(x, y)| x * y).sum::<f32>();
        assert!((cos(0, 0) - 1.0).abs() < 1e-5);
        assert!(cos(0, 2) > cos(0, 3) && cos(0, 2) > cos(0, 4), "the table is nearest oak");
        assert!(cos(1, 3) > cos(1, 2) && cos(1, 3) > cos(1, 4), "the mug is nearest ceramic");
        // Batching with padding does not change an embedding.
        let (alone, _) = enc.encode(&texts[2..3]).expect("encodes");
        assert!(alone.iter().zip(&e[2 * dim..3 * dim]).all(|(a, b)| (a - b).abs() < 1e-5));
    }
}
