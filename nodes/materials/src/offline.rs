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
            .map(|n| kb::find(n).and_then(|m| values.entry(m, n)).unwrap_or_else(|| unknown_material(&p.property, n)))
            .collect()
    };
    Ok(entries.join(";"))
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
        assert!((parsed[0].low - 0.015).abs() < 1e-12);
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
