//! Test-only node kinds: small, fast and observable, so engine behaviour (caching, early cutoff,
//! failures, cancellation, resource classes) can be checked through the real binary.

use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Registry, Resource, Value};
use n2p_engine::{NodeContext, Outputs, RegistryError};
use n2p_kinds::language::PropertyTable;

type RunFn = dyn Fn(&NodeContext<'_>) -> Result<Outputs, NodeError> + Send + Sync;

struct Kind {
    schema: NodeSchema,
    run: Box<RunFn>,
    /// The parameter naming the resource class (`cpu`/`gpu`), for kinds whose class follows one.
    resource_param: Option<&'static str>,
}

impl NodeKind for Kind {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }
    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        (self.run)(ctx)
    }
    fn resource(&self, params: &std::collections::BTreeMap<String, Value>) -> Resource {
        match self.resource_param.and_then(|p| params.get(p)).and_then(Value::as_str) {
            Some("gpu") => Resource::Gpu,
            Some("cpu") => Resource::Cpu,
            _ => self.schema.resource,
        }
    }
}

fn kind(schema: NodeSchema, run: impl Fn(&NodeContext<'_>) -> Result<Outputs, NodeError> + Send + Sync + 'static) -> Arc<dyn NodeKind> {
    Arc::new(Kind { schema, run: Box::new(run), resource_param: None })
}

fn text_out(s: impl Into<String>) -> Outputs {
    Outputs::from([("text".to_string(), s.into().into_bytes())])
}

fn input_text(ctx: &NodeContext<'_>, port: &str) -> Result<String, NodeError> {
    let a = ctx.input(port)?;
    String::from_utf8(a.bytes.to_vec()).map_err(|e| NodeError::failed(e.to_string()))
}

fn now_ns() -> u128 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos())
}

/// Sleeps `millis` in small steps, honouring cancellation and reporting progress.
fn sleep_steps(ctx: &NodeContext<'_>, millis: i64) -> Result<(), NodeError> {
    let end = Instant::now() + Duration::from_millis(millis.max(0) as u64);
    let total = millis.max(1) as u64;
    while Instant::now() < end {
        ctx.check_cancelled()?;
        let left = end.saturating_duration_since(Instant::now()).as_millis() as u64;
        ctx.progress(total.saturating_sub(left), total, "sleeping");
        std::thread::sleep(Duration::from_millis(5).min(end.saturating_duration_since(Instant::now())));
    }
    Ok(())
}

/// The built-in properties, with `$N2P_TEST_PROMPT_EDIT` (`property:text`, e.g.
/// `density: Be brief.`) appended to that property's prompt: a prompt edited in the code, for
/// the tests of what such an edit re-runs, without building a second binary.
fn properties() -> PropertyTable {
    let Some((name, text)) =
        std::env::var("N2P_TEST_PROMPT_EDIT").ok().and_then(|e| e.split_once(':').map(|(n, t)| (n.to_string(), t.to_string())))
    else {
        return n2p_kinds::language::builtin_properties();
    };
    Arc::new(move |property: &str| {
        let mut def = n2p_materials::properties::builtin(property)?;
        if property == name {
            def.prompt.push_str(&text);
        }
        Some(def)
    })
}

/// The test kinds plus every built-in kind.
pub fn registry() -> Result<Registry, RegistryError> {
    let mut r = Registry::new();
    n2p_kinds::register_builtins_with(&mut r, properties())?;
    let text = n2p_kinds::artifacts::types::TEXT;

    r.register(kind(
        NodeSchema::new("text", 1, "Outputs its `text` parameter.").param("text", ParamType::Str, None, "the text").output(
            "text",
            text.clone(),
            "the text",
        ),
        |ctx| Ok(text_out(ctx.str_param("text")?)),
    ))?;
    r.register(kind(
        NodeSchema::new("upper", 1, "Upper-cases its input.").input("text", text.clone(), "in").output("text", text.clone(), "out"),
        |ctx| Ok(text_out(input_text(ctx, "text")?.to_uppercase())),
    ))?;
    r.register(kind(
        NodeSchema::new("lower", 1, "Lower-cases its input (so `A` and `a` upstream give the same output: early cutoff).")
            .input("text", text.clone(), "in")
            .output("text", text.clone(), "out"),
        |ctx| Ok(text_out(input_text(ctx, "text")?.to_lowercase())),
    ))?;
    r.register(kind(
        NodeSchema::new("concat", 1, "Joins every input with `sep`.")
            .param("sep", ParamType::Str, Some(Value::Str(",".into())), "separator")
            .many_input("parts", text.clone(), "the parts")
            .output("text", text.clone(), "joined"),
        |ctx| {
            let parts: Vec<String> = ctx.inputs_of("parts").iter().map(|a| String::from_utf8_lossy(&a.bytes).into_owned()).collect();
            Ok(text_out(parts.join(ctx.str_param("sep")?)))
        },
    ))?;
    r.register(kind(
        NodeSchema::new("slow", 1, "Sleeps, then passes its input (or `text`) through.")
            .param("millis", ParamType::int_at_least(0), Some(Value::Int(100)), "how long")
            .param("text", ParamType::Str, Some(Value::Str("slow".into())), "output when no input is wired")
            .optional_input("text", text.clone(), "in")
            .output("text", text.clone(), "out"),
        |ctx| {
            sleep_steps(ctx, ctx.i64_param("millis")?)?;
            let t = if ctx.inputs_of("text").is_empty() { ctx.str_param("text")?.to_string() } else { input_text(ctx, "text")? };
            Ok(text_out(t))
        },
    ))?;
    r.register(kind(
        NodeSchema::new("fail", 1, "Always fails.")
            .param("message", ParamType::Str, Some(Value::Str("it failed".into())), "the error")
            .param("retryable", ParamType::Bool, Some(Value::Bool(false)), "fail as retryable")
            .param("timed_out", ParamType::Bool, Some(Value::Bool(false)), "fail caused by a timed-out connection (retryable by its cause)")
            .optional_input("text", text.clone(), "ignored")
            .output("text", text.clone(), "never produced"),
        |ctx| {
            let msg = ctx.str_param("message")?.to_string();
            if ctx.param("timed_out")?.as_bool() == Some(true) {
                let io = std::io::Error::new(std::io::ErrorKind::TimedOut, "the connection timed out");
                return Err(NodeError::caused_by(msg, io));
            }
            if ctx.param("retryable")?.as_bool() == Some(true) {
                Err(NodeError::retryable(msg))
            } else {
                Err(NodeError::failed_with_help(msg, "this node always fails"))
            }
        },
    ))?;
    r.register(kind(NodeSchema::new("panic", 1, "Panics.").output("text", text.clone(), "never produced"), |_| {
        panic!("deliberate test panic")
    }))?;
    r.register(kind(
        NodeSchema::new("read_file", 1, "Reads a file (volatile: runs unless the file's fingerprint is unchanged).")
            .param("path", ParamType::Path, None, "the file")
            .output("text", text.clone(), "its contents")
            .determinism(Determinism::Volatile),
        |ctx| {
            let p = ctx.str_param("path")?;
            ctx.track_file(std::path::Path::new(p));
            std::fs::read_to_string(p).map(text_out).map_err(|e| NodeError::caused_by(format!("cannot read {p}"), e))
        },
    ))?;
    r.register(kind(
        NodeSchema::new("write_text", 1, "Writes its input to a file (a sink).")
            .param("path", ParamType::Path, None, "the file to write")
            .input("text", text.clone(), "what to write")
            .output("text", text.clone(), "what it wrote")
            .determinism(Determinism::Sink),
        |ctx| {
            let t = input_text(ctx, "text")?;
            ctx.write_file(std::path::Path::new(ctx.str_param("path")?), t.as_bytes())?;
            Ok(text_out(t))
        },
    ))?;
    r.register(kind(
        NodeSchema::new("oracle", 1, "Answers with a fresh nonce each time it runs, like an LLM: recorded.")
            .param("prompt", ParamType::Str, None, "the question")
            .param("millis", ParamType::int_at_least(0), Some(Value::Int(0)), "how long it thinks")
            .output("text", text.clone(), "prompt and nonce")
            .determinism(Determinism::Recorded)
            .resource(Resource::Network),
        |ctx| {
            sleep_steps(ctx, ctx.i64_param("millis")?)?;
            Ok(text_out(format!("{} #{}", ctx.str_param("prompt")?, now_ns())))
        },
    ))?;
    // Like `nerf_train`: the resource class follows the `device` parameter.
    r.register(Arc::new(Kind {
        schema: NodeSchema::new("stamp_device", 1, "Sleeps and outputs its start and end times; runs on the device its parameter names.")
            .param(
                "device",
                ParamType::Choice { options: vec!["cpu".into(), "gpu".into()] },
                Some(Value::Str("cpu".into())),
                "resource class",
            )
            .param("tag", ParamType::Str, Some(Value::Str(String::new())), "makes keys distinct")
            .output("text", text.clone(), "`start end`"),
        run: Box::new(|ctx| {
            let start = now_ns();
            sleep_steps(ctx, 200)?;
            Ok(text_out(format!("{start} {}", now_ns())))
        }),
        resource_param: Some("device"),
    }))?;
    for (name, res) in [("stamp_cpu", Resource::Cpu), ("stamp_gpu", Resource::Gpu)] {
        r.register(kind(
            NodeSchema::new(name, 1, "Sleeps and outputs its start and end times in ns, to observe parallelism.")
                .param("millis", ParamType::int_at_least(0), Some(Value::Int(200)), "how long")
                .param("tag", ParamType::Str, Some(Value::Str(String::new())), "makes keys distinct")
                .output("text", text.clone(), "`start end`")
                .resource(res),
            |ctx| {
                let start = now_ns();
                sleep_steps(ctx, ctx.i64_param("millis")?)?;
                Ok(text_out(format!("{start} {}", now_ns())))
            },
        ))?;
    }
    Ok(r)
}
