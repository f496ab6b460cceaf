//! What the kinds' unit tests share: a silent progress sink, artifacts from bytes, a kind's
//! defaults, running a kind, and the random-weight test CLIP.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

use n2p_engine::{Artifact, Outputs, ProgressSink};
use n2p_engine::{ArtifactType, Digest, NodeContext, NodeError, NodeKind, Value};

use n2p_materials::Entry;

use crate::artifacts::MaterialDict;
use crate::artifacts::ModelManifest;
use crate::clip_model::manifest_of;

pub(crate) struct Quiet;

impl ProgressSink for Quiet {
    fn progress(&self, _: &str, _: u64, _: u64, _: &str) {}
}

pub(crate) fn artifact(ty: ArtifactType, bytes: Vec<u8>) -> Artifact {
    Artifact { ty, digest: Digest::of(&bytes), bytes: bytes.into() }
}

/// Every parameter's default.
pub(crate) fn defaults(k: &dyn NodeKind) -> BTreeMap<String, Value> {
    k.schema().params.iter().filter_map(|p| p.default.clone().map(|d| (p.name.clone(), d))).collect()
}

/// Runs a kind with its defaults overridden by `set`, one artifact per input port.
pub(crate) fn run(kind: &dyn NodeKind, set: &[(&str, Value)], inputs: Vec<(&str, Artifact)>) -> Result<Outputs, NodeError> {
    let mut params = defaults(kind);
    params.extend(set.iter().map(|(k, v)| (k.to_string(), v.clone())));
    let inputs = inputs.into_iter().map(|(k, a)| (k.to_string(), vec![a])).collect();
    let cancel = AtomicBool::new(false);
    kind.run(&NodeContext::new("t", &params, &inputs, &cancel, &Quiet))
}

/// The random-weight test model scripts/setup.sh generates.
pub(crate) fn test_model() -> ModelManifest {
    let dir = std::env::var("N2P_TEST_CLIP").expect("N2P_TEST_CLIP names the test CLIP: run the tests through scripts/test.sh");
    manifest_of(&n2p_clip::models::resolve(&dir).expect("resolves"), None).expect("hashes")
}

/// A material dictionary of `(name, low, high)` entries.
pub(crate) fn dict(property: &str, entries: &[(&str, f64, f64)]) -> MaterialDict {
    MaterialDict {
        format: 1,
        property: property.into(),
        unit: String::new(),
        temperature: 0.1,
        integrated: true,
        entries: entries.iter().map(|(n, l, h)| Entry { name: n.to_string(), low: *l, high: *h }).collect(),
        provider: "test".into(),
        model: "test".into(),
        replies: Vec::new(),
        structured: None,
    }
}

/// A grey image as PNG bytes, as a scene holds a mask.
pub(crate) fn png_of(img: &image::GrayImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).expect("png");
    out.into_inner()
}
