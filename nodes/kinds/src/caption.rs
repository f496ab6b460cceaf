//! `caption`: a description of the object, from the scene's metadata, a fixed text or a
//! vision-language model over the canonical view.

use n2p_engine::{NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value, kind_params};
use n2p_materials::provider::{Content, Message, Request};
use n2p_scene::Scene;

use crate::artifacts::{Caption, SceneArtifact, types};
use crate::files::failed;
use crate::language::{CAPTION_PROMPT, ProviderParams, language_kind, provider, provider_error, styled};
use crate::params::string as s;

kind_params! {
    pub struct Params {
        /// `metadata`: the scene's own description; `fixed`: `text`; `vlm`: ask a vision-language model (openai provider settings)
        source: String = (ParamType::Choice { options: vec!["metadata".into(), "fixed".into(), "vlm".into()] }, s("metadata")),
        /// the caption, for source `fixed`
        text: String = (ParamType::Str, s("")),
        /// the question asked of a vision-language model
        prompt: String = (ParamType::Str, s(CAPTION_PROMPT)),
        /// caption length limit (the reference: 30 new tokens)
        max_tokens: i64 = (ParamType::int_at_least(1), Some(Value::Int(30))),
        /// model name (openai and ollama providers)
        model: String = (ParamType::Str, s("gpt-4o-mini")),
    }
    include { llm: ProviderParams }
}

pub struct CaptionKind {
    schema: NodeSchema,
}

impl CaptionKind {
    pub fn new() -> Self {
        let schema = NodeSchema::new("caption", 2, "A description of the object: from the scene's metadata, a fixed text, or a vision-language model shown the canonical view (75th percentile of mask area).")
            .params::<Params>()
            .input("scene", types::SCENE, "the scene whose canonical view is described")
            .output("caption", types::CAPTION, "the text, the view it describes, and its source");
        Self { schema: language_kind(schema) }
    }
}

impl Default for CaptionKind {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for CaptionKind {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let params: Params = ctx.typed()?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let view = scene.header.canonical_view();
        let view_name = view.map(|i| scene.header.views[i].name.clone());
        if params.source != "vlm" && !ctx.inputs_of("prompt_plugin").is_empty() {
            ctx.note("the prompt plugin is not used: only a vision-language caption (source `vlm`) sends a prompt");
        }
        let (text, source) = match params.source.as_str() {
            "fixed" => {
                let t = params.text.trim().to_string();
                if t.is_empty() {
                    return Err(NodeError::failed_with_help(
                        "caption source `fixed` needs `text`",
                        "set the node's `text` parameter, or use source `metadata` or `vlm`",
                    ));
                }
                (t, "fixed".to_string())
            }
            "vlm" => {
                let i = view.ok_or_else(|| NodeError::failed("the scene has no views to describe"))?;
                let img = scene.image(i).map_err(failed)?;
                let mut png = std::io::Cursor::new(Vec::new());
                img.write_to(&mut png, image::ImageFormat::Png)
                    .map_err(|e| NodeError::failed(format!("encoding the canonical view: {e}")))?;
                // A prompt plugin sees the text; the view goes with the last user message after.
                let mut messages = styled(ctx, "caption", vec![Message::text("user", params.prompt.as_str())])?;
                let last_user = messages
                    .iter_mut()
                    .rev()
                    .find(|m| m.role == "user")
                    .ok_or_else(|| NodeError::failed("the prompt plugin returned no user message to attach the canonical view to"))?;
                let text = match &last_user.content {
                    Content::Text(t) => t.clone(),
                    _ => String::new(),
                };
                last_user.content = Content::TextAndImage { text, png: png.into_inner() };
                let req = Request {
                    model: params.model.clone(),
                    messages,
                    temperature: Some(0.0),
                    seed: None,
                    max_tokens: Some(params.max_tokens.max(1) as u32),
                    format: n2p_materials::structured::Form::Text,
                    schema: None,
                    proposal: None,
                };
                let p = provider(ctx, &params.llm)?;
                if p.name() == "offline" {
                    return Err(NodeError::failed_with_help(
                        "caption source `vlm` needs a vision-language model",
                        "set provider=openai with a vision-capable model, or use source `metadata` or `fixed`",
                    ));
                }
                let reply = p.complete(&req).map_err(|e| provider_error(e, "captioning"))?;
                let t = reply.text.trim().to_string();
                if t.is_empty() {
                    return Err(NodeError::retryable("the vision-language model returned an empty caption"));
                }
                (t, format!("vlm:{}", params.model))
            }
            _ => match &scene.header.description {
                Some(d) => (d.clone(), "metadata".to_string()),
                None => {
                    return Err(NodeError::failed_with_help(
                        format!("scene `{}` has no description in its metadata", scene.header.name),
                        "use source `fixed` with a `text`, or `vlm` with a vision-language model",
                    ));
                }
            },
        };
        let c = Caption { format: 1, text, view, view_name, source };
        Ok(Outputs::from([("caption".to_string(), c.to_bytes()?)]))
    }
}
