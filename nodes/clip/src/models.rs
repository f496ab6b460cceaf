//! Named CLIP models: where their files come from (URL, size, sha256), where they are kept
//! (`$N2P_MODELS`, else the XDG data directory), resumable verified downloads, and resolving a
//! name or a local directory to the files a node loads.
//!
//! A model directory holds `image.onnx` and `text.onnx` (OpenCLIP's two towers) and optionally
//! the BPE vocabulary `bpe_simple_vocab_16e6.txt.gz` (else `$N2P_CLIP_VOCAB`).

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

pub const IMAGE_FILE: &str = "image.onnx";
pub const TEXT_FILE: &str = "text.onnx";
pub const VOCAB_FILE: &str = "bpe_simple_vocab_16e6.txt.gz";

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("no model is named `{name}`; known models: {known}")]
    Unknown { name: String, known: String },
    #[error("model `{name}` is not in {dir}: {help}")]
    NotFetched { name: String, dir: PathBuf, help: String },
    #[error("model `{name}` has no public download: {help}")]
    NoDownload { name: String, help: String },
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("downloading {url}: {message}")]
    Download { url: String, message: String },
    #[error("{path} has sha256 {actual} but {expected} was expected (the partial file was removed; fetch again)")]
    Checksum { path: PathBuf, expected: String, actual: String },
    #[error("{path} is {actual} bytes but {expected} were expected")]
    Size { path: PathBuf, expected: u64, actual: u64 },
    #[error("the model registry {path} is malformed: {message}")]
    Registry { path: PathBuf, message: String },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ModelError + '_ {
    move |e| ModelError::Io { path: path.to_path_buf(), message: e.to_string() }
}

/// One file of a model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelFile {
    /// The name inside the model directory (`image.onnx`, `text.onnx`, the vocabulary).
    pub file: String,
    pub url: String,
    pub sha256: String,
    pub size: u64,
}

/// A named model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelSpec {
    pub name: String,
    pub description: String,
    pub embed_dim: usize,
    /// Empty when no public host serves it in the two-tower layout (then `export` says how to make it).
    #[serde(default)]
    pub files: Vec<ModelFile>,
    #[serde(default)]
    pub export: Option<String>,
}

const IMMICH_B32: &str = "https://huggingface.co/immich-app/ViT-B-32__openai/resolve/a857c8de2c07bbcfa6646adfcf31b798845afa1e";

/// The built-in registry. Checksums pin the exact bytes; a host that changes them fails
/// verification rather than silently giving other numbers.
pub fn builtin() -> Vec<ModelSpec> {
    vec![
        ModelSpec {
            name: "ViT-B-16/datacomp_xl_s13b_b90k".into(),
            description: "OpenCLIP ViT-B/16 trained on DataComp-XL, the paper's model (512-d)".into(),
            embed_dim: 512,
            files: Vec::new(),
            export: Some(
                "no public host serves this model as two ONNX towers; with torch and open_clip installed, run \
                 `python3 scripts/export_open_clip.py --model ViT-B-16 --pretrained datacomp_xl_s13b_b90k --out \"$(n2p models path ViT-B-16/datacomp_xl_s13b_b90k)\"`"
                    .into(),
            ),
        },
        ModelSpec {
            name: "ViT-B-32/openai".into(),
            description: "OpenAI CLIP ViT-B/32 (512-d), OpenCLIP's two-tower export as hosted by immich; smaller and 4x cheaper per patch".into(),
            embed_dim: 512,
            files: vec![
                ModelFile {
                    file: IMAGE_FILE.into(),
                    url: format!("{IMMICH_B32}/visual/model.onnx"),
                    sha256: "33a3df41ceef21acdf371af00f6dd0456ec1f9eba24d03a7720f9c3734e40859".into(),
                    size: 351_613_724,
                },
                ModelFile {
                    file: TEXT_FILE.into(),
                    url: format!("{IMMICH_B32}/textual/model.onnx"),
                    sha256: "b80cf0af751533a6712d92247f0ddc0c95208748bc59a1a27f33e67be6864e3b".into(),
                    size: 254_193_396,
                },
            ],
            export: None,
        },
    ]
}

/// The built-in registry plus the entries of `$N2P_MODEL_REGISTRY` (a JSON list of models), which
/// replace built-ins of the same name.
pub fn registry() -> Result<Vec<ModelSpec>, ModelError> {
    let mut all = builtin();
    if let Some(p) = std::env::var_os("N2P_MODEL_REGISTRY") {
        let path = PathBuf::from(p);
        let text = fs::read_to_string(&path).map_err(io(&path))?;
        let extra: Vec<ModelSpec> =
            serde_json::from_str(&text).map_err(|e| ModelError::Registry { path: path.clone(), message: e.to_string() })?;
        for m in extra {
            all.retain(|b| b.name != m.name);
            all.push(m);
        }
    }
    Ok(all)
}

pub fn find(name: &str) -> Result<ModelSpec, ModelError> {
    let all = registry()?;
    all.iter()
        .find(|m| m.name == name)
        .cloned()
        .ok_or_else(|| ModelError::Unknown { name: name.into(), known: all.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", ") })
}

/// `$N2P_MODELS`, else `$XDG_DATA_HOME/n2p/models` (or the platform's data directory).
pub fn store_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("N2P_MODELS") {
        return PathBuf::from(p);
    }
    dirs::data_dir().unwrap_or_else(|| PathBuf::from(".")).join("n2p").join("models")
}

/// A model's directory in the store (`/` in names becomes `__`).
pub fn model_dir(name: &str) -> PathBuf {
    store_dir().join(name.replace('/', "__"))
}

/// The files a CLIP node loads.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFiles {
    pub name: String,
    /// `model.json` says the weights are random (a test model written by scripts/make_clip_onnx.py).
    pub random_weights: bool,
    pub image: PathBuf,
    pub text: PathBuf,
    pub vocab: PathBuf,
}

/// A registry name or a directory holding `image.onnx` and `text.onnx`.
pub fn resolve(model: &str) -> Result<ModelFiles, ModelError> {
    let as_path = Path::new(model);
    let (name, dir) = if as_path.is_dir() {
        let folder = as_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| model.to_string());
        (folder, as_path.to_path_buf())
    } else if model.contains(std::path::MAIN_SEPARATOR) && !registry()?.iter().any(|m| m.name == model) {
        return Err(ModelError::Io { path: as_path.to_path_buf(), message: "no such model directory".into() });
    } else {
        let spec = find(model)?;
        (spec.name.clone(), model_dir(&spec.name))
    };
    // What an export or the generator wrote beside the towers: its name wins over the folder's.
    let info = fs::read_to_string(dir.join("model.json")).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let name = info.as_ref().and_then(|v| v.get("name")?.as_str().map(str::to_string)).filter(|_| as_path.is_dir()).unwrap_or(name);
    let random_weights = info.as_ref().and_then(|v| v.get("random_weights")?.as_bool()).unwrap_or(false);
    let image = dir.join(IMAGE_FILE);
    let text = dir.join(TEXT_FILE);
    if !image.is_file() || !text.is_file() {
        let help = match find(&name) {
            Ok(spec) if spec.files.is_empty() => spec.export.unwrap_or_default(),
            Ok(spec) => format!("run `n2p models fetch {}`", spec.name),
            Err(_) => format!("a model directory holds {IMAGE_FILE} and {TEXT_FILE} (scripts/export_open_clip.py writes them)"),
        };
        return Err(ModelError::NotFetched { name, dir, help });
    }
    let local_vocab = dir.join(VOCAB_FILE);
    let vocab = if local_vocab.is_file() {
        local_vocab
    } else if let Some(v) = std::env::var_os("N2P_CLIP_VOCAB") {
        PathBuf::from(v)
    } else {
        return Err(ModelError::NotFetched {
            name,
            dir,
            help: format!("no {VOCAB_FILE} beside the towers and N2P_CLIP_VOCAB is not set (`source scripts/setup.sh` sets it)"),
        });
    };
    Ok(ModelFiles { name, random_weights, image, text, vocab })
}

pub fn sha256_file(path: &Path) -> Result<String, ModelError> {
    let mut f = File::open(path).map_err(io(path))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// How a file of a model stands in the store.
#[derive(Debug, Clone, PartialEq)]
pub enum FileState {
    Missing,
    /// A partial download of this many bytes.
    Partial(u64),
    Ok,
    Corrupt(String),
}

/// Checks each file of a fetched model against its size and sha256.
pub fn verify(spec: &ModelSpec) -> Result<Vec<(ModelFile, FileState)>, ModelError> {
    let dir = model_dir(&spec.name);
    let mut out = Vec::new();
    for f in &spec.files {
        let path = dir.join(&f.file);
        let part = partial_path(&path);
        let state = if path.is_file() {
            let len = fs::metadata(&path).map_err(io(&path))?.len();
            if len != f.size {
                FileState::Corrupt(format!("{len} bytes, {} expected", f.size))
            } else {
                let sum = sha256_file(&path)?;
                if sum == f.sha256 { FileState::Ok } else { FileState::Corrupt(format!("sha256 {sum}, {} expected", f.sha256)) }
            }
        } else if part.is_file() {
            FileState::Partial(fs::metadata(&part).map_err(io(&part))?.len())
        } else {
            FileState::Missing
        };
        out.push((f.clone(), state));
    }
    Ok(out)
}

fn partial_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".part");
    PathBuf::from(s)
}

/// Called with (file, bytes so far, total bytes).
pub trait FetchProgress {
    fn progress(&self, file: &str, done: u64, total: u64);
}

/// Downloads every file of a model that is not already present and verified, resuming partial
/// downloads with HTTP range requests and retrying a cut-off transfer from where it stopped.
pub fn fetch(spec: &ModelSpec, progress: &dyn FetchProgress) -> Result<PathBuf, ModelError> {
    if spec.files.is_empty() {
        return Err(ModelError::NoDownload { name: spec.name.clone(), help: spec.export.clone().unwrap_or_default() });
    }
    let dir = model_dir(&spec.name);
    fs::create_dir_all(&dir).map_err(io(&dir))?;
    install_crypto();
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_connect(Some(Duration::from_secs(30)))
        .timeout_recv_body(Some(Duration::from_secs(60)))
        .http_status_as_error(false)
        .build()
        .into();
    for f in &spec.files {
        let path = dir.join(&f.file);
        if path.is_file() && fs::metadata(&path).map_err(io(&path))?.len() == f.size && sha256_file(&path)? == f.sha256 {
            progress.progress(&f.file, f.size, f.size);
            continue;
        }
        download(&agent, f, &path, progress)?;
    }
    Ok(dir)
}

const ATTEMPTS: usize = 4;

fn download(agent: &ureq::Agent, f: &ModelFile, path: &Path, progress: &dyn FetchProgress) -> Result<(), ModelError> {
    let part = partial_path(path);
    let mut last_error = String::new();
    for _ in 0..ATTEMPTS {
        let have = fs::metadata(&part).map(|m| m.len()).unwrap_or(0);
        if have > f.size {
            fs::remove_file(&part).map_err(io(&part))?;
            continue;
        }
        if have < f.size {
            match transfer(agent, f, &part, have, progress) {
                Ok(()) => {}
                Err(Transfer::Fatal(e)) => return Err(e),
                Err(Transfer::Retry(m)) => {
                    last_error = m;
                    continue;
                }
            }
        }
        let len = fs::metadata(&part).map_err(io(&part))?.len();
        if len != f.size {
            last_error = format!("the transfer ended after {len} of {} bytes", f.size);
            continue;
        }
        let sum = sha256_file(&part)?;
        if sum != f.sha256 {
            fs::remove_file(&part).map_err(io(&part))?;
            return Err(ModelError::Checksum { path: path.to_path_buf(), expected: f.sha256.clone(), actual: sum });
        }
        fs::rename(&part, path).map_err(io(path))?;
        return Ok(());
    }
    Err(ModelError::Download {
        url: f.url.clone(),
        message: format!("{last_error}; {ATTEMPTS} attempts made, the partial file is kept and the next fetch resumes it"),
    })
}

enum Transfer {
    Retry(String),
    Fatal(ModelError),
}

fn transfer(agent: &ureq::Agent, f: &ModelFile, part: &Path, have: u64, progress: &dyn FetchProgress) -> Result<(), Transfer> {
    let fatal = |m: String| Transfer::Fatal(ModelError::Download { url: f.url.clone(), message: m });
    let mut req = agent.get(&f.url);
    if have > 0 {
        req = req.header("Range", &format!("bytes={have}-"));
    }
    let resp = req.call().map_err(|e| Transfer::Retry(e.to_string()))?;
    let status = resp.status().as_u16();
    let mut file = match status {
        206 if have > 0 => OpenOptions::new().append(true).open(part).map_err(|e| Transfer::Fatal(io(part)(e)))?,
        // The server ignored the range (or there was none): start over.
        200 => File::create(part).map_err(|e| Transfer::Fatal(io(part)(e)))?,
        416 => return Ok(()),
        s if (500..600).contains(&s) || s == 429 => return Err(Transfer::Retry(format!("HTTP {s}"))),
        s => return Err(fatal(format!("HTTP {s}"))),
    };
    let mut done = if status == 206 { have } else { 0 };
    let mut reader = resp.into_body().into_with_config().limit(f.size + 1).reader();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) => return Err(Transfer::Retry(e.to_string())),
        };
        file.write_all(&buf[..n]).map_err(|e| Transfer::Fatal(io(part)(e)))?;
        done += n as u64;
        progress.progress(&f.file, done, f.size);
    }
    file.sync_all().map_err(|e| Transfer::Fatal(io(part)(e)))?;
    Ok(())
}

/// ureq is built without a default TLS crypto provider (ring, not aws-lc-rs: the latter needs
/// cmake and minutes of C build); install ring's once. Another part of the process may have
/// installed one already; either is fine.
fn install_crypto() {
    static ONCE: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    #[allow(deprecated)]
    ONCE.get_or_init(|| drop(rustls::crypto::ring::default_provider().install_default()));
}

#[cfg(test)]
mod tests {
    use std::io::{BufRead, BufReader};
    use std::net::TcpListener;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    /// A one-file HTTP server honouring `Range: bytes=N-`; the first `cut` responses stop after
    /// half the body (a dropped connection).
    struct Server {
        url: String,
        requests: Arc<AtomicUsize>,
        ranged: Arc<AtomicUsize>,
    }

    fn serve(body: Vec<u8>, cut: usize) -> Server {
        let listener = TcpListener::bind("127.0.0.1:0").expect("binds");
        let url = format!("http://{}/model/image.onnx", listener.local_addr().expect("addr"));
        let requests = Arc::new(AtomicUsize::new(0));
        let ranged = Arc::new(AtomicUsize::new(0));
        let (rq, rg) = (requests.clone(), ranged.clone());
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { continue };
                let mut reader = BufReader::new(stream.try_clone().expect("clone"));
                let mut start = 0usize;
                loop {
                    let mut line = String::new();
                    if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                        break;
                    }
                    if let Some(r) = line.to_ascii_lowercase().strip_prefix("range: bytes=") {
                        start = r.trim().trim_end_matches('-').parse().unwrap_or(0);
                    }
                }
                let n = rq.fetch_add(1, Ordering::SeqCst);
                let part = &body[start.min(body.len())..];
                let head = if start > 0 {
                    rg.fetch_add(1, Ordering::SeqCst);
                    format!(
                        "HTTP/1.1 206 Partial Content\r\nContent-Length: {}\r\nContent-Range: bytes {start}-{}/{}\r\nConnection: close\r\n\r\n",
                        part.len(),
                        body.len() - 1,
                        body.len()
                    )
                } else {
                    format!("HTTP/1.1 200 OK\r\nContent-Length: {}\r\nConnection: close\r\n\r\n", part.len())
                };
                let _ = stream.write_all(head.as_bytes());
                let send = if n < cut { &part[..part.len() / 2] } else { part };
                let _ = stream.write_all(send);
                let _ = stream.flush();
            }
        });
        Server { url, requests, ranged }
    }

    struct Silent;
    impl FetchProgress for Silent {
        fn progress(&self, _: &str, _: u64, _: u64) {}
    }

    fn body() -> Vec<u8> {
        (0..300_000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect()
    }

    fn spec(url: &str, data: &[u8]) -> ModelSpec {
        let mut h = Sha256::new();
        h.update(data);
        ModelSpec {
            name: "test/served".into(),
            description: "served by the test".into(),
            embed_dim: 32,
            files: vec![ModelFile { file: IMAGE_FILE.into(), url: url.into(), sha256: hex(&h.finalize()), size: data.len() as u64 }],
            export: None,
        }
    }

    /// One test owns N2P_MODELS for the process (the variable is global).
    #[test]
    fn downloads_resume_verify_and_refuse_bad_bytes() {
        let store = tempfile::tempdir().expect("tmp");
        // SAFETY: no other test of this binary reads or writes N2P_MODELS.
        unsafe { std::env::set_var("N2P_MODELS", store.path()) };
        let data = body();

        // A connection cut halfway: the fetch retries with a range request and completes.
        let s = serve(data.clone(), 1);
        let m = spec(&s.url, &data);
        let dir = fetch(&m, &Silent).expect("fetches");
        assert_eq!(fs::read(dir.join(IMAGE_FILE)).expect("read"), data);
        assert_eq!((s.requests.load(Ordering::SeqCst), s.ranged.load(Ordering::SeqCst)), (2, 1));
        assert_eq!(verify(&m).expect("verifies")[0].1, FileState::Ok);
        // Present and verified: nothing is downloaded again.
        fetch(&m, &Silent).expect("fetches");
        assert_eq!(s.requests.load(Ordering::SeqCst), 2);

        // A partial file left by an earlier run is resumed, not restarted.
        let target = model_dir(&m.name).join(IMAGE_FILE);
        fs::remove_file(&target).expect("rm");
        fs::write(partial_path(&target), &data[..100_000]).expect("write part");
        assert_eq!(verify(&m).expect("verifies")[0].1, FileState::Partial(100_000));
        let s2 = serve(data.clone(), 0);
        let m2 = spec(&s2.url, &data);
        fetch(&m2, &Silent).expect("resumes");
        assert_eq!(fs::read(&target).expect("read"), data);
        assert_eq!((s2.requests.load(Ordering::SeqCst), s2.ranged.load(Ordering::SeqCst)), (1, 1));

        // Bytes that do not match the checksum are refused and removed.
        fs::remove_file(&target).expect("rm");
        let mut wrong = data.clone();
        wrong[1234] ^= 1;
        let s3 = serve(wrong, 0);
        let e = fetch(&spec(&s3.url, &data), &Silent).expect_err("checksum");
        assert!(matches!(e, ModelError::Checksum { .. }), "{e}");
        assert!(!target.exists() && !partial_path(&target).exists());

        // A server that always cuts the transfer: the error says the partial file is kept.
        let s4 = serve(data.clone(), usize::MAX);
        let e = fetch(&spec(&s4.url, &data), &Silent).expect_err("truncated").to_string();
        assert!(e.contains("partial file is kept"), "{e}");

        // A corrupted file in the store is reported by verify.
        fs::write(&target, &data[..10]).expect("write");
        assert!(matches!(verify(&m).expect("verifies")[0].1, FileState::Corrupt(_)));
        unsafe { std::env::remove_var("N2P_MODELS") };
    }

    #[test]
    fn the_registry_knows_the_papers_model_and_says_how_to_make_it() {
        let all = builtin();
        let paper = all.iter().find(|m| m.name == "ViT-B-16/datacomp_xl_s13b_b90k").expect("listed");
        assert!(paper.files.is_empty() && paper.export.as_deref().is_some_and(|e| e.contains("export_open_clip.py")));
        let small = all.iter().find(|m| m.name == "ViT-B-32/openai").expect("listed");
        assert!(small.files.iter().all(|f| f.sha256.len() == 64 && f.size > 1_000_000 && f.url.starts_with("https://")));
        let e = find("nope").expect_err("unknown").to_string();
        assert!(e.contains("ViT-B-32/openai"), "{e}");
    }
}
