//! The n2p plugin SDK: bindings for the worlds of `n2p:plugin@0.1.0` (enable the feature of the
//! world you implement), logging helpers, and [`simple_property!`], which makes a property plugin
//! a few lines. Build plugins with `cargo build --release --target wasm32-wasip2`; the result is a
//! component n2p loads (`n2p plugin check FILE`).

// The generated code names the runtime and bindings by the crate name, from inside this crate too.
extern crate self as n2p_plugin_sdk;

pub use wit_bindgen;

/// The unit table n2p reads declared units and replies with: the host's own source, so a
/// plugin's tests see its unit exactly as n2p will (`units::declared(def.unit)`; docs/units.md).
#[path = "../../../nodes/units/src/lib.rs"]
pub mod units;

/// Bindings of the `property-plugin` world.
#[cfg(feature = "property")]
pub mod property {
    wit_bindgen::generate!({
        path: "../wit/n2p-plugin-0.1.0",
        world: "property-plugin",
        pub_export_macro: true,
        export_macro_name: "export_property",
        default_bindings_module: "n2p_plugin_sdk::property",
        runtime_path: "n2p_plugin_sdk::wit_bindgen::rt",
    });
    pub use exports::n2p::plugin::property::Guest;
    pub use n2p::plugin::types::{Level, PluginManifest, Material, ParseResult, PropertyDef};

    /// Logs through the host (tracing target `plugin::<name>`).
    pub fn log(level: Level, message: &str) {
        n2p::plugin::log::log(level, "", message);
    }
}

/// Bindings of the `prompt-plugin` world.
#[cfg(feature = "prompt")]
pub mod prompt {
    wit_bindgen::generate!({
        path: "../wit/n2p-plugin-0.1.0",
        world: "prompt-plugin",
        pub_export_macro: true,
        export_macro_name: "export_prompt",
        default_bindings_module: "n2p_plugin_sdk::prompt",
        runtime_path: "n2p_plugin_sdk::wit_bindgen::rt",
    });
    pub use exports::n2p::plugin::prompt::Guest;
    pub use n2p::plugin::types::{Level, PluginManifest, Message};

    pub fn log(level: Level, message: &str) {
        n2p::plugin::log::log(level, "", message);
    }
}

/// Bindings of the `provider-plugin` world.
#[cfg(feature = "provider")]
pub mod provider {
    wit_bindgen::generate!({
        path: "../wit/n2p-plugin-0.1.0",
        world: "provider-plugin",
        pub_export_macro: true,
        export_macro_name: "export_provider",
        default_bindings_module: "n2p_plugin_sdk::provider",
        runtime_path: "n2p_plugin_sdk::wit_bindgen::rt",
    });
    pub use exports::n2p::plugin::provider::Guest;
    pub use n2p::plugin::http::send;
    pub use n2p::plugin::types::{
        Completion, CompletionRequest, HttpRequest, HttpResponse, Level, PluginManifest, Message, ProviderError, ProviderFailure, Usage,
    };

    pub fn log(level: Level, message: &str) {
        n2p::plugin::log::log(level, "", message);
    }
}

/// A property plugin in a few lines: its definition and prompts; replies are parsed by the host's
/// grammar (`material: low-high unit; ...`). `{k}` in the system prompt stands for K; `{caption}`
/// and `{materials}` in the user message for the caption and the comma-separated materials.
///
/// ```ignore
/// n2p_plugin_sdk::simple_property! {
///     name: "youngs_modulus", version: "0.1.0", description: "Young's modulus",
///     unit: "GPa", k: 5, temperature: 0.01, integrated: false,
///     system_prompt: "... {k} ...",
///     user_message: "Caption: \"{caption}\" Materials: \"{materials}\"",
/// }
/// ```
#[cfg(feature = "property")]
#[macro_export]
macro_rules! simple_property {
    (
        name: $name:expr, version: $version:expr, description: $description:expr,
        unit: $unit:expr, k: $k:expr, temperature: $t:expr, integrated: $integrated:expr,
        system_prompt: $system:expr, user_message: $user:expr $(,)?
    ) => {
        struct N2pSimpleProperty;

        impl $crate::property::Guest for N2pSimpleProperty {
            fn manifest() -> $crate::property::PluginManifest {
                $crate::property::PluginManifest {
                    name: $name.into(),
                    version: $version.into(),
                    description: $description.into(),
                    http: Vec::new(),
                    secrets: Vec::new(),
                }
            }
            fn definition() -> $crate::property::PropertyDef {
                $crate::property::PropertyDef { name: $name.into(), unit: $unit.into(), k: $k, temperature: $t, integrated: $integrated }
            }
            fn system_prompt(k: u32) -> String {
                ($system).replace("{k}", &k.to_string())
            }
            fn user_message(caption: String, materials: Vec<String>) -> String {
                ($user).replace("{caption}", &caption).replace("{materials}", &materials.join(", "))
            }
            fn parse(_reply: String) -> $crate::property::ParseResult {
                $crate::property::ParseResult::UseHostGrammar
            }
        }

        $crate::property::export_property!(N2pSimpleProperty);
    };
}
