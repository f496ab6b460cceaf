//! `propose_thickness`: a thickness range per proposed material, for mass integration.

use std::collections::BTreeMap;

use n2p_engine::{KindParams, NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value, kind_params};
use n2p_materials::grammar::Entry;
use n2p_materials::prompt;
use n2p_materials::property::PropertyDef;

use crate::artifacts::{Caption, MaterialDict, types};
use crate::language::{
    AskParams, Llm, PropertyTable, ProviderParams, ask_until_parsed, builtin_properties, derived, language_kind, note_offline, provider,
    reorder, styled,
};
use crate::params::string as s;

kind_params! {
    pub struct Params {
        /// model name (openai and ollama providers)
        model: String = (ParamType::Str, s("gpt-3.5-turbo")),
    }
    include { ask: AskParams, llm: ProviderParams }
}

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
            5,
            "Asks for the thickness of each proposed material (the paper's prompt and four few-shot examples), in metres.",
        )
        .params::<Params>()
        .input("caption", types::CAPTION, "the object's description")
        .input("materials", types::MATERIAL_DICT, "the materials to estimate thicknesses for")
        .output("thickness", types::MATERIAL_DICT, "the same materials, in the same order, with thickness ranges in metres");
        Self { schema: language_kind(schema), properties }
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
        let Ok(p) = Params::from_values(params) else {
            return BTreeMap::new();
        };
        match self.thickness() {
            Ok(prop) => {
                derived(&prop, &prompt::thickness_messages(&prop, "{caption}", &["{materials}".to_string()], p.ask.prompt_override()))
            }
            Err(_) => BTreeMap::new(),
        }
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let materials = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let names = materials.names();
        let mut prop = self.thickness()?;
        prop.k = names.len();
        let params: Params = ctx.typed()?;
        let messages = prompt::thickness_messages(&prop, &caption.text, &names, params.ask.prompt_override());
        let p = provider(ctx, &params.llm)?;
        let llm = Llm { settings: &params.llm, model: &params.model };
        let messages = styled(ctx, "propose_thickness", messages)?;
        let check = |entries: Vec<Entry>| reorder(&names, entries, "thickness");
        let proposal = prompt::proposal(&prop, &caption.text, &names);
        let answer = ask_until_parsed(ctx, (p.as_ref(), &llm, &params.ask), messages, &proposal, &prop, &check, None)?;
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
            model: if p.name() == "offline" { "knowledge-base".into() } else { params.model.clone() },
            replies: answer.replies,
            structured: Some(answer.form.name().to_string()),
        };
        Ok(Outputs::from([("thickness".to_string(), dict.to_bytes()?)]))
    }
}
