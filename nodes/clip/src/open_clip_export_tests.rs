//! The paper's CLIP, proven end to end: `scripts/export_open_clip.py` exports ViT-B-16 (seed-0
//! random weights, so nothing is downloaded) to n2p's two-tower layout, n2p loads it, and its
//! L2-normalised image and text embeddings (n2p's own tokenizer and preprocessing) match torch's
//! (OpenCLIP's own) on the same inputs within 1e-4.
//!
//! torch is large, so this runs only when `N2P_TEST_OPEN_CLIP` names a Python with `torch`,
//! `onnxscript` and `open_clip_torch` (`N2P_TEST_OPEN_CLIP_MODEL` picks another architecture).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::preprocess::preprocess;
use crate::runtime::{ClipModel, ExecutionProvider};
use crate::tokenizer::Tokenizer;

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts").join(name)
}

fn run(python: &str, args: &[&str]) -> String {
    let o = Command::new(python).args(args).output().expect("python runs");
    assert!(o.status.success(), "{python} {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn max_abs_diff(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (*x as f64 - y).abs()).fold(0.0, f64::max)
}

#[test]
fn an_open_clip_export_gives_torchs_embeddings() {
    let Ok(python) = std::env::var("N2P_TEST_OPEN_CLIP") else {
        eprintln!("N2P_TEST_OPEN_CLIP is not set: the OpenCLIP export check is skipped (it needs torch)");
        return;
    };
    let arch = std::env::var("N2P_TEST_OPEN_CLIP_MODEL").unwrap_or_else(|_| "ViT-B-16".into());
    let d = tempfile::tempdir().expect("tmp");
    let out = d.path().join("model");
    let started = std::time::Instant::now();
    run(&python, &[&script("export_open_clip.py").to_string_lossy(), "--model", &arch, "--out", &out.to_string_lossy()]);
    let export_s = started.elapsed().as_secs_f64();
    // Two pictures that exercise the resize and the centre crop: a wide gradient and a tall,
    // noisy one.
    let wide = image::RgbImage::from_fn(320, 200, |x, y| image::Rgb([(x % 256) as u8, (y * 255 / 199) as u8, ((x + y) % 97) as u8 * 2]));
    let tall = image::RgbImage::from_fn(150, 260, |x, y| {
        let h = (x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503)).wrapping_mul(2246822519);
        image::Rgb([(h >> 8) as u8, (h >> 16) as u8, (h >> 24) as u8])
    });
    let paths = [d.path().join("wide.png"), d.path().join("tall.png")];
    wide.save(&paths[0]).expect("save");
    tall.save(&paths[1]).expect("save");
    let texts = ["a photo of a ceramic mug", "Steel, WOOD & glass!", "a  caf\u{e9}   table"];
    let mut args = vec![script("open_clip_reference.py").to_string_lossy().into_owned(), "--model".into(), arch.clone()];
    for p in &paths {
        args.extend(["--image".into(), p.to_string_lossy().into_owned()]);
    }
    for t in texts {
        args.extend(["--text".into(), t.to_string()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let reference: serde_json::Value = serde_json::from_str(&run(&python, &args)).expect("reference json");
    let rows = |k: &str| -> Vec<Vec<f64>> { serde_json::from_value(reference[k].clone()).expect("rows") };

    // Resolved as a graph's `clip_model` names a model directory.
    let files = crate::models::resolve(&out.to_string_lossy()).expect("the export resolves as a model");
    assert_eq!((files.name.as_str(), files.random_weights), (format!("{arch}/random-seed0").as_str(), true));
    let tokenizer = Tokenizer::from_file(&files.vocab).expect("vocab");
    let model =
        ClipModel::load(&files.name, &files.image, &files.text, tokenizer, ExecutionProvider::Cpu, 2).expect("n2p loads the export");
    let pixels: Vec<f32> = [wide, tall].iter().flat_map(preprocess).collect();
    let images = model.encode_images(&pixels, 2).expect("images");
    let texts: Vec<String> = texts.iter().map(|t| t.to_string()).collect();
    let text = model.encode_texts(&texts).expect("texts");
    let dim = model.dim;
    let (want_i, want_t) = (rows("image"), rows("text"));
    let di = (0..2).map(|i| max_abs_diff(&images[i * dim..(i + 1) * dim], &want_i[i])).fold(0.0, f64::max);
    let dt = (0..texts.len()).map(|i| max_abs_diff(&text[i * dim..(i + 1) * dim], &want_t[i])).fold(0.0, f64::max);
    eprintln!(
        "{arch} (seed-0 random weights, {dim}-d): export {export_s:.1} s; max |n2p - torch| image {di:.2e}, text {dt:.2e} (bound 1e-4)"
    );
    assert!(di <= 1e-4 && dt <= 1e-4, "image {di:.3e}, text {dt:.3e}");
    // The bound means something only if different inputs give clearly different embeddings.
    let apart = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let (si, st) = (apart(&want_i[0], &want_i[1]), apart(&want_t[0], &want_t[1]));
    eprintln!("  different inputs differ by {si:.2e} (images) and {st:.2e} (texts)");
    assert!(si > 1e-2 && st > 1e-2, "the random model barely tells inputs apart: {si:.2e}, {st:.2e}");
}
