//! `propose_materials`: K candidate materials with value ranges of a property, from an LLM or
//! the offline knowledge base.

use std::collections::BTreeMap;

use n2p_engine::{KindParams, NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value, kind_params};
use n2p_materials::grammar::Entry;
use n2p_materials::property::PropertyDef;
use n2p_materials::{prompt, properties};
use n2p_plugin_host::PluginKind;

use crate::artifacts::{Caption, MaterialDict, types};
use crate::language::{
    AskParams, Llm, PropertyTable, ProviderParams, ask_until_parsed, builtin_properties, derived, language_kind, note_offline, provider,
    reorder, required_plugin, styled,
};
use crate::params::string as s;

/// The built-in properties a node can propose (thickness has its own kind), and `plugin`.
fn property_names() -> Vec<String> {
    let mut names: Vec<String> = properties::names().filter(|n| *n != "thickness").map(String::from).collect();
    names.push("plugin".into());
    names
}

kind_params! {
    pub struct Params {
        /// which property (its prompt, K, units and regression temperature); `plugin`: the property plugin wired to `plugin`
        property: String = (ParamType::Choice { options: property_names() }, s("density")),
        /// how many materials; 0 takes the property's K (density 5, friction and hardness 3)
        k: i64 = (ParamType::int_at_least(0), Some(Value::Int(0))),
        /// model name (openai and ollama providers)
        model: String = (ParamType::Str, s("gpt-3.5-turbo")),
    }
    include { ask: AskParams, llm: ProviderParams }
}

pub struct ProposeMaterials {
    schema: NodeSchema,
    properties: PropertyTable,
}

impl ProposeMaterials {
    pub fn new() -> Self {
        Self::with_properties(builtin_properties())
    }

    /// The kind with its built-in properties from `properties`.
    pub fn with_properties(properties: PropertyTable) -> Self {
        let schema = NodeSchema::new("propose_materials", 5, "Asks an LLM (or the offline knowledge base) for K candidate materials of the captioned object with their value ranges of a property.")
            .params::<Params>()
            .input("caption", types::CAPTION, "the object's description")
            .optional_input("plugin", types::PLUGIN, "a property plugin, for property=plugin")
            .optional_input("materials", types::MATERIAL_DICT, "fix the materials to these (a plugin property asks for their values, as the paper does for Young's modulus)")
            .output("materials", types::MATERIAL_DICT, "names and value ranges in the property's unit, with the raw replies");
        Self { schema: language_kind(schema), properties }
    }
}

impl Default for ProposeMaterials {
    fn default() -> Self {
        Self::new()
    }
}

impl ProposeMaterials {
    /// A built-in property's definition with K from the `k` parameter (0: the property's own).
    fn builtin_with_k(&self, name: &str, k: usize) -> Result<PropertyDef, NodeError> {
        let mut prop = (self.properties)(name).ok_or_else(|| NodeError::failed(format!("unknown property `{name}`")))?;
        if k > 0 {
            prop.k = k;
        }
        Ok(prop)
    }
}

impl NodeKind for ProposeMaterials {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    /// The prompt a built-in property sends and its definition (K, units, limits, regression
    /// temperature), so an edit of either in the code re-runs exactly the nodes it touches; a
    /// plugin property's enter the key through the plugin's digest.
    fn derived_key_inputs(&self, params: &BTreeMap<String, Value>) -> BTreeMap<String, String> {
        let Ok(p) = Params::from_values(params) else {
            return BTreeMap::new();
        };
        match self.builtin_with_k(&p.property, p.k.max(0) as usize) {
            Ok(prop) => derived(&prop, &prompt::proposal_messages(&prop, "{caption}", p.ask.prompt_override())),
            Err(_) => BTreeMap::new(),
        }
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let params: Params = ctx.typed()?;
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let name = params.property.as_str();
        let k = params.k.max(0) as usize;
        let fixed = ctx.inputs_of("materials").first().map(MaterialDict::from_artifact).transpose()?.map(|d| d.names());
        let prompt = params.ask.prompt.as_str();
        let (prop, messages, plugin) = if name == "plugin" {
            let loaded = required_plugin(ctx, "plugin", PluginKind::Property, "property=plugin")?;
            let k = fixed.as_ref().map_or(k, Vec::len);
            let prop = crate::plugin_adapters::property_def(&loaded.plugin, k)?;
            let user = loaded.plugin.user_message(&caption.text, fixed.as_deref().unwrap_or(&[])).map_err(crate::plugin::plugin_error)?;
            let messages = prompt::plugin_proposal_messages(&prop, user, (!prompt.is_empty()).then_some(prompt));
            (prop, messages, Some(loaded.plugin))
        } else {
            if fixed.is_some() {
                return Err(NodeError::failed_with_help(
                    "the `materials` input fixes the materials of plugin properties",
                    "the built-in properties propose their own materials; drop the input",
                ));
            }
            let prop = self.builtin_with_k(name, k)?;
            let messages = prompt::proposal_messages(&prop, &caption.text, (!prompt.is_empty()).then_some(prompt));
            (prop, messages, None)
        };
        let messages = styled(ctx, "propose_materials", messages)?;
        let p = provider(ctx, &params.llm)?;
        let llm = Llm { settings: &params.llm, model: &params.model };
        let check = |entries: Vec<Entry>| match &fixed {
            Some(w) => reorder(w, entries, &prop.name),
            None => Ok(entries),
        };
        let proposal = prompt::proposal(&prop, &caption.text, fixed.as_deref().unwrap_or(&[]));
        let answer = ask_until_parsed(ctx, (p.as_ref(), &llm, &params.ask), messages, &proposal, &prop, &check, plugin.as_deref())?;
        note_offline(ctx, p.as_ref(), &format!("the {} materials", prop.name));
        let dict = MaterialDict {
            format: 1,
            property: prop.name.clone(),
            unit: prop.unit.clone(),
            temperature: prop.temperature,
            integrated: prop.integrated,
            entries: answer.entries,
            provider: p.name().to_string(),
            model: if p.name() == "offline" { "knowledge-base".into() } else { params.model.clone() },
            replies: answer.replies,
            structured: Some(answer.form.name().to_string()),
        };
        Ok(Outputs::from([("materials".to_string(), dict.to_bytes()?)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::defaults;

    /// The key holds the text actually sent: the paper's prompt with K, or the override; a plugin
    /// property's enters through the plugin's digest instead.
    #[test]
    fn the_prompt_sent_is_a_derived_key_input() {
        let kind = ProposeMaterials::new();
        let mut params = defaults(&kind);
        let paper = kind.derived_key_inputs(&params);
        let density = properties::builtin("density").expect("built in");
        assert!(paper["prompt sent"].starts_with(&prompt::sent_text(&prompt::proposal_messages(&density, "{caption}", None))));
        assert!(paper["prompt sent"].contains("give me 5 materials"));
        params.insert("k".into(), Value::Int(3));
        let k3 = kind.derived_key_inputs(&params);
        assert!(k3["prompt sent"].contains("give me 3 materials"));
        params.insert("prompt".into(), Value::Str("List {k} materials.".into()));
        assert!(kind.derived_key_inputs(&params)["prompt sent"].starts_with("system: List 3 materials.\n"));
        params.insert("property".into(), Value::Str("plugin".into()));
        assert!(kind.derived_key_inputs(&params).is_empty());
        // An edited table (a prompt edited in the code) changes the text, and so the key.
        let edited = ProposeMaterials::with_properties(std::sync::Arc::new(|name: &str| {
            properties::builtin(name).map(|mut d| {
                d.prompt.push_str(" Be brief.");
                d
            })
        }));
        assert_ne!(edited.derived_key_inputs(&defaults(&edited))["prompt sent"], paper["prompt sent"]);
        // A node with its own prompt never sends the built-in one: the edit leaves its key alone.
        let mut custom = defaults(&kind);
        custom.insert("prompt".into(), Value::Str("List {k} materials.".into()));
        assert_eq!(edited.derived_key_inputs(&custom), kind.derived_key_inputs(&custom));
        // The retry message is sent text too.
        assert!(paper["prompt sent"].contains("Answer again with exactly 5 (material: value) pairs"));
    }
}
