//! `propose_thickness`: a thickness range per proposed material, for mass integration.

use std::collections::BTreeMap;

use n2p_engine::{NodeContext, NodeError, NodeKind, NodeSchema, Outputs, Value};
use n2p_materials::grammar::Entry;
use n2p_materials::prompt;
use n2p_materials::property::PropertyDef;

use crate::artifacts::{Caption, MaterialDict, types};
use crate::language::{
    PropertyTable, ask_until_parsed, builtin_properties, derived, note_offline, proposal_params, provider, reorder, styled,
    with_provider_params,
};

pub struct ProposeThickness {
    schema: NodeSchema,
    properties: PropertyTable,
}

impl ProposeThickness {
    pub fn new() -> Self {
        Self::with_properties(builtin_properties())
    }

    /// The kind with the thickness property from `properties`.
    pub fn with_properties(properties: PropertyTable) -> Self {
        let schema = NodeSchema::new(
            "propose_thickness",
            4,
            "Asks for the thickness of each proposed material (the paper's prompt and four few-shot examples), in metres.",
        )
        .input("caption", types::CAPTION, "the object's description")
        .input("materials", types::MATERIAL_DICT, "the materials to estimate thicknesses for")
        .output("thickness", types::MATERIAL_DICT, "the same materials, in the same order, with thickness ranges in metres");
        Self { schema: with_provider_params(proposal_params(schema), "gpt-3.5-turbo"), properties }
    }
}

impl ProposeThickness {
    fn thickness(&self) -> Result<PropertyDef, NodeError> {
        (self.properties)("thickness").ok_or_else(|| NodeError::failed("the thickness property is not built in"))
    }
}

impl Default for ProposeThickness {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ProposeThickness {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    /// The prompt and few-shot examples it sends (the caption and materials as placeholders) and
    /// the property's definition.
    fn derived_key_inputs(&self, params: &BTreeMap<String, Value>) -> BTreeMap<String, String> {
        let prompt_override = params.get("prompt").and_then(Value::as_str).filter(|p| !p.is_empty());
        match self.thickness() {
            Ok(prop) => derived(&prop, &prompt::thickness_messages(&prop, "{caption}", &["{materials}".to_string()], prompt_override)),
            Err(_) => BTreeMap::new(),
        }
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let materials = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let names = materials.names();
        let mut prop = self.thickness()?;
        prop.k = names.len();
        let prompt = ctx.str_param("prompt")?;
        let messages = prompt::thickness_messages(&prop, &caption.text, &names, (!prompt.is_empty()).then_some(prompt));
        let p = provider(ctx)?;
        let messages = styled(ctx, "propose_thickness", messages)?;
        let check = |entries: Vec<Entry>| reorder(&names, entries, "thickness");
        let proposal = prompt::proposal(&prop, &caption.text, &names);
        let answer = ask_until_parsed(ctx, p.as_ref(), messages, &proposal, &prop, &check, None)?;
        note_offline(ctx, p.as_ref(), "the thicknesses");
        if p.name() == "offline" {
            // Which kind-of-object entry narrowed each thickness, or that none did.
            ctx.note(n2p_materials::kb::thickness_note(&caption.text, &names));
        }
        let dict = MaterialDict {
            format: 1,
            property: prop.name.clone(),
            unit: prop.unit.clone(),
            temperature: materials.temperature,
            integrated: true,
            entries: answer.entries,
            provider: p.name().to_string(),
            model: if p.name() == "offline" { "knowledge-base".into() } else { ctx.str_param("model")?.to_string() },
            replies: answer.replies,
            structured: Some(answer.form.name().to_string()),
        };
        Ok(Outputs::from([("thickness".to_string(), dict.to_bytes()?)]))
    }
}
