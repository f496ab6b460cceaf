//! Guests' log lines as tracing events: one leaked callsite per plugin and level, with target
//! `plugin::<name>`, so `RUST_LOG=plugin::youngs_modulus=debug` filters one plugin.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

/// Tracing targets must be `'static`; plugin names arrive at run time. Each (plugin, level) gets
/// one leaked callsite with target `plugin::<name>`, registered once, so `RUST_LOG=plugin::mine=debug`
/// filters plugin logs like any other target.
struct PluginCallsite {
    meta: OnceLock<&'static tracing::Metadata<'static>>,
}

impl tracing::callsite::Callsite for PluginCallsite {
    fn set_interest(&self, _: tracing::subscriber::Interest) {}
    fn metadata(&self) -> &tracing::Metadata<'_> {
        self.meta.get().copied().unwrap_or_else(|| unreachable_meta())
    }
}

fn unreachable_meta() -> &'static tracing::Metadata<'static> {
    // Only reached if a subscriber asks before `callsite` finished building (it cannot: the
    // callsite is registered after its metadata is set).
    static CS: PluginCallsite = PluginCallsite { meta: OnceLock::new() };
    static META: OnceLock<tracing::Metadata<'static>> = OnceLock::new();
    META.get_or_init(|| {
        tracing::Metadata::new(
            "plugin log",
            "plugin",
            tracing::Level::TRACE,
            None,
            None,
            None,
            tracing::field::FieldSet::new(&["message", "target_in_plugin"], tracing::callsite::Identifier(&CS)),
            tracing::metadata::Kind::EVENT,
        )
    })
}

fn callsite(plugin: &str, level: tracing::Level) -> &'static tracing::Metadata<'static> {
    static SITES: OnceLock<Mutex<HashMap<(String, tracing::Level), &'static tracing::Metadata<'static>>>> = OnceLock::new();
    let sites = SITES.get_or_init(|| Mutex::new(HashMap::new()));
    let mut map = match sites.lock() {
        Ok(m) => m,
        Err(p) => p.into_inner(),
    };
    if let Some(m) = map.get(&(plugin.to_string(), level)) {
        return m;
    }
    let cs: &'static PluginCallsite = Box::leak(Box::new(PluginCallsite { meta: OnceLock::new() }));
    let target: &'static str = Box::leak(format!("plugin::{plugin}").into_boxed_str());
    let meta: &'static tracing::Metadata<'static> = Box::leak(Box::new(tracing::Metadata::new(
        "plugin log",
        target,
        level,
        None,
        None,
        None,
        tracing::field::FieldSet::new(&["message", "target_in_plugin"], tracing::callsite::Identifier(cs)),
        tracing::metadata::Kind::EVENT,
    )));
    let _ = cs.meta.set(meta);
    tracing::callsite::register(cs);
    map.insert((plugin.to_string(), level), meta);
    meta
}

pub(crate) fn log_line(plugin: &str, level: u8, target: &str, message: &str) {
    let level = match level {
        0 => tracing::Level::TRACE,
        1 => tracing::Level::DEBUG,
        2 => tracing::Level::INFO,
        3 => tracing::Level::WARN,
        _ => tracing::Level::ERROR,
    };
    let meta = callsite(plugin, level);
    if !tracing::dispatcher::get_default(|d| d.enabled(meta)) {
        return;
    }
    let fields = meta.fields();
    let (Some(m), Some(t)) = (fields.field("message"), fields.field("target_in_plugin")) else { return };
    let msg = format_args!("{message}");
    let values: [(&tracing::field::Field, Option<&dyn tracing::field::Value>); 2] = [(&m, Some(&msg)), (&t, Some(&target))];
    tracing::Event::dispatch(meta, &fields.value_set(&values));
}

/// Bytes of log text one call may write: a guest that logs in a loop fills no disk.
pub(crate) const LOG_BYTES_PER_CALL: usize = 64 * 1024;

/// What one call has logged, and whether its log was cut.
#[derive(Debug, Default)]
pub(crate) struct Budget {
    used: usize,
    cut: bool,
}

/// What to do with a line.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Admit {
    Line,
    /// Over the budget, for the first time: say so, once.
    CutNow,
    Drop,
}

impl Budget {
    pub(crate) fn admit(&mut self, bytes: usize) -> Admit {
        if self.cut {
            return Admit::Drop;
        }
        self.used = self.used.saturating_add(bytes);
        if self.used <= LOG_BYTES_PER_CALL {
            return Admit::Line;
        }
        self.cut = true;
        Admit::CutNow
    }
}

macro_rules! log_host {
    ($m:ident) => {
        impl crate::bindings::$m::n2p::plugin::log::Host for crate::State {
            fn log(&mut self, level: crate::bindings::$m::n2p::plugin::types::Level, target: String, message: String) {
                use crate::bindings::$m::n2p::plugin::types::Level as L;
                let l = match level {
                    L::Trace => 0,
                    L::Debug => 1,
                    L::Info => 2,
                    L::Warn => 3,
                    L::Error => 4,
                };
                match self.log.admit(target.len() + message.len()) {
                    Admit::Line => log_line(&self.plugin, l, &crate::manifest::printable(&target), &crate::manifest::printable(&message)),
                    Admit::CutNow => log_line(
                        &self.plugin,
                        3,
                        "n2p",
                        &format!("this call logged over {} KiB: the rest of its lines are dropped", LOG_BYTES_PER_CALL / 1024),
                    ),
                    Admit::Drop => {}
                }
            }
        }
        impl crate::bindings::$m::n2p::plugin::types::Host for crate::State {}
    };
}
log_host!(property);
log_host!(prompt);
log_host!(provider);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_call_logs_up_to_its_budget_then_says_so_once() {
        let mut b = Budget::default();
        assert_eq!(b.admit(LOG_BYTES_PER_CALL - 10), Admit::Line);
        assert_eq!(b.admit(10), Admit::Line);
        assert_eq!(b.admit(1), Admit::CutNow);
        assert_eq!(b.admit(1), Admit::Drop);
        assert_eq!(b.admit(0), Admit::Drop);
    }
}
