//! `clip_model`, `clip_text` and `fuse_clip`: CLIP through ONNX Runtime as nodes.
//!
//! `clip_model` is the only kind that reads model files by path (it is volatile): it hashes the
//! files and outputs a manifest of their digests, so every key downstream depends on the model's
//! bytes and never on where they lie. The kinds that run a tower find the files through the
//! digests `clip_model` registered in this process.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, LazyLock, Mutex};

use serde::{Deserialize, Serialize};

use n2p_engine::registry::{Artifact, NodeContext, Outputs};
use n2p_engine::{ArtifactType, Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{DepthMaps, Features, Space, point_cloud_from_artifact};
use crate::clip::fuse::{Accumulator, FuseParams, PatchEncoder, fuse_view, visible};
use crate::clip::models::{self, ModelFiles};
use crate::clip::preprocess::preprocess;
use crate::clip::runtime::{ClipModel, ExecutionProvider, HELP_LIBRARY, RuntimeError};
use crate::clip::tokenizer::Tokenizer;
use crate::materials::MaterialDict;
use crate::scene::Scene;

pub const CLIP_MODEL: ArtifactType = ArtifactType::known("clip_model");

#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FileDigest {
    pub blake3: String,
    pub size: u64,
}

/// The `clip_model` artifact: which bytes make up a model, not where they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelManifest {
    pub format: u32,
    pub name: String,
    pub image: FileDigest,
    pub text: FileDigest,
    pub vocab: FileDigest,
    /// A test model written by scripts/make_clip_onnx.py: its embeddings mean nothing.
    pub random_weights: bool,
}

impl ModelManifest {
    /// Names features by model and weights, so point and text features can be checked to match.
    pub fn feature_model(&self) -> String {
        format!("{}@{}", self.name, &self.image.blake3[..12])
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        serde_json::from_slice(&a.bytes).map_err(|e| NodeError::failed(format!("clip model manifest {}: {e}", a.digest.short())))
    }
}

/// Digest -> a path holding those bytes, filled by `clip_model` and `text_model` runs in this process.
static FILES: LazyLock<Mutex<HashMap<String, PathBuf>>> = LazyLock::new(Default::default);
type ModelKey = (String, String, String, &'static str, usize);
static LOADED: LazyLock<Mutex<HashMap<ModelKey, Arc<ClipModel>>>> = LazyLock::new(Default::default);

/// The value `cache` holds for `key`, else `load`'s, kept for the rest of the process: models
/// are loaded once however many nodes use them.
pub(crate) fn shared<K: std::hash::Hash + Eq, V>(
    cache: &Mutex<HashMap<K, Arc<V>>>,
    key: K,
    load: impl FnOnce() -> Result<V, NodeError>,
) -> Result<Arc<V>, NodeError> {
    if let Some(v) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
        return Ok(v);
    }
    let v = Arc::new(load()?);
    if let Ok(mut c) = cache.lock() {
        c.insert(key, v.clone());
    }
    Ok(v)
}

pub(crate) fn digest_file(path: &std::path::Path) -> Result<FileDigest, NodeError> {
    let mut h = blake3::Hasher::new();
    h.update_mmap_rayon(path).map_err(|e| NodeError::failed(format!("reading {}: {e}", path.display())))?;
    let size = std::fs::metadata(path).map_err(|e| NodeError::failed(format!("{}: {e}", path.display())))?.len();
    let d = h.finalize().to_hex().to_string();
    if let Ok(mut m) = FILES.lock() {
        m.insert(d.clone(), path.to_path_buf());
    }
    Ok(FileDigest { blake3: d, size })
}

pub(crate) fn path_of(d: &FileDigest) -> Result<PathBuf, NodeError> {
    FILES
        .lock()
        .ok()
        .and_then(|m| m.get(&d.blake3).cloned())
        .ok_or_else(|| NodeError::failed("the model's files were not resolved in this run; a `clip_model` node must feed this one"))
}

/// Hashes a resolved model's files into a manifest.
pub fn manifest_of(files: &ModelFiles) -> Result<ModelManifest, NodeError> {
    Ok(ModelManifest {
        format: 1,
        name: files.name.clone(),
        image: digest_file(&files.image)?,
        text: digest_file(&files.text)?,
        vocab: digest_file(&files.vocab)?,
        random_weights: files.random_weights,
    })
}

pub(crate) fn runtime_error(e: RuntimeError) -> NodeError {
    match e {
        RuntimeError::Library(_) => NodeError::failed_with_help(e.to_string(), HELP_LIBRARY),
        other => NodeError::failed(other.to_string()),
    }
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
fn provider_param(ctx: &NodeContext<'_>) -> Result<(ExecutionProvider, usize), NodeError> {
    let p = ExecutionProvider::parse(ctx.str_param("provider")?).unwrap_or(ExecutionProvider::Cpu);
    Ok((p, std::env::var("N2P_ORT_THREADS").ok().and_then(|t| t.parse().ok()).unwrap_or(0)))
}

fn provider_params(s: NodeSchema) -> NodeSchema {
    s.param(
        "provider",
        ParamType::Choice { options: vec!["cpu".into(), "cuda".into()] },
        Some(Value::Str("cpu".into())),
        "ONNX Runtime execution provider (threads: $N2P_ORT_THREADS, kept out of keys)",
    )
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
        .param("model", ParamType::Str, Some(Value::Str("ViT-B-16/datacomp_xl_s13b_b90k".into())), "a registry name or a model directory")
        .output("model", CLIP_MODEL, "the model's manifest (name and file digests)")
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
        let files = models::resolve(ctx.str_param("model")?).map_err(|e| {
            NodeError::failed_with_help(e.to_string(), "`n2p models list` shows the known models and whether they are fetched")
        })?;
        let m = manifest_of(&files)?;
        if m.random_weights {
            ctx.note(format!("`{}` has random weights (a test model): its features and every result built on them mean nothing", m.name));
        }
        let bytes = serde_json::to_vec(&m).map_err(|e| NodeError::failed(e.to_string()))?;
        Ok(Outputs::from([("model".to_string(), bytes)]))
    }
}

pub struct ClipText {
    schema: NodeSchema,
}

impl ClipText {
    pub fn new() -> Self {
        let schema = provider_params(NodeSchema::new(
            "clip_text",
            1,
            "CLIP text embeddings of the material dictionary's raw names (no prompt template, as the reference), L2-normalised, in the dictionary's order.",
        ))
        .input("model", CLIP_MODEL, "the CLIP model")
        .input("materials", ArtifactType::MATERIAL_DICT, "the dictionary whose names are embedded")
        .output("text", ArtifactType::FEATURES, "one feature per material name");
        Self { schema }
    }
}

impl Default for ClipText {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ClipText {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let manifest = ModelManifest::from_artifact(ctx.input("model")?)?;
        let dict = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let (p, t) = provider_param(ctx)?;
        let model = load(&manifest, p, t)?;
        let names = dict.names();
        let vectors = model.encode_texts(&names).map_err(runtime_error)?;
        let f = Features { model: manifest.feature_model(), dim: model.dim, vectors, positions: None, names: Some(names) };
        Ok(Outputs::from([("text".to_string(), f.to_bytes()?)]))
    }
}

/// The CLIP image tower as fusion's patch encoder.
pub struct ImageTower<'a>(pub &'a ClipModel);

impl PatchEncoder for ImageTower<'_> {
    fn dim(&self) -> usize {
        self.0.dim
    }
    fn encode(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, String> {
        self.0.encode_images(pixels, n).map_err(|e| e.to_string())
    }
}

pub struct FuseClip {
    schema: NodeSchema,
}

impl FuseClip {
    pub fn new() -> Self {
        let schema = provider_params(NodeSchema::new(
            "fuse_clip",
            1,
            "A CLIP feature per source point: the mean embedding of the P x P patches around its projection in every view that sees it whole and unoccluded (dist <= depth + occ_thr), L2-normalised; points no view sees are dropped. Also embeds the canonical view whole (the `uniform` ablation's global feature).",
        ))
        .param("patch", ParamType::Int { min: Some(2), max: Some(1024) }, Some(Value::Int(56)), "patch side P in pixels")
        .param("occ_thr_ns", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.01)), "occlusion tolerance in field units (divided by the scene scale; the reference code multiplies)")
        .param("batch", ParamType::Int { min: Some(1), max: Some(4096) }, Some(Value::Int(32)), "patches per image-tower call")
        .param("dedup", ParamType::Bool, Some(Value::Bool(false)), "encode one patch per pixel and share it among the points projecting there")
        .input("model", CLIP_MODEL, "the CLIP model")
        .input("scene", ArtifactType::SCENE, "the views")
        .input("points", ArtifactType::POINT_CLOUD, "source points")
        .input("depths", ArtifactType::DEPTH_MAPS, "per-view distance maps for the occlusion test")
        .output("features", ArtifactType::FEATURES, "per seen point: its position (world) and feature")
        .output("global", ArtifactType::FEATURES, "the canonical view's whole-image feature (one row)");
        Self { schema }
    }
}

impl Default for FuseClip {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for FuseClip {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let manifest = ModelManifest::from_artifact(ctx.input("model")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let (cloud, space) = point_cloud_from_artifact(ctx.input("points")?)?;
        let depths = DepthMaps::from_artifact(ctx.input("depths")?)?;
        let tr = scene.header.transform;
        let points: Vec<[f32; 3]> = match space {
            Space::World => cloud.positions.clone(),
            Space::Field => tr.points_to_world(&cloud.positions),
        };
        if depths.distance.len() != scene.len() {
            return Err(NodeError::failed(format!("{} depth maps for {} views", depths.distance.len(), scene.len())));
        }
        let (p, t) = provider_param(ctx)?;
        let model = load(&manifest, p, t)?;
        let params = FuseParams {
            patch: ctx.i64_param("patch")? as u32,
            occlusion: tr.length_to_world(ctx.f64_param("occ_thr_ns")?),
            batch: ctx.i64_param("batch")? as usize,
            dedup: matches!(ctx.param("dedup")?, Value::Bool(true)),
        };
        let cams = scene.cameras();
        let mut acc = Accumulator::new(points.len(), model.dim);
        let mut patches = 0usize;
        let cancelled = || ctx.check_cancelled().is_err();
        for (i, cam) in cams.iter().enumerate() {
            ctx.check_cancelled()?;
            let seen = visible(&points, cam, &depths.distance[i], depths.sizes[i], &params);
            if !seen.is_empty() {
                let img = image::DynamicImage::ImageRgba8(scene.image(i)?).to_rgb8();
                patches += fuse_view(&img, &seen, &ImageTower(&model), &params, &mut acc, &cancelled).map_err(|e| {
                    if e == "cancelled" {
                        NodeError::Cancelled
                    } else {
                        NodeError::failed(format!("view {}: {e}", scene.header.views[i].name))
                    }
                })?;
            }
            ctx.progress(i as u64 + 1, cams.len() as u64, &format!("{patches} patches"));
        }
        let (keep, vectors) = acc.finish();
        if keep.is_empty() {
            return Err(NodeError::failed_with_help(
                format!("none of the {} source points is seen whole and unoccluded by any view", points.len()),
                "check that the points and depth maps belong to this scene, or lower `patch` / raise `occ_thr_ns`",
            ));
        }
        ctx.note(format!(
            "{patches} patches from {} views; {} of {} points seen by no view were dropped",
            cams.len(),
            points.len() - keep.len(),
            points.len()
        ));
        let features = Features {
            model: manifest.feature_model(),
            dim: model.dim,
            vectors,
            positions: Some((keep.iter().map(|&i| points[i]).collect(), Space::World)),
            names: None,
        };
        let view = scene.header.canonical_view().ok_or_else(|| NodeError::failed("the scene has no views"))?;
        let whole = image::DynamicImage::ImageRgba8(scene.image(view)?).to_rgb8();
        let global = Features {
            model: manifest.feature_model(),
            dim: model.dim,
            vectors: model.encode_images(&preprocess(&whole), 1).map_err(runtime_error)?,
            positions: None,
            names: None,
        };
        Ok(Outputs::from([("features".to_string(), features.to_bytes()?), ("global".to_string(), global.to_bytes()?)]))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::atomic::AtomicBool;

    use n2p_engine::Digest;
    use n2p_engine::registry::ProgressSink;

    use super::*;

    struct Quiet;
    impl ProgressSink for Quiet {
        fn progress(&self, _: &str, _: u64, _: u64, _: &str) {}
    }

    /// The random-weight test model scripts/setup.sh generates.
    fn test_model() -> ModelManifest {
        let dir = std::env::var("N2P_TEST_CLIP").expect("N2P_TEST_CLIP names the test CLIP: run the tests through scripts/test.sh");
        manifest_of(&models::resolve(&dir).expect("resolves")).expect("hashes")
    }

    fn artifact(ty: ArtifactType, bytes: Vec<u8>) -> Artifact {
        Artifact { ty, digest: Digest::of(&bytes), bytes: bytes.into() }
    }

    fn defaults(k: &dyn NodeKind) -> BTreeMap<String, Value> {
        k.schema().params.iter().filter_map(|p| p.default.clone().map(|d| (p.name.clone(), d))).collect()
    }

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
        m.text = digest_file(&d.path().join("text.onnx")).expect("digest");
        let e = load(&m, ExecutionProvider::Cpu, 1).err().expect("fails").to_string();
        assert!(e.contains("text.onnx"), "{e}");
    }

    #[test]
    fn fuse_clip_features_every_seen_point_and_the_canonical_view() {
        let dir = tempfile::tempdir().expect("tmp");
        crate::scene::tests::small_scene("table.ron", dir.path(), 4, 96);
        let scene = crate::scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
        let scene_art = artifact(ArtifactType::SCENE, scene.to_bytes().expect("bytes"));
        let cancel = AtomicBool::new(false);
        let dp = crate::DepthPoints::new();
        let inputs = BTreeMap::from([("scene".to_string(), vec![scene_art.clone()])]);
        let out = dp.run(&NodeContext::new("d", &defaults(&dp), &inputs, &cancel, &Quiet)).expect("depth points");
        let points = artifact(ArtifactType::POINT_CLOUD, out["points"].clone());
        let depths = artifact(ArtifactType::DEPTH_MAPS, out["depths"].clone());
        let (cloud, _) = point_cloud_from_artifact(&points).expect("cloud");
        let model = artifact(CLIP_MODEL, serde_json::to_vec(&test_model()).expect("json"));
        let node = FuseClip::new();
        let mut params = defaults(&node);
        params.insert("patch".into(), Value::Int(16));
        params.insert("batch".into(), Value::Int(7));
        let inputs = BTreeMap::from([
            ("model".to_string(), vec![model]),
            ("scene".to_string(), vec![scene_art]),
            ("points".to_string(), vec![points]),
            ("depths".to_string(), vec![depths]),
        ]);
        let ctx = NodeContext::new("f", &params, &inputs, &cancel, &Quiet);
        let out = node.run(&ctx).expect("fuses");
        let f = Features::from_artifact(&artifact(ArtifactType::FEATURES, out["features"].clone())).expect("features");
        let (pos, space) = f.positions.as_ref().expect("positions");
        assert_eq!(*space, Space::World);
        assert!(f.count() > cloud.len() / 2 && f.count() <= cloud.len(), "{} of {}", f.count(), cloud.len());
        assert!(pos.iter().all(|p| cloud.positions.contains(p)));
        assert!((0..f.count()).all(|i| (f.row(i).iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-4));
        let g = Features::from_artifact(&artifact(ArtifactType::FEATURES, out["global"].clone())).expect("global");
        assert_eq!((g.count(), g.dim), (1, 32));
        assert!(ctx.take_notes().iter().any(|n| n.contains("patches from 4 views")));
    }
}
