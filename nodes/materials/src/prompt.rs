//! Prompt composition, in one place: the system prompt with K, the user message, few-shot
//! examples, and the structured form of a proposal that travels beside the prose.

use crate::property::PropertyDef;
use crate::provider::{Message, Proposal, Request};

/// A prompt template with K in place of `{k}`: the only place `{k}` is substituted.
pub fn system_prompt(template: &str, k: usize) -> String {
    template.replace("{k}", &k.to_string())
}

/// The system prompt of `prop` with its K, or `prompt_override`'s with the same K.
pub fn system_message(prop: &PropertyDef, prompt_override: Option<&str>) -> Message {
    Message::text("system", system_prompt(prompt_override.unwrap_or(&prop.prompt), prop.k))
}

/// The user message of a proposal: the caption in double quotes (the paper's format).
pub fn user_message(caption: &str) -> String {
    format!("\"{caption}\"")
}

/// The user message of a thickness question (REFERENCE section 3).
pub fn thickness_user_message(caption: &str, materials: &str) -> String {
    format!("Caption: \"{caption}\" Materials: \"{materials}\"")
}

/// The messages of a proposal for `prop` from a caption (the paper's prompt unless overridden).
pub fn proposal_messages(prop: &PropertyDef, caption: &str, prompt_override: Option<&str>) -> Vec<Message> {
    vec![system_message(prop, prompt_override), Message::text("user", user_message(caption))]
}

/// The messages of a plugin property's proposal: its system prompt (rendered by the plugin with
/// K, or the override) and the user message the plugin wrote.
pub fn plugin_proposal_messages(prop: &PropertyDef, user: String, prompt_override: Option<&str>) -> Vec<Message> {
    vec![system_message(prop, prompt_override), Message::text("user", user)]
}

/// What a retry sends after a reply that could not be used: why, and the format again.
pub fn retry_message(error: &str, k: usize) -> String {
    format!(
        "Your answer could not be parsed: {error}. Answer again with exactly {k} (material: value) pairs in the required format and nothing else."
    )
}

/// The most characters of a rejected reply that a retry sends back: a small local model that
/// runs on would otherwise push the retry past its context (2048 tokens, often).
pub const ECHOED_REPLY_CHARS: usize = 1500;

/// A rejected reply as a retry sends it back: whole up to [`ECHOED_REPLY_CHARS`], else its start
/// and how much was left out.
pub fn echoed_reply(reply: &str) -> String {
    match first_chars(reply, ECHOED_REPLY_CHARS) {
        None => reply.to_string(),
        Some((start, total)) => format!("{start}\n[... {} more characters of this reply left out]", total - ECHOED_REPLY_CHARS),
    }
}

/// `text`'s first `max` characters and how many it has in all, when it has more than `max`.
pub fn first_chars(text: &str, max: usize) -> Option<(&str, usize)> {
    let (cut, _) = text.char_indices().nth(max)?;
    Some((&text[..cut], text.chars().count()))
}

/// The thickness messages: the system prompt for as many materials as named, the property's
/// few-shot pairs, then the question.
pub fn thickness_messages(prop: &PropertyDef, caption: &str, materials: &[String], prompt_override: Option<&str>) -> Vec<Message> {
    let mut p = prop.clone();
    p.k = materials.len();
    let mut out = vec![system_message(&p, prompt_override)];
    for e in &prop.examples {
        out.push(Message::text("user", thickness_user_message(&e.caption, &e.materials)));
        out.push(Message::text("assistant", e.reply.clone()));
    }
    out.push(Message::text("user", thickness_user_message(caption, &materials.join(", "))));
    out
}

/// The structured form of a proposal: what providers that read no prose answer from.
pub fn proposal(prop: &PropertyDef, caption: &str, materials: &[String]) -> Proposal {
    Proposal { property: prop.name.clone(), k: prop.k, caption: caption.to_string(), materials: materials.to_vec() }
}

/// A whole proposal request with no sampling settings (tests and simple callers).
pub fn proposal_request(prop: &PropertyDef, caption: &str, prompt_override: Option<&str>) -> Request {
    Request {
        model: String::new(),
        messages: proposal_messages(prop, caption, prompt_override),
        temperature: None,
        seed: None,
        max_tokens: None,
        format: crate::structured::Form::Text,
        schema: None,
        proposal: Some(proposal(prop, caption, &[])),
    }
}

/// The text of what a proposal sends, with the caption (an input of its own) as `{caption}`
/// and, for thickness, the material names as `{materials}`: a cache key holds it, so an edit
/// of a built-in prompt or example re-runs exactly the nodes that send it.
pub fn sent_text(messages: &[Message]) -> String {
    let mut out = String::new();
    for m in messages {
        out.push_str(&m.role);
        out.push_str(": ");
        out.push_str(m.text_part());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::properties::testing::{density, thickness};

    #[test]
    fn a_long_rejected_reply_is_sent_back_cut_and_says_how_much() {
        assert_eq!(echoed_reply("(steel: 7850 kg/m^3)"), "(steel: 7850 kg/m^3)");
        let exact = "é".repeat(ECHOED_REPLY_CHARS);
        assert_eq!(echoed_reply(&exact), exact, "at the limit, whole");
        // Cut by characters, not bytes: a multi-byte character is never split.
        let long = "é".repeat(ECHOED_REPLY_CHARS + 7);
        let cut = echoed_reply(&long);
        assert!(cut.starts_with(&exact) && cut.ends_with("\n[... 7 more characters of this reply left out]"), "{cut}");
    }

    #[test]
    fn k_is_substituted_in_the_property_prompt_and_in_an_override() {
        let mut d = density();
        d.k = 7;
        let m = proposal_messages(&d, "a mug", Some("List {k} materials"));
        assert_eq!(m[0].text_part(), "List 7 materials");
        assert_eq!(m[1].text_part(), "\"a mug\"");
        assert!(proposal_messages(&d, "a mug", None)[0].text_part().contains("give me 7 materials"));
    }

    #[test]
    fn thickness_asks_for_as_many_materials_as_named_after_the_examples() {
        let names = ["oak".to_string(), "steel".to_string()];
        let m = thickness_messages(&thickness(), "a chair", &names, None);
        assert_eq!(m.len(), 1 + 2 * thickness().examples.len() + 1);
        assert!(m[0].text_part().contains("list of 2 (material: thickness)"));
        assert_eq!(m.last().map(Message::text_part), Some("Caption: \"a chair\" Materials: \"oak, steel\""));
    }
}
