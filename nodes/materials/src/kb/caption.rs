//! Caption matching: the kind of object a caption names (its head noun), the thickness entry
//! that kind gives a material, and the note that says which.

use super::find;
use super::kinds::{CATEGORIES, Category, SOLID_CM, Thick, Wall};

/// Words that end a noun phrase: a caption names its object before them ("a metal rack with
/// three shelves" is a rack, "a bowl made of glass" a bowl).
const PHRASE_ENDS: &str =
    "with and or for on in of from made featuring that which containing holding filled having by under beside inside atop next to at";

/// A caption's lower-case words, each with the number of the phrase it is in. A phrase ends at
/// `, ; : ( ) ! ?`, at a full stop (not a decimal point), and before each word of
/// [`PHRASE_ENDS`]; a punctuation end is kept as an empty word, so no kind's words match across
/// it, while a word end is kept so a kind may span it ("chest of drawers").
pub(super) fn tokens(caption: &str) -> Vec<(String, usize)> {
    let chars: Vec<char> = caption.to_lowercase().chars().collect();
    let mut out: Vec<(String, usize)> = Vec::new();
    let mut phrase = 0;
    let mut word = String::new();
    let flush = |word: &mut String, phrase: &mut usize, out: &mut Vec<(String, usize)>| {
        if !word.is_empty() {
            if PHRASE_ENDS.split(' ').any(|e| e == word.as_str()) {
                *phrase += 1;
            }
            out.push((std::mem::take(word), *phrase));
        }
    };
    for (i, c) in chars.iter().enumerate() {
        if c.is_alphanumeric() {
            word.push(*c);
            continue;
        }
        flush(&mut word, &mut phrase, &mut out);
        let full_stop = *c == '.' && chars.get(i + 1).is_none_or(|n| n.is_whitespace());
        if full_stop || matches!(*c, ',' | ';' | ':' | '(' | ')' | '!' | '?') {
            phrase += 1;
            out.push((String::new(), phrase));
        }
    }
    flush(&mut word, &mut phrase, &mut out);
    out
}

/// `w` is `kind` or its plural (`bottles`, `boxes`).
fn same_or_plural(w: &str, kind: &str) -> bool {
    w == kind || w.strip_suffix('s').is_some_and(|s| s == kind || s.strip_suffix('e') == Some(kind))
}

/// Where the words of `kind` (one word, or several separated by spaces) occur in `toks`, as
/// `(start, length)`: whole words, the last one also as a plural.
pub(super) fn occurrences(toks: &[(String, usize)], kind: &str) -> Vec<(usize, usize)> {
    let kw: Vec<&str> = kind.split(' ').collect();
    let n = kw.len();
    (0..toks.len().saturating_sub(n - 1))
        .filter(|&i| kw.iter().enumerate().all(|(j, k)| if j + 1 == n { same_or_plural(&toks[i + j].0, k) } else { toks[i + j].0 == *k }))
        .map(|i| (i, n))
        .collect()
}

/// The kind of object a caption names, and the caption's words that named it.
#[derive(Debug, Clone, PartialEq)]
pub struct KindMatch {
    pub category: &'static Category,
    pub words: String,
}

/// The kind of object a caption names: its head noun. Of the caption's phrases (split at
/// punctuation and at [`PHRASE_ENDS`] words), the first that names any kind; in it, the kind
/// whose words end last (English puts the head noun last: "a stainless steel water bottle",
/// "a table lamp", "a chair cushion"), the longer on a tie ("weight plate" over "plate").
/// `None` when the caption names no kind the knowledge base knows.
pub fn kind_of(caption: &str) -> Option<KindMatch> {
    let toks = tokens(caption);
    // ((phrase, end, length), kind, start)
    let mut best: Option<((usize, usize, usize), &'static Category, usize)> = None;
    for cat in CATEGORIES {
        for w in cat.words {
            for (start, len) in occurrences(&toks, w) {
                let key = (toks[start].1, start + len, len);
                let better = best.as_ref().is_none_or(|(b, _, _)| key.0 < b.0 || (key.0 == b.0 && (key.1, key.2) > (b.1, b.2)));
                if better {
                    best = Some((key, cat, start));
                }
            }
        }
    }
    best.map(|((_, end, _), category, start)| KindMatch {
        category,
        words: toks[start..end].iter().map(|t| t.0.as_str()).collect::<Vec<_>>().join(" "),
    })
}

/// The entry that narrows a material's thickness (`material` as a request names it: it finds
/// its knowledge-base material) for the caption's kind of object; `None` where the caption
/// names no known kind, the name finds no material, or the kind has no entry for it (the
/// material's household range then holds).
pub fn kind_thickness(caption: &str, material: &str) -> Option<(KindMatch, &'static Thick)> {
    let m = find(material)?;
    let kind = kind_of(caption)?;
    let t = kind.category.thickness.iter().find(|t| t.material == m.name)?;
    Some((kind, t))
}

/// A sentence for a run's notes: which thickness the offline knowledge base gives each of
/// `materials` (as the request names them) for this caption, and where it comes from.
pub fn thickness_note(caption: &str, materials: &[String]) -> String {
    let Some(kind) = kind_of(caption) else {
        return "offline thickness: the caption names no kind of object the knowledge base knows, so each material kept its household range"
            .into();
    };
    let each: Vec<String> = materials
        .iter()
        .map(|n| match find(n) {
            None => format!("{n}: not in the knowledge base (a 0.2-1.0 cm guess)"),
            Some(m) => match kind.category.thickness.iter().find(|t| t.material == m.name) {
                Some(Thick { wall: Wall::Cm(lo, hi), source, .. }) => format!("{n}: {lo}-{hi} cm ({source})"),
                Some(Thick { wall: Wall::Solid, source, .. }) => {
                    format!("{n}: solid, answered as {}-{} cm so the whole solid counts ({source})", SOLID_CM.0, SOLID_CM.1)
                }
                None => format!("{n}: its household range (no {} entry)", kind.category.name),
            },
        })
        .collect();
    format!("offline thickness by kind of object, a {} (the caption's \"{}\"): {}", kind.category.name, kind.words, each.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each kind's words name that kind, alone and as a plural, and no word names two kinds.
    #[test]
    fn every_kind_word_names_its_own_kind() {
        let mut seen: Vec<&str> = Vec::new();
        for cat in CATEGORIES {
            for w in cat.words {
                assert!(!seen.contains(w), "`{w}` names two kinds");
                seen.push(w);
                for caption in [format!("a {w}"), format!("two grey {w}s")] {
                    let kind = kind_of(&caption).unwrap_or_else(|| panic!("`{caption}` names no kind"));
                    assert_eq!(kind.category.name, cat.name, "{caption}");
                }
            }
        }
    }

    #[test]
    fn a_caption_names_the_kind_of_its_head_noun() {
        let kind = |c: &str| kind_of(c).map(|k| (k.category.name, k.words));
        let is = |c: &str, name: &str, words: &str| assert_eq!(kind(c), Some((name, words.to_string())), "{c}");
        is("a 1 L stainless steel water bottle", "bottle", "water bottle");
        is("a green glass bottle", "bottle", "bottle");
        is("a 12 kg cast iron kettlebell", "fitness weight", "kettlebell");
        is("a pair of black hex dumbbells", "fitness weight", "dumbbells");
        is("a 10 kg cast iron weight plate", "fitness weight", "weight plate");
        is("a plain pine shelf board", "shelf", "shelf");
        is("a metal rack with three shelves", "shelf", "rack");
        is("a wooden chair with a cushion", "chair", "chair");
        is("a grey chair cushion", "pillow", "cushion");
        is("a grey fabric ottoman with wooden legs", "sofa", "ottoman");
        is("a 40 x 30 cm oak wood tray", "tray", "tray");
        is("a small side table with a wooden top and four thin steel legs", "table", "table");
        is("a brass table lamp", "lamp", "lamp");
        is("a light grey fabric sofa", "sofa", "sofa");
        is("a set of six ceramic bowls", "bowl", "bowls");
        is("a black and white vase", "vase", "vase");
        is("an oak chest of drawers", "cabinet", "chest of drawers");
        is("a bamboo cutting board, 2 cm thick", "cutting board", "cutting board");
        is("a white ceramic coffee mug with a handle", "mug", "mug");
        is("a closed red plastic storage boxes", "box", "boxes");
        is("a terracotta flower pot", "planter", "flower pot");
        is("a stainless steel pot", "pot", "pot");
        is("a scented soy wax candle in a glass jar", "candle", "candle");
        assert_eq!(kind("a thing"), None);
        assert_eq!(kind("a kettle bell"), Some(("kettle", "kettle".to_string())), "whole words only");
        assert_eq!(kind("something shiny"), None);
        assert_eq!(kind("1.5 L bottle. A cup."), Some(("bottle", "bottle".to_string())), "a decimal point ends no phrase");
    }

    #[test]
    fn the_kind_entry_narrows_a_materials_thickness_and_the_note_says_which() {
        let (kind, t) = kind_thickness("a 1 L stainless steel water bottle", "stainless steel").expect("an entry");
        assert_eq!((kind.category.name, t.wall), ("bottle", Wall::Cm(0.04, 0.1)));
        let (_, t) = kind_thickness("a 12 kg cast iron kettlebell", "iron").expect("the name finds cast iron");
        assert_eq!(t.wall, Wall::Solid);
        assert!(kind_thickness("a thing", "steel").is_none());
        assert!(kind_thickness("a bamboo water bottle", "bamboo").is_none(), "no bottle entry for bamboo");
        assert!(kind_thickness("a stainless steel pot", "stainless steel").is_none(), "a pot has no entries");
        let names = ["cast iron".to_string(), "bamboo".to_string(), "mystery alloy".to_string()];
        let note = thickness_note("a 12 kg cast iron kettlebell", &names);
        assert!(note.contains("a fitness weight (the caption's \"kettlebell\")"), "{note}");
        assert!(note.contains("cast iron: solid, answered as 20-50 cm"), "{note}");
        assert!(note.contains("bamboo: its household range (no fitness weight entry)"), "{note}");
        assert!(note.contains("mystery alloy: not in the knowledge base"), "{note}");
        let note = thickness_note("a 1 L stainless steel water bottle", &names[..0]);
        assert!(note.contains("a bottle (the caption's \"water bottle\")"), "{note}");
        let note = thickness_note("a 1 L stainless steel water bottle", &["stainless steel".to_string()]);
        assert!(note.contains("stainless steel: 0.04-0.1 cm (metal drink bottles"), "{note}");
        assert!(thickness_note("a thing", &names).contains("names no kind of object"));
    }
}
