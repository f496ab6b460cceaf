//! A property plugin of a later interface version, n2p:plugin@0.2.0: the host must refuse it by
//! naming both versions, not fail somewhere inside linking.

wit_bindgen::generate!({
    inline: r#"
        package n2p:plugin@0.2.0;
        interface types {
            record plugin-manifest { name: string, version: string, description: string, http: list<string>, secrets: list<string> }
        }
        interface property {
            use types.{plugin-manifest};
            manifest: func() -> plugin-manifest;
        }
        world property-plugin { export property; }
    "#,
});

struct Future;

impl exports::n2p::plugin::property::Guest for Future {
    fn manifest() -> n2p::plugin::types::PluginManifest {
        n2p::plugin::types::PluginManifest {
            name: "future".into(),
            version: "0.2.0".into(),
            description: "built for n2p:plugin@0.2.0".into(),
            http: Vec::new(),
            secrets: Vec::new(),
        }
    }
}

export!(Future);
