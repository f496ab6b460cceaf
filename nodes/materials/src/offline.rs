//! The offline provider: answers proposals from the knowledge base, in the reply format the
//! prompts ask for. It reads the request's structured [`Proposal`] (property, K, caption,
//! materials), never the prose, so a custom prompt is answered as the paper's is.

use crate::kb;
use crate::properties;
use crate::provider::{Proposal, Provider, ProviderError, Reply, Request, Usage};

pub struct Offline;

impl Provider for Offline {
    fn name(&self) -> &str {
        "offline"
    }

    fn complete(&self, req: &Request) -> Result<Reply, ProviderError> {
        let p = req.proposal.as_ref().ok_or_else(|| {
            ProviderError::InvalidInput("the offline knowledge base answers material proposals only; configure an LLM provider".into())
        })?;
        Ok(Reply { text: answer(p)?, usage: Usage::default() })
    }
}

fn answer(p: &Proposal) -> Result<String, ProviderError> {
    let values = properties::knowledge(&p.property).ok_or_else(|| {
        let mut known: Vec<&str> = properties::names().collect();
        known.extend(kb::PLUGIN_PROPERTIES.iter().map(|(name, _, _)| *name));
        ProviderError::InvalidInput(format!(
            "the offline knowledge base has no values of `{}` (it knows {}); configure an LLM provider",
            p.property,
            known.join(", ")
        ))
    })?;
    if p.property == "thickness" && p.materials.is_empty() {
        return Err(ProviderError::InvalidInput("a thickness proposal must name its materials".into()));
    }
    let entries: Vec<String> = if p.materials.is_empty() {
        kb::materials_for(&p.caption, p.k).iter().filter_map(|m| values.entry(m, m.name)).collect()
    } else {
        // Named materials (thickness, fixed materials): answer for exactly those, in their order.
        p.materials
            .iter()
            .map(|n| kb::find(n).and_then(|m| entry(p, &values, m, n)).unwrap_or_else(|| unknown_material(&p.property, n)))
            .collect()
    };
    Ok(entries.join(";"))
}

/// A known material's entry, written as `written`: a thickness narrowed to the caption's kind of
/// object where the knowledge base has an entry for it (a solid as [`kb::SOLID_CM`]), else the
/// property's value of the material.
fn entry(p: &Proposal, values: &properties::KbValues, m: &kb::Known, written: &str) -> Option<String> {
    if p.property == "thickness"
        && let Some((_, t)) = kb::kind_thickness(&p.caption, m.name)
    {
        let (lo, hi) = t.wall.cm();
        return Some(format!("({written}: {lo}-{hi} cm)"));
    }
    values.entry(m, written)
}

/// A material the knowledge base does not know: a wide guess for thickness (every object has
/// walls), and for other properties the reply names it without a value, so the parser refuses
/// it and says which material was the problem.
fn unknown_material(property: &str, name: &str) -> String {
    if property == "thickness" { format!("({name}: 0.2-1.0 cm)") } else { format!("({name}: unknown)") }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grammar::parse_reply;
    use crate::prompt::{proposal, proposal_request, thickness_messages};
    use crate::properties::testing::{density, hardness, thickness};

    #[test]
    fn the_offline_provider_answers_the_papers_prompts_in_their_format() {
        let req = proposal_request(&density(), "a wooden chair", None);
        let parsed = parse_reply(&Offline.complete(&req).expect("answers").text, &density(), Some(5)).expect("parses");
        assert_eq!(parsed[0].name, "oak wood");
        let req = proposal_request(&hardness(), "a rubber mat", None);
        let parsed = parse_reply(&Offline.complete(&req).expect("answers").text, &hardness(), Some(3)).expect("parses");
        assert_eq!((parsed[0].name.as_str(), parsed[0].low), ("rubber", 50.0));
        let names = vec!["oak wood".to_string(), "mystery alloy".to_string()];
        let mut t = thickness();
        t.k = names.len();
        let req = Request {
            messages: thickness_messages(&t, "a chair", &names, None),
            proposal: Some(proposal(&t, "a chair", &names)),
            ..proposal_request(&t, "a chair", None)
        };
        let parsed = parse_reply(&Offline.complete(&req).expect("answers").text, &thickness(), Some(2)).expect("parses");
        assert_eq!(parsed.iter().map(|e| e.name.clone()).collect::<Vec<_>>(), names);
        // A chair's wood: the chair entry (1.8-3.5 cm), not the household 1.5-3 cm.
        assert!((parsed[0].low - 0.018).abs() < 1e-12);
    }

    /// Regression: the offline provider once guessed the property and K from the prompt's prose,
    /// so a custom density prompt without the word "densit" failed and "List {k} ..." gave K 5.
    #[test]
    fn a_custom_prompt_is_answered_from_the_structured_request() {
        let mut d = density();
        d.k = 3;
        let req = proposal_request(&d, "a wooden chair", Some("List {k} materials with their weight per volume."));
        let reply = Offline.complete(&req).expect("answers").text;
        let parsed = parse_reply(&reply, &d, Some(3)).expect("three density entries");
        assert_eq!(parsed[0].name, "oak wood");
        assert!(parsed.iter().all(|e| e.low >= 10.0), "densities, not another property: {reply}");
    }

    /// Every value the knowledge base holds, for every property, parses back inside the
    /// property's limits (so the offline provider never gives a reply the grammar refuses).
    #[test]
    fn every_knowledge_base_value_parses_inside_its_propertys_limits() {
        let names: Vec<String> = kb::MATERIALS.iter().map(|m| m.name.to_string()).collect();
        for b in properties::BUILTIN {
            let mut def = (b.definition)();
            def.k = names.len();
            let req = Request { proposal: Some(proposal(&def, "anything", &names)), ..proposal_request(&def, "anything", None) };
            let reply = Offline.complete(&req).expect("answers").text;
            let parsed = parse_reply(&reply, &def, Some(names.len())).unwrap_or_else(|e| panic!("{}: {e}", b.name));
            assert_eq!(parsed.iter().map(|e| e.name.clone()).collect::<Vec<_>>(), names, "{}", b.name);
        }
    }

    /// A thickness request for a caption naming a kind of object is answered with that kind's
    /// entry; a caption naming none keeps the household range.
    #[test]
    fn the_thickness_is_narrowed_to_the_captions_kind_of_object() {
        let reply = |caption: &str, names: &[&str]| {
            let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
            let mut t = thickness();
            t.k = names.len();
            let req = Request { proposal: Some(proposal(&t, caption, &names)), ..proposal_request(&t, caption, None) };
            let text = Offline.complete(&req).expect("answers").text;
            let parsed = parse_reply(&text, &t, Some(names.len())).unwrap_or_else(|e| panic!("{text}: {e}"));
            (text, parsed.iter().map(|e| (e.low, e.high)).collect::<Vec<_>>())
        };
        let (text, v) = reply("a 1 L stainless steel water bottle", &["stainless steel"]);
        assert_eq!(text, "(stainless steel: 0.04-0.1 cm)");
        assert!(v[0].0 < 0.001 && (v[0].1 - 0.001).abs() < 1e-12, "sub-millimetre to 1 mm: {v:?}");
        let (text, v) = reply("a 12 kg cast iron kettlebell", &["cast iron"]);
        assert_eq!(text, "(cast iron: 20-50 cm)");
        assert!(v[0].0 >= 0.2, "a solid: {v:?}");
        let (text, _) = reply("a thing", &["cast iron", "stainless steel"]);
        assert_eq!(text, "(cast iron: 0.3-1 cm);(stainless steel: 0.1-0.3 cm)", "the household ranges");
        // A material the kind has no entry for keeps its range beside the one that has.
        let (text, _) = reply("a grey fabric ottoman with wooden legs", &["fabric", "bamboo"]);
        assert_eq!(text, "(fabric: 0.05-0.15 cm);(bamboo: 0.5-1.5 cm)");
        let (text, _) = reply("a wooden chair with a cushioned seat", &["wood", "foam"]);
        assert_eq!(text, "(wood: 1.8-3.5 cm);(foam: 3-10 cm)");
    }

    /// Every kind of object's entries parse back inside the thickness property's limits, at
    /// the values the table holds (a solid as the solid range).
    #[test]
    fn every_kind_entry_parses_inside_the_thickness_limits() {
        let def = thickness();
        let (lo_limit, hi_limit) = def.limits.expect("limits");
        for cat in kb::CATEGORIES {
            if cat.thickness.is_empty() {
                continue;
            }
            let caption = format!("a {}", cat.words[0]);
            let names: Vec<String> = cat.thickness.iter().map(|t| t.material.to_string()).collect();
            let mut t = def.clone();
            t.k = names.len();
            let req = Request { proposal: Some(proposal(&t, &caption, &names)), ..proposal_request(&t, &caption, None) };
            let reply = Offline.complete(&req).expect("answers").text;
            let parsed = parse_reply(&reply, &t, Some(names.len())).unwrap_or_else(|e| panic!("{}: {e}", cat.name));
            for (e, row) in parsed.iter().zip(cat.thickness) {
                let (lo, hi) = row.wall.cm();
                assert_eq!(e.name, row.material, "{}", cat.name);
                assert!((e.low - lo / 100.0).abs() < 1e-12 && (e.high - hi / 100.0).abs() < 1e-12, "{}: {e:?} vs {row:?}", cat.name);
                assert!(e.low >= lo_limit && e.high <= hi_limit, "{}: {e:?}", cat.name);
            }
        }
    }

    /// Named materials (a plugin property's fixed materials) are answered for exactly those
    /// names, in their order, with the values of the material each name finds.
    #[test]
    fn named_materials_are_answered_as_named() {
        let mut d = density();
        let names = vec!["Oak".to_string(), "stainless steel".to_string()];
        d.k = names.len();
        let req = Request { proposal: Some(proposal(&d, "a table", &names)), ..proposal_request(&d, "a table", None) };
        assert_eq!(Offline.complete(&req).expect("answers").text, "(Oak: 600-900 kg/m^3);(stainless steel: 7700-8000 kg/m^3)");
        let mut t = thickness();
        t.k = 0;
        let req = Request { proposal: Some(proposal(&t, "a chair", &[])), ..proposal_request(&t, "a chair", None) };
        assert!(Offline.complete(&req).expect_err("refused").to_string().contains("must name its materials"));
    }

    #[test]
    fn requests_without_a_proposal_or_for_unknown_properties_are_refused_with_the_reason() {
        let mut req = proposal_request(&density(), "a chair", None);
        req.proposal = None;
        assert!(Offline.complete(&req).expect_err("refused").to_string().contains("proposals only"));
        let mut d = density();
        d.name = "porosity".into();
        let e = Offline.complete(&proposal_request(&d, "a chair", None)).expect_err("refused").to_string();
        assert!(e.contains("no values of `porosity`") && e.contains("youngs_modulus"), "{e}");
    }
}
