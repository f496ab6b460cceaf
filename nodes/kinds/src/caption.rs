//! `caption`: a description of the object, from the scene's metadata, a fixed text or a
//! vision-language model over the canonical view.

use n2p_engine::{NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value};
use n2p_materials::provider::{Content, Message, Request};
use n2p_scene::Scene;

use crate::artifacts::{Caption, SceneArtifact, types};
use crate::files::failed;
use crate::language::{CAPTION_PROMPT, provider, provider_error, styled, with_provider_params};
use crate::params::string as s;

pub struct CaptionKind {
    schema: NodeSchema,
}

impl CaptionKind {
    pub fn new() -> Self {
        let schema = NodeSchema::new("caption", 2, "A description of the object: from the scene's metadata, a fixed text, or a vision-language model shown the canonical view (75th percentile of mask area).")
            .param("source", ParamType::Choice { options: vec!["metadata".into(), "fixed".into(), "vlm".into()] }, s("metadata"), "`metadata`: the scene's own description; `fixed`: `text`; `vlm`: ask a vision-language model (openai provider settings)")
            .param("text", ParamType::Str, s(""), "the caption, for source `fixed`")
            .param("prompt", ParamType::Str, s(CAPTION_PROMPT), "the question asked of a vision-language model")
            .param("max_tokens", ParamType::int_at_least(1), Some(Value::Int(30)), "caption length limit (the reference: 30 new tokens)")
            .input("scene", types::SCENE, "the scene whose canonical view is described")
            .output("caption", types::CAPTION, "the text, the view it describes, and its source");
        Self { schema: with_provider_params(schema, "gpt-4o-mini") }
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
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let view = scene.header.canonical_view();
        let view_name = view.map(|i| scene.header.views[i].name.clone());
        if ctx.str_param("source")? != "vlm" && !ctx.inputs_of("prompt_plugin").is_empty() {
            ctx.note("the prompt plugin is not used: only a vision-language caption (source `vlm`) sends a prompt");
        }
        let (text, source) = match ctx.str_param("source")? {
            "fixed" => {
                let t = ctx.str_param("text")?.trim().to_string();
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
                let mut messages = styled(ctx, "caption", vec![Message::text("user", ctx.str_param("prompt")?)])?;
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
                    model: ctx.str_param("model")?.to_string(),
                    messages,
                    temperature: Some(0.0),
                    seed: None,
                    max_tokens: Some(ctx.i64_param("max_tokens")? as u32),
                    format: n2p_materials::structured::Form::Text,
                    schema: None,
                    proposal: None,
                };
                let p = provider(ctx)?;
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
                (t, format!("vlm:{}", ctx.str_param("model")?))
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
