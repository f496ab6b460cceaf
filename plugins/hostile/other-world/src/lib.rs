//! A component of some other world: it exports nothing of n2p:plugin.

wit_bindgen::generate!({ inline: "package test:other; world other { export hello: func() -> string; }" });

struct Other;

impl Guest for Other {
    fn hello() -> String {
        "hello".into()
    }
}

export!(Other);
