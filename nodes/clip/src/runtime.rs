//! The two CLIP towers through ONNX Runtime. The runtime library is loaded dynamically from
//! `ORT_DYLIB_PATH` (setup installs it from the PyPI `onnxruntime` wheel), once per process; a
//! missing library is an error that names the variable, never a panic.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::environment::Environment;
use ort::session::Session;
use ort::value::TensorRef;

use super::tokenizer::{CONTEXT, Tokenizer};

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("ONNX Runtime is not available: {0}")]
    Library(String),
    #[error("cannot load the ONNX model {path}: {message}")]
    Model { path: PathBuf, message: String },
    #[error("the {tower} tower of {model} failed: {message}")]
    Inference { model: String, tower: &'static str, message: String },
    #[error("the {tower} tower of {model} {message}")]
    Interface { model: String, tower: &'static str, message: String },
    #[error("execution provider `{provider}` is not usable: {message}")]
    Provider { provider: &'static str, message: String },
}

pub const HELP_LIBRARY: &str = "run `source scripts/setup.sh` (it installs ONNX Runtime from the PyPI `onnxruntime` wheel and sets ORT_DYLIB_PATH), \
     or set ORT_DYLIB_PATH to a libonnxruntime.so.1.* you have";

/// Where ONNX Runtime runs the towers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExecutionProvider {
    Cpu,
    /// CUDA: the library must be built with it and a device must exist, else loading fails
    /// naming what is missing (never a silent fall back to the CPU).
    Cuda,
}

impl ExecutionProvider {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "cpu" => Some(Self::Cpu),
            "cuda" => Some(Self::Cuda),
            _ => None,
        }
    }
}

static ENVIRONMENT: OnceLock<Result<Environment, String>> = OnceLock::new();

/// The library path from `ORT_DYLIB_PATH`, checked.
pub fn library_path() -> Result<PathBuf, RuntimeError> {
    let Some(p) = std::env::var_os("ORT_DYLIB_PATH") else {
        return Err(RuntimeError::Library("ORT_DYLIB_PATH is not set (it names libonnxruntime.so.1.*)".into()));
    };
    let p = PathBuf::from(p);
    if !p.is_file() {
        return Err(RuntimeError::Library(format!("ORT_DYLIB_PATH names {}, which is not a file", p.display())));
    }
    Ok(p)
}

/// The process's ONNX Runtime environment, loading the library on first use.
pub fn environment() -> Result<&'static Environment, RuntimeError> {
    let env = ENVIRONMENT.get_or_init(|| {
        let path = library_path().map_err(|e| match e {
            RuntimeError::Library(m) => m,
            other => other.to_string(),
        })?;
        // ort panics on a library it cannot load unless it is loaded through `init_from` first.
        ort::init_from(&path)
            .map_err(|e| format!("cannot load {}: {e}", path.display()))?
            .with_name("n2p")
            .build()
            .map_err(|e| format!("cannot start ONNX Runtime from {}: {e}", path.display()))
    });
    env.as_ref().map_err(|m| RuntimeError::Library(m.clone()))
}

/// Whether the loaded ONNX Runtime library was built with the CUDA execution provider (a device
/// may still be missing).
pub fn cuda_built_in() -> Result<bool, RuntimeError> {
    use ort::ep::ExecutionProvider as _;
    environment()?;
    ort::ep::CUDA::is_available().map_err(|e| RuntimeError::Provider { provider: "cuda", message: e.to_string() })
}

/// An ONNX Runtime session of `path` (`threads` 0: ONNX Runtime's choice).
pub(crate) fn session(path: &Path, provider: ExecutionProvider, threads: usize) -> Result<Session, RuntimeError> {
    let env = environment()?;
    let fail = |e: ort::Error| RuntimeError::Model { path: path.to_path_buf(), message: e.to_string() };
    let mut b = Session::builder(env).map_err(fail)?;
    if threads > 0 {
        b = b.with_intra_threads(threads).map_err(|e| fail(e.into()))?;
    }
    if provider == ExecutionProvider::Cuda {
        let library = library_path().map(|p| p.display().to_string()).unwrap_or_default();
        let unusable = |message: String| RuntimeError::Provider { provider: "cuda", message };
        if !cuda_built_in()? {
            return Err(unusable(format!(
                "the ONNX Runtime library {library} has no CUDA execution provider (the PyPI `onnxruntime` wheel is CPU-only: \
                 install `onnxruntime-gpu` and point ORT_DYLIB_PATH at its libonnxruntime.so, or use provider `cpu`)"
            )));
        }
        b = b.with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()]).map_err(|e| {
            unusable(format!(
                "registering it with {library} failed ({e}); is a CUDA device with its driver and the CUDA and cuDNN libraries present?"
            ))
        })?;
    }
    b.commit_from_file(path).map_err(fail)
}

/// A loaded CLIP: image tower `f32[N,3,224,224] -> f32[N,D]`, text tower `i64[N,77] -> f32[N,D]`.
pub struct ClipModel {
    pub name: String,
    pub dim: usize,
    image: Mutex<Session>,
    text: Mutex<Session>,
    /// OpenCLIP exports take i64 ids; some (immich's) take i32.
    text_i32: bool,
    tokenizer: Tokenizer,
}

impl ClipModel {
    pub fn load(
        name: &str,
        image: &Path,
        text: &Path,
        tokenizer: Tokenizer,
        provider: ExecutionProvider,
        threads: usize,
    ) -> Result<Self, RuntimeError> {
        let image_s = session(image, provider, threads)?;
        let text_s = session(text, provider, threads)?;
        for (s, tower) in [(&image_s, "image"), (&text_s, "text")] {
            if s.inputs().len() != 1 || s.outputs().is_empty() {
                return Err(RuntimeError::Interface {
                    model: name.into(),
                    tower,
                    message: format!("has {} inputs and {} outputs (CLIP's towers take one input)", s.inputs().len(), s.outputs().len()),
                });
            }
        }
        let text_i32 = text_s.inputs()[0].dtype().tensor_type() == Some(ort::value::TensorElementType::Int32);
        let mut m = Self { name: name.to_string(), dim: 0, image: Mutex::new(image_s), text: Mutex::new(text_s), text_i32, tokenizer };
        // The interface is checked on one dummy input of each: the embedding widths must agree.
        let zi = vec![0.0f32; 3 * 224 * 224];
        let di = m.run_image(&zi, 1)?.len();
        let dt = m.run_text(&[0i64; CONTEXT], 1)?.len();
        if di != dt || di == 0 {
            return Err(RuntimeError::Interface {
                model: name.into(),
                tower: "image",
                message: format!("gives {di}-d embeddings but the text tower {dt}-d ones"),
            });
        }
        m.dim = di;
        Ok(m)
    }

    fn run_image(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, RuntimeError> {
        let fail = |e: ort::Error| RuntimeError::Inference { model: self.name.clone(), tower: "image", message: e.to_string() };
        let mut s = self.image.lock().map_err(|_| RuntimeError::Inference {
            model: self.name.clone(),
            tower: "image",
            message: "a previous call panicked".into(),
        })?;
        let input = TensorRef::from_array_view(([n, 3, 224, 224], pixels)).map_err(fail)?;
        let out = s.run(ort::inputs![input]).map_err(fail)?;
        let (shape, data) = out[0].try_extract_tensor::<f32>().map_err(fail)?;
        check_shape(&self.name, "image", shape, n)?;
        Ok(data.to_vec())
    }

    fn run_text(&self, ids: &[i64], n: usize) -> Result<Vec<f32>, RuntimeError> {
        let fail = |e: ort::Error| RuntimeError::Inference { model: self.name.clone(), tower: "text", message: e.to_string() };
        let mut s = self.text.lock().map_err(|_| RuntimeError::Inference {
            model: self.name.clone(),
            tower: "text",
            message: "a previous call panicked".into(),
        })?;
        let narrow: Vec<i32>;
        let out = if self.text_i32 {
            narrow = ids.iter().map(|&i| i as i32).collect();
            s.run(ort::inputs![TensorRef::from_array_view(([n, CONTEXT], narrow.as_slice())).map_err(fail)?])
        } else {
            s.run(ort::inputs![TensorRef::from_array_view(([n, CONTEXT], ids)).map_err(fail)?])
        }
        .map_err(fail)?;
        let (shape, data) = out[0].try_extract_tensor::<f32>().map_err(fail)?;
        check_shape(&self.name, "text", shape, n)?;
        Ok(data.to_vec())
    }

    /// L2-normalised embeddings of `n` preprocessed images (`n * 3 * 224 * 224` values).
    pub fn encode_images(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, RuntimeError> {
        if pixels.len() != n * 3 * 224 * 224 {
            return Err(RuntimeError::Interface {
                model: self.name.clone(),
                tower: "image",
                message: format!("was given {} values for {n} images", pixels.len()),
            });
        }
        let mut v = self.run_image(pixels, n)?;
        normalize_rows(&mut v, self.dim);
        Ok(v)
    }

    /// L2-normalised embeddings of texts, tokenized as OpenCLIP does.
    pub fn encode_texts(&self, texts: &[String]) -> Result<Vec<f32>, RuntimeError> {
        let ids: Vec<i64> = texts.iter().flat_map(|t| self.tokenizer.tokenize(t)).collect();
        let mut v = self.run_text(&ids, texts.len())?;
        normalize_rows(&mut v, self.dim);
        Ok(v)
    }
}

fn check_shape(model: &str, tower: &'static str, shape: &ort::value::Shape, n: usize) -> Result<(), RuntimeError> {
    if shape.len() != 2 || shape[0] != n as i64 {
        return Err(RuntimeError::Interface {
            model: model.into(),
            tower,
            message: format!("returned shape {:?} for a batch of {n} (CLIP's interface is [N, D])", &shape[..]),
        });
    }
    Ok(())
}

pub fn normalize_rows(v: &mut [f32], dim: usize) {
    for row in v.chunks_exact_mut(dim.max(1)) {
        let n = row.iter().map(|x| x * x).sum::<f32>().sqrt();
        if n > 0.0 {
            row.iter_mut().for_each(|x| *x /= n);
        }
    }
}
