//! `n2p plugin try FILE.wasm`: a plugin's part of the work without a graph, for the edit, build,
//! try loop of a plugin author. A property plugin shows the messages it would have sent and
//! parses a reply; a prompt plugin shows its transform of the messages a node sends; a provider
//! plugin completes those messages against a server the user names.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};

use super::exit;
use crate::output;
use n2p_plugin_host::{Parsed, PluginKind};

#[derive(clap::Args)]
pub(crate) struct TryArgs {
    /// The component (`n2p plugin build` prints its path).
    file: PathBuf,
    /// The caption the messages are about.
    #[arg(long, default_value = "a white ceramic coffee mug with a handle")]
    caption: String,
    /// Property plugins: a reply to parse, as an LLM would write it.
    #[arg(long)]
    reply: Option<String>,
    /// Property plugins: the materials named in the user message (repeat for several).
    #[arg(long = "material")]
    materials: Vec<String>,
    /// Property plugins: K, the number of materials asked for (default: the plugin's).
    #[arg(long)]
    k: Option<u32>,
    /// Provider plugins: the API root to send to (granted for this try only).
    #[arg(long)]
    base_url: Option<String>,
    /// Provider plugins: the model to ask.
    #[arg(long, default_value = "")]
    model: String,
    /// Provider plugins: an environment variable the plugin declares as a secret, granted for
    /// this try (repeat for several); a declared secret not named here is not granted.
    #[arg(long = "allow-secret", value_name = "NAME")]
    allow_secrets: Vec<String>,
}

/// The scaffold's placeholders a plugin still carries (its description, a property's unit).
pub(crate) fn placeholders_left(p: &n2p_plugin_host::Plugin) -> Vec<String> {
    let open = |s: &str| s.trim_start().starts_with('<') && s.trim_end().ends_with('>');
    let mut left = Vec::new();
    if open(&p.manifest.description) {
        left.push(format!("the description is still the scaffold's placeholder `{}`: say what the plugin is", p.manifest.description));
    }
    if p.kind == n2p_plugin_host::PluginKind::Property
        && let Ok(d) = p.definition()
        && open(&d.unit)
    {
        left.push(format!("the unit is still the scaffold's placeholder `{}`: name the property's unit (e.g. GPa)", d.unit));
    }
    left
}

fn show(role: &str, content: &str) {
    println!("--- {role} ---\n{content}");
}

/// The messages `propose_materials` sends for `caption`, shaped by a property's prompts.
fn messages(system: String, user: String) -> Vec<n2p_plugin_host::Message> {
    vec![
        n2p_plugin_host::Message { role: "system".into(), content: system },
        n2p_plugin_host::Message { role: "user".into(), content: user },
    ]
}

pub(crate) fn plugin_try(args: TryArgs) -> Result<u8> {
    let bytes = std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let plugin = match n2p_kinds::plugin::load_component(&bytes, &args.file.display().to_string()) {
        Ok(p) => p,
        Err(e) => {
            output::eprint_line(&format!("error: {e}"));
            return Ok(exit::ERROR);
        }
    };
    let m = &plugin.manifest;
    println!("{} {} ({} plugin): {}", m.name, m.version, plugin.kind.as_str(), m.description);
    let fail = |e: n2p_plugin_host::PluginError| {
        output::eprint_line(&format!("error: {e}"));
        Ok(exit::ERROR)
    };
    match plugin.kind {
        PluginKind::Property => {
            let def = match plugin.definition() {
                Ok(d) => d,
                Err(e) => return fail(e),
            };
            let k = args.k.unwrap_or(def.k);
            println!(
                "property `{}` in {}, K {k}, T {}, {}",
                def.name,
                def.unit,
                def.temperature,
                if def.integrated { "integrated" } else { "per point" }
            );
            println!("unit {}", n2p_materials::reply_units::describe_declared(&def.unit));
            for warning in placeholders_left(&plugin) {
                output::eprint_line(&format!("warning: {warning}"));
            }
            let (system, user) = match (plugin.system_prompt(k), plugin.user_message(&args.caption, &args.materials)) {
                (Ok(s), Ok(u)) => (s, u),
                (Err(e), _) | (_, Err(e)) => return fail(e),
            };
            show("system", &system);
            show("user", &user);
            let Some(reply) = args.reply else {
                println!("(give --reply \"...\" to parse a reply)");
                return Ok(exit::OK);
            };
            let parsed = match plugin.parse(&reply) {
                Ok(p) => p,
                Err(e) => return fail(e),
            };
            let entries: Vec<(String, f64, f64)> = match parsed {
                Parsed::Materials(list) => {
                    println!("parsed by the plugin:");
                    list.into_iter().map(|m| (m.name, m.low, m.high)).collect()
                }
                Parsed::UseHostGrammar => {
                    let prop = n2p_kinds::plugin_adapters::property_def(&plugin, k as usize).map_err(|e| anyhow::anyhow!("{e}"))?;
                    match n2p_materials::grammar::parse_reply_noted(&reply, &prop, Some(k as usize)) {
                        Ok(r) => {
                            println!("parsed by n2p's reply grammar:");
                            for note in n2p_materials::reply_units::notes(&prop, &r.conversions) {
                                println!("note: {note}");
                            }
                            r.entries.into_iter().map(|e| (e.name, e.low, e.high)).collect()
                        }
                        Err(e) => {
                            output::eprint_line(&format!("error: the reply does not parse: {e}"));
                            return Ok(exit::ERROR);
                        }
                    }
                }
                Parsed::Invalid(why) => {
                    output::eprint_line(&format!("error: the plugin refused the reply: {why}"));
                    return Ok(exit::ERROR);
                }
            };
            for (name, low, high) in entries {
                let r = n2p_materials::reply_units::round;
                println!("  {name}: {}-{} {}", r(low), r(high), def.unit);
            }
            Ok(exit::OK)
        }
        PluginKind::Prompt => {
            let before = messages(
                "You will be provided with captions that each describe an image of an object. ...".into(),
                format!("Caption: \"{}\"", args.caption),
            );
            let after = match plugin.transform("propose_materials", &before) {
                Ok(m) => m,
                Err(e) => return fail(e),
            };
            println!("what `propose_materials` would send after the plugin's transform:");
            for msg in after {
                show(&msg.role, &msg.content);
            }
            Ok(exit::OK)
        }
        PluginKind::Provider => {
            let Some(base_url) = args.base_url else {
                output::eprint_line("error: a provider plugin needs --base-url: the API root of the server to try it against");
                return Ok(exit::ERROR);
            };
            // This try grants what the user named: the server, and the secrets named with
            // --allow-secret (never every secret the plugin declares).
            let names = |secrets: &mut dyn Iterator<Item = &String>| secrets.map(|s| output::escape(s)).collect::<Vec<_>>();
            if let Some(extra) = args.allow_secrets.iter().find(|s| !m.secrets.contains(s)) {
                let declared = names(&mut m.secrets.iter());
                output::eprint_line(&format!(
                    "error: --allow-secret {}: the plugin declares no such secret (it declares: {})",
                    output::escape(extra),
                    if declared.is_empty() { "none".to_string() } else { declared.join(", ") }
                ));
                return Ok(exit::ERROR);
            }
            let withheld = names(&mut m.secrets.iter().filter(|s| !args.allow_secrets.contains(s)));
            if let Some(first) = withheld.first() {
                output::eprint_line(&format!(
                    "note: not granted: {} (declared by the plugin; grant with --allow-secret {first})",
                    withheld.join(", ")
                ));
            }
            let grants = n2p_plugin_host::Grants { http: vec![base_url.clone()], secrets: args.allow_secrets.clone() };
            let req = n2p_plugin_host::CompletionRequest {
                base_url: base_url.clone(),
                model: args.model.clone(),
                messages: messages("Answer in one line.".into(), format!("Caption: \"{}\". What is it made of?", args.caption)),
                temperature: 0.0,
                max_tokens: 128,
                seed: Some(0),
            };
            match plugin.complete(&req, &grants, Duration::from_secs(60)) {
                Ok(c) => {
                    show("reply", &c.text);
                    println!("tokens: {} in, {} out", c.prompt_tokens, c.completion_tokens);
                    Ok(exit::OK)
                }
                Err(e) => fail(e),
            }
        }
    }
}
