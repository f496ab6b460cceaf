//! Structured replies: the schema a proposal asks for, the forms a server may accept it in, and
//! the check of a reply given in one of them.
//!
//! Servers differ in what `response_format` they take: OpenAI takes `json_schema` (strict, with
//! an object at the root), llama.cpp's servers `json_object` with a `schema` beside it, some only
//! plain `json_object`, and a few nothing at all. The forms are tried richest first, and a
//! server's refusal of one moves to the next ([`Form::ladder`]); which form a server took is
//! remembered, so later requests start there.

use serde::{Deserialize, Serialize};
use serde_json::{Value as J, json};

use super::grammar::{ParsedReply, parse_reply_noted};
use super::property::PropertyDef;

/// How a reply is asked for: the `structured` parameter of the language kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Structured {
    /// The richest form the server accepts, found by trying.
    Auto,
    JsonSchema,
    JsonObject,
    Text,
}

impl Structured {
    pub const NAMES: [&'static str; 4] = ["auto", "json_schema", "json_object", "text"];

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "auto" => Self::Auto,
            "json_schema" => Self::JsonSchema,
            "json_object" => Self::JsonObject,
            "text" => Self::Text,
            _ => return None,
        })
    }
}

/// One way of asking for a reply, richest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    /// `{"type": "json_schema", "json_schema": {"name", "schema", "strict": true}}` (OpenAI,
    /// vLLM); Ollama's `format` set to the schema.
    JsonSchema,
    /// `{"type": "json_object", "schema": ...}`: llama.cpp's servers constrain decoding to it.
    JsonObjectSchema,
    /// `{"type": "json_object"}`: any JSON object (Ollama: `format: "json"`).
    JsonObject,
    /// No `response_format`: prose, read by the reply grammar.
    Text,
}

impl Form {
    pub const ALL: [Form; 4] = [Form::JsonSchema, Form::JsonObjectSchema, Form::JsonObject, Form::Text];

    pub fn name(self) -> &'static str {
        match self {
            Form::JsonSchema => "json_schema",
            Form::JsonObjectSchema => "json_object+schema",
            Form::JsonObject => "json_object",
            Form::Text => "text",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }

    /// Whether the server is asked to hold the reply to the schema.
    pub fn has_schema(self) -> bool {
        matches!(self, Form::JsonSchema | Form::JsonObjectSchema)
    }

    /// The forms `structured` allows, of those a provider can send (`offered`), richest first.
    pub fn ladder(structured: Structured, offered: &[Form]) -> Vec<Form> {
        let allowed: &[Form] = match structured {
            Structured::Auto => &Form::ALL,
            Structured::JsonSchema => &[Form::JsonSchema],
            Structured::JsonObject => &[Form::JsonObjectSchema, Form::JsonObject],
            Structured::Text => &[Form::Text],
        };
        allowed.iter().copied().filter(|f| offered.contains(f)).collect()
    }
}

/// The schema of a proposal's reply: an object root (OpenAI's strict mode requires one) holding
/// exactly `k` materials, each a name, a low and a high value as numbers in the property's unit
/// (stated in the descriptions), and the unit itself where the property needs one named (Shore
/// A or D). Where the names are fixed (`materials`: thickness), `materials` is an object whose
/// required keys are the names, so each appears exactly once: a list whose names come from an
/// `enum` let a constrained decoder repeat one name and skip another.
pub fn reply_schema(prop: &PropertyDef, k: usize, materials: &[String]) -> J {
    let unit = if prop.unit.is_empty() { "(unitless)".to_string() } else { format!("in {}", prop.unit) };
    let mut value = json!({
        "low": { "type": "number", "description": format!("the lowest plausible {} {unit}", prop.name) },
        "high": { "type": "number", "description": format!("the highest plausible {} {unit}", prop.name) },
    });
    let mut value_required = vec!["low", "high"];
    if prop.unit_required {
        let names: Vec<&str> = prop.units.iter().filter_map(|u| u.names.first().map(String::as_str)).collect();
        value["unit"] = json!({ "type": "string", "enum": names });
        value["low"]["description"] = json!(format!("the lowest plausible {}, in the unit given", prop.name));
        value["high"]["description"] = json!(format!("the highest plausible {}, in the unit given", prop.name));
        value_required.push("unit");
    }
    let materials_schema = if materials.is_empty() {
        let mut properties = json!({ "material": { "type": "string", "description": "the material's name" } });
        let mut required = vec!["material"];
        for key in &value_required {
            properties[*key] = value[*key].clone();
            required.push(key);
        }
        json!({
            "type": "array",
            "minItems": k,
            "maxItems": k,
            "items": { "type": "object", "properties": properties, "required": required, "additionalProperties": false },
        })
    } else {
        let one = json!({ "type": "object", "properties": value, "required": value_required, "additionalProperties": false });
        let by_name: serde_json::Map<String, J> = materials.iter().map(|m| (m.clone(), one.clone())).collect();
        json!({ "type": "object", "properties": by_name, "required": materials, "additionalProperties": false })
    };
    json!({
        "type": "object",
        "properties": { "materials": materials_schema },
        "required": ["materials"],
        "additionalProperties": false,
    })
}

/// A reply to a request in `form`: held to [`reply_schema`]'s shape when the form carried the
/// schema, then read and checked as the grammar reads JSON (units, low <= high, not negative,
/// the property's plausible limits, K materials). A reply that is not JSON at all comes from a
/// server that ignored the format; the grammar reads it as prose, with the same checks.
pub fn parse_structured(reply: &str, form: Form, prop: &PropertyDef, k: usize, materials: &[String]) -> Result<ParsedReply, String> {
    // Only what looks like JSON: prose's quotes need not pair.
    let looks_like_json = matches!(reply.trim_start().chars().next(), Some('{' | '[' | '`'));
    let escaped = if looks_like_json { escape_controls_in_strings(reply) } else { reply.to_string() };
    let reply = escaped.as_str();
    if form.has_schema() {
        let body = reply.trim();
        let body = body.strip_prefix("```json").or_else(|| body.strip_prefix("```")).map_or(body, |b| b.trim_end_matches('`')).trim();
        match serde_json::from_str::<J>(body) {
            Ok(v) => check_shape(&v, prop, k, materials)?,
            Err(e) => {
                let why = if body.starts_with('{') || body.starts_with('[') { format!(" (broken JSON: {e})") } else { String::new() };
                return parse_reply_noted(reply, prop, Some(k))
                    .map_err(|g| format!("the reply is not the JSON asked for{why}, and as prose: {g}"));
            }
        }
    }
    parse_reply_noted(reply, prop, Some(k)).map_err(|e| e.to_string())
}

/// The reply with raw control characters inside JSON strings escaped (`\n` for a newline):
/// some constrained decoders let a model break a line inside a name, which strict JSON refuses.
/// Text outside strings is left as it is.
fn escape_controls_in_strings(reply: &str) -> String {
    let mut out = String::with_capacity(reply.len());
    let (mut in_string, mut escaped) = (false, false);
    for c in reply.chars() {
        if in_string && !escaped && (c as u32) < 0x20 {
            match c {
                '\n' => out.push_str("\\n"),
                '\r' => out.push_str("\\r"),
                '\t' => out.push_str("\\t"),
                other => out.push_str(&format!("\\u{:04x}", other as u32)),
            }
            continue;
        }
        out.push(c);
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        }
    }
    out
}

/// Whether a JSON reply has the shape the schema asks for; says what is not.
fn check_shape(v: &J, prop: &PropertyDef, k: usize, materials: &[String]) -> Result<(), String> {
    let root = v.as_object().ok_or("the reply is not a JSON object with `materials`")?;
    if let Some(extra) = root.keys().find(|key| *key != "materials") {
        return Err(format!("the reply has a field `{extra}` besides `materials`"));
    }
    if !materials.is_empty() {
        let by_name = root.get("materials").and_then(J::as_object).ok_or("the reply has no `materials` object of the names")?;
        if let Some(extra) = by_name.keys().find(|key| !materials.contains(key)) {
            return Err(format!("`materials` names `{extra}`, not one of {}", materials.join(", ")));
        }
        for name in materials {
            let value = by_name.get(name).ok_or_else(|| format!("`materials` gives nothing for `{name}`"))?;
            check_value(value, name, prop, &["low", "high", "unit"])?;
        }
        return Ok(());
    }
    let list = root.get("materials").and_then(J::as_array).ok_or("the reply has no `materials` list")?;
    if list.len() != k {
        return Err(format!("`materials` holds {} entries, the schema asks for {k}", list.len()));
    }
    for (i, item) in list.iter().enumerate() {
        let o = item.as_object().ok_or_else(|| format!("material {} is not an object", i + 1))?;
        let name = o.get("material").and_then(J::as_str).filter(|s| !s.trim().is_empty());
        let name = name.ok_or_else(|| format!("material {} has no `material` name", i + 1))?;
        check_value(item, name, prop, &["material", "low", "high", "unit"])?;
    }
    Ok(())
}

/// One material's value as the schema has it: numbers `low` and `high`, a `unit` exactly where
/// the property needs one, and no field outside `allowed`.
fn check_value(v: &J, name: &str, prop: &PropertyDef, allowed: &[&str]) -> Result<(), String> {
    let o = v.as_object().ok_or_else(|| format!("`{name}` is not an object"))?;
    for field in ["low", "high"] {
        match o.get(field) {
            Some(J::Number(_)) => {}
            Some(other) => return Err(format!("`{name}`: `{field}` is {other}, not a number")),
            None => return Err(format!("`{name}` has no `{field}`")),
        }
    }
    if prop.unit_required && !o.get("unit").is_some_and(J::is_string) {
        return Err(format!("`{name}` has no `unit`"));
    }
    if let Some(extra) = o.keys().find(|key| !allowed.contains(&key.as_str()) || (*key == "unit" && !prop.unit_required)) {
        return Err(format!("`{name}` has a field `{extra}` the schema does not have"));
    }
    Ok(())
}

/// Whether an error reply refuses the reply format rather than the request: HTTP 400 or 422, or
/// a 500 whose body names `response_format` (llama-cpp-python's validation error).
pub fn is_format_refusal(status: u16, body: &str) -> bool {
    matches!(status, 400 | 422) || (status == 500 && body.contains("response_format"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::properties::builtin;

    fn density() -> PropertyDef {
        builtin("density").expect("built in")
    }

    #[test]
    fn the_schema_has_an_object_root_and_exactly_k_materials() {
        let s = reply_schema(&density(), 3, &[]);
        assert_eq!(s["type"], "object");
        assert_eq!(s["properties"]["materials"]["minItems"], 3);
        assert_eq!(s["properties"]["materials"]["maxItems"], 3);
        assert!(s["properties"]["materials"]["items"]["properties"]["low"]["description"].as_str().expect("desc").contains("kg/m^3"));
        // Fixed names: each a required key, so each appears exactly once.
        let fixed = reply_schema(&density(), 2, &["oak".into(), "steel".into()]);
        let m = &fixed["properties"]["materials"];
        assert_eq!(
            (m["type"].clone(), m["required"].clone(), m["additionalProperties"].clone()),
            (json!("object"), json!(["oak", "steel"]), json!(false))
        );
        assert_eq!(m["properties"]["steel"]["required"], json!(["low", "high"]));
        let keys: Vec<&String> = m["properties"]["steel"]["properties"].as_object().expect("value").keys().collect();
        assert_eq!(keys, ["low", "high"], "low before high, as a constrained decoder writes them");
        let hardness = builtin("hardness").expect("built in");
        let h = reply_schema(&hardness, 2, &[]);
        assert_eq!(h["properties"]["materials"]["items"]["required"], json!(["material", "low", "high", "unit"]));
    }

    #[test]
    fn a_structured_reply_is_held_to_the_schema_then_to_the_grammar_checks() {
        let d = density();
        let good = r#"{"materials": [{"material": "oak", "low": 600, "high": 900}, {"material": "steel", "low": 7800, "high": 8000}]}"#;
        let entries = parse_structured(good, Form::JsonSchema, &d, 2, &[]).expect("parses").entries;
        assert_eq!(entries[1].name, "steel");
        assert_eq!(entries[0].low, 600.0);
        let cases = [
            (r#"[{"material": "oak", "low": 600, "high": 900}]"#, "not a JSON object"),
            (r#"{"materials": [{"material": "oak", "low": 600, "high": 900}]}"#, "holds 1 entries, the schema asks for 2"),
            (
                r#"{"materials": [{"material": "oak", "low": "600", "high": 900}, {"material": "ash", "low": 1, "high": 2}]}"#,
                "not a number",
            ),
            (
                r#"{"materials": [{"material": "oak", "low": 900, "high": 600}, {"material": "ash", "low": 600, "high": 700}]}"#,
                "above high",
            ),
            (r#"{"materials": [{"material": "oak", "low": -1, "high": 600}, {"material": "ash", "low": 600, "high": 700}]}"#, "negative"),
            (r#"{"materials": [{"material": "oak", "low": 6e6, "high": 7e6}, {"material": "ash", "low": 600, "high": 700}]}"#, "plausible"),
            (r#"{"materials": [{"material": "", "low": 1, "high": 2}, {"material": "ash", "low": 600, "high": 700}]}"#, "no `material`"),
            (r#"{"materials": [], "note": "x"}"#, "besides `materials`"),
            ("oak is about 700 kg/m^3", "not the JSON asked for"),
            ("```json\n{\"materials\": [{\"material\": \"oak\", \"low\": 1, \"high\": 2}]}\n```", "holds 1 entries"),
        ];
        for (reply, want) in cases {
            let e = parse_structured(reply, Form::JsonSchema, &d, 2, &[]).expect_err(reply);
            assert!(e.contains(want), "{reply}: {e}");
        }
        // Prose from a server that ignored the format is read by the grammar.
        assert_eq!(
            parse_structured("(oak: 600-900 kg/m^3); (steel: 7900 kg/m^3)", Form::JsonSchema, &d, 2, &[]).expect("prose").entries.len(),
            2
        );
        // Plain json_object carries no schema: any JSON the grammar reads will do.
        let loose = r#"{"oak": "600-900 kg/m^3", "steel": 7900}"#;
        assert_eq!(parse_structured(loose, Form::JsonObject, &d, 2, &[]).expect("grammar").entries.len(), 2);
        assert!(parse_structured(loose, Form::JsonObjectSchema, &d, 2, &[]).is_err());
        let fixed = ["oak".to_string(), "steel".to_string()];
        let named = r#"{"materials": {"oak": {"low": 600, "high": 900}, "steel": {"low": 7800, "high": 8000}}}"#;
        let r = parse_structured(named, Form::JsonSchema, &d, 2, &fixed).expect("named");
        assert_eq!(r.entries.iter().map(|e| (e.name.as_str(), e.low)).collect::<Vec<_>>(), [("oak", 600.0), ("steel", 7800.0)]);
        for (reply, want) in [
            (named.replace("steel", "iron"), "names `iron`, not one of oak, steel"),
            (r#"{"materials": {"oak": {"low": 600, "high": 900}}}"#.to_string(), "gives nothing for `steel`"),
            (good.to_string(), "no `materials` object of the names"),
            (named.replace("900", "500"), "`oak`: low 600 is above high 500"),
        ] {
            let e = parse_structured(&reply, Form::JsonSchema, &d, 2, &fixed).expect_err(&reply);
            assert!(e.contains(want), "{reply}: {e}");
        }
    }

    #[test]
    fn a_line_break_inside_a_name_is_escaped_not_refused() {
        let reply = "{\"materials\": [{\"material\": \"oak\nwood\", \"low\": 600, \"high\": 900}]}\n";
        let entries = parse_structured(reply, Form::JsonSchema, &density(), 1, &[]).expect("parses").entries;
        assert_eq!(entries[0].name, "oak\nwood");
        assert_eq!(escape_controls_in_strings("{\"a\": \"x\\\"\ty\"}\n"), "{\"a\": \"x\\\"\\ty\"}\n");
    }

    #[test]
    fn the_ladder_keeps_the_forms_a_setting_allows_and_a_provider_sends() {
        assert_eq!(Form::ladder(Structured::Auto, &Form::ALL), Form::ALL.to_vec());
        assert_eq!(Form::ladder(Structured::JsonObject, &Form::ALL), [Form::JsonObjectSchema, Form::JsonObject]);
        assert_eq!(Form::ladder(Structured::Auto, &[Form::Text]), [Form::Text]);
        assert!(Form::ladder(Structured::JsonSchema, &[Form::JsonObject, Form::Text]).is_empty());
        for f in Form::ALL {
            assert_eq!(Form::from_name(f.name()), Some(f));
        }
    }

    #[test]
    fn refusals_of_the_format_are_told_from_other_errors() {
        assert!(is_format_refusal(400, r#"{"error": {"message": "Invalid schema for response_format"}}"#));
        assert!(is_format_refusal(422, "{}"));
        assert!(is_format_refusal(
            500,
            r#"{"detail": [{"loc": ["body", "response_format", "type"], "msg": "Input should be 'text' or 'json_object'"}]}"#
        ));
        assert!(!is_format_refusal(500, "internal error"));
        assert!(!is_format_refusal(429, "slow down"));
    }
}
