//! `clip_model`: the only kind that reads CLIP model files by path (it is volatile): it hashes
//! the files and outputs a manifest of their digests, so every key downstream depends on the
//! model's bytes and never on where they lie. The kinds that run a tower find the files through
//! the digests `clip_model` registered in this process.

use crate::artifacts::ModelManifest;
use std::collections::HashMap;
use std::sync::{Arc, LazyLock, Mutex};

use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value, kind_params};
use n2p_engine::{NodeContext, Outputs};

use crate::model_files::{digest_file, path_of, runtime_error, shared};
use n2p_clip::models::{self, ModelFiles};
use n2p_clip::runtime::{ClipModel, ExecutionProvider};
use n2p_clip::tokenizer::Tokenizer;

pub(crate) type ModelKey = (String, String, String, &'static str, usize);
pub(crate) static LOADED: LazyLock<Mutex<HashMap<ModelKey, Arc<ClipModel>>>> = LazyLock::new(Default::default);

/// Hashes a resolved model's files into a manifest.
pub fn manifest_of(files: &ModelFiles, ctx: Option<&NodeContext<'_>>) -> Result<ModelManifest, NodeError> {
    Ok(ModelManifest {
        format: 1,
        name: files.name.clone(),
        image: digest_file(&files.image, ctx)?,
        text: digest_file(&files.text, ctx)?,
        vocab: digest_file(&files.vocab, ctx)?,
        random_weights: files.random_weights,
    })
}

/// The loaded model for a manifest, shared by every node of the process that asks for it.
pub fn load(manifest: &ModelManifest, provider: ExecutionProvider, threads: usize) -> Result<Arc<ClipModel>, NodeError> {
    let p = if provider == ExecutionProvider::Cuda { "cuda" } else { "cpu" };
    let key = (manifest.image.blake3.clone(), manifest.text.blake3.clone(), manifest.vocab.blake3.clone(), p, threads);
    shared(&LOADED, key, || {
        let vocab = path_of(&manifest.vocab)?;
        let tokenizer = Tokenizer::from_file(&vocab).map_err(|e| NodeError::failed(format!("{}: {e}", vocab.display())))?;
        ClipModel::load(&manifest.feature_model(), &path_of(&manifest.image)?, &path_of(&manifest.text)?, tokenizer, provider, threads)
            .map_err(runtime_error)
    })
}

/// The execution provider (a parameter: CUDA's numbers differ slightly from the CPU's) and the
/// thread count (`N2P_ORT_THREADS`, 0 or unset: all cores), which is kept out of keys as every
/// thread count gives the same bytes.
pub(crate) fn provider_param(ort: &OrtParams) -> (ExecutionProvider, usize) {
    let p = ExecutionProvider::parse(&ort.provider).unwrap_or(ExecutionProvider::Cpu);
    (p, std::env::var("N2P_ORT_THREADS").ok().and_then(|t| t.parse().ok()).unwrap_or(0))
}

kind_params! {
    /// Where ONNX Runtime runs a CLIP tower.
    pub struct OrtParams {
        /// ONNX Runtime execution provider (threads: $N2P_ORT_THREADS, kept out of keys)
        provider: String = (ParamType::Choice { options: vec!["cpu".into(), "cuda".into()] }, Some(Value::Str("cpu".into()))),
    }
}

kind_params! {
    pub struct Params {
        /// a registry name or a model directory
        model: String = (ParamType::Str, Some(Value::Str("ViT-B-16/datacomp_xl_s13b_b90k".into()))),
    }
}

pub struct ClipModelNode {
    schema: NodeSchema,
}

impl ClipModelNode {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "clip_model",
            1,
            "Resolves a CLIP model (a name from `n2p models list`, fetched with `n2p models fetch`, or a directory holding image.onnx and text.onnx) and outputs the digests of its files, so downstream keys follow the model's bytes, not its path.",
        )
        .params::<Params>()
        .output("model", types::CLIP_MODEL, "the model's manifest (name and file digests)")
        .determinism(Determinism::Volatile);
        Self { schema }
    }
}

impl Default for ClipModelNode {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ClipModelNode {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let files = models::resolve(&p.model).map_err(|e| {
            NodeError::failed_with_help(e.to_string(), "`n2p models list` shows the known models and whether they are fetched")
        })?;
        let m = manifest_of(&files, Some(ctx))?;
        if m.random_weights {
            ctx.note(format!("`{}` has random weights (a test model): its features and every result built on them mean nothing", m.name));
        }
        let bytes = serde_json::to_vec(&m).map_err(|e| NodeError::failed(e.to_string()))?;
        Ok(Outputs::from([("model".to_string(), bytes)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::test_model;

    #[test]
    fn the_towers_give_normalised_embeddings_independent_of_batching() {
        let m = test_model();
        assert!(m.random_weights);
        let model = load(&m, ExecutionProvider::Cpu, 1).expect("loads");
        assert_eq!(model.dim, 32);
        let plane = 3 * 224 * 224;
        let pixels: Vec<f32> = (0..3 * plane).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
        let batch = model.encode_images(&pixels, 3).expect("encodes");
        for i in 0..3 {
            let one = model.encode_images(&pixels[i * plane..(i + 1) * plane], 1).expect("encodes");
            let row = &batch[i * 32..(i + 1) * 32];
            assert!(one.iter().zip(row).all(|(a, b)| (a - b).abs() < 1e-5), "batched and single embeddings differ");
            assert!((row.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-5);
        }
        assert!(batch[..32].iter().zip(&batch[32..64]).any(|(a, b)| (a - b).abs() > 1e-3));
        let t = model.encode_texts(&["oak wood".into(), "steel".into(), "oak wood".into()]).expect("encodes");
        assert_eq!(t.len(), 96);
        assert_eq!(&t[..32], &t[64..]);
        assert!(t[..32].iter().zip(&t[32..64]).any(|(a, b)| (a - b).abs() > 1e-3));
        // A wrongly sized input is an error, not a crash.
        assert!(model.encode_images(&pixels[..100], 1).is_err());
    }

    #[test]
    fn a_model_directory_without_its_towers_names_what_is_missing() {
        let d = tempfile::tempdir().expect("tmp");
        std::fs::write(d.path().join("image.onnx"), b"x").expect("write");
        let e = models::resolve(d.path().to_str().expect("utf8")).expect_err("incomplete").to_string();
        assert!(e.contains("image.onnx and text.onnx"), "{e}");
        // A broken ONNX file is a load error naming it.
        std::fs::write(d.path().join("text.onnx"), b"not onnx").expect("write");
        let mut m = test_model();
        m.text = digest_file(&d.path().join("text.onnx"), None).expect("digest");
        let e = load(&m, ExecutionProvider::Cpu, 1).err().expect("fails").to_string();
        assert!(e.contains("text.onnx"), "{e}");
    }

    /// `provider: cuda` never falls back to the CPU in silence: on a library without the CUDA
    /// execution provider (the CPU-only PyPI wheel setup installs) loading fails, naming it; on
    /// the CUDA library (`onnxruntime-gpu`, which setup installs where an NVIDIA driver is) it
    /// loads where a device is and fails naming CUDA where none is.
    #[test]
    fn cuda_on_a_library_without_it_fails_naming_what_is_missing() {
        let m = test_model();
        let loaded = load(&m, ExecutionProvider::Cuda, 1).map(drop).map_err(|e| e.to_string());
        if !n2p_clip::runtime::cuda_built_in().expect("runtime") {
            let e = loaded.expect_err("provider cuda loaded on a library without CUDA");
            assert!(e.contains("no CUDA execution provider") && e.contains("onnxruntime-gpu"), "{e}");
        } else if std::path::Path::new("/proc/driver/nvidia/version").exists() {
            loaded.expect("the CUDA library and an NVIDIA driver: CLIP loads on the GPU");
        } else {
            let e = loaded.expect_err("provider cuda loaded with no NVIDIA driver on the machine");
            eprintln!("the CUDA library without a device refuses: {e}");
            assert!(e.contains("CUDA"), "{e}");
        }
    }
}
