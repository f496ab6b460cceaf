//! `n2p scene synth|dataset|generate|check|import|export`: synthetic scenes with exact ground
//! truth, a procedural benchmark of them, checking captured ones, and converting captures from
//! and to other tools.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::exit;
use crate::output;

#[derive(clap::Subcommand)]
pub(crate) enum SceneCommand {
    /// Render a synthetic scene with exact ground truth from a RON description (graphs/scenes/).
    Synth {
        /// The scene description.
        desc: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        render: RenderArgs,
    },
    /// Render an ABO-500-style dataset of synthetic scenes (splits.json, filtered_product_weights.json,
    /// scenes/<ASIN>_SYN/) for graphs/abo500.ron.
    Dataset {
        /// Scene descriptions (graphs/scenes/*.ron).
        #[arg(required = true)]
        descs: Vec<PathBuf>,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// The split of splits.json the scenes go in.
        #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
        split: String,
        #[command(flatten)]
        render: RenderArgs,
    },
    /// Generate and render a procedural benchmark: objects of eleven families with sizes, walls
    /// and materials drawn from sourced tables, each object in its own split (60/20/20), as an
    /// ABO-500-style dataset with benchmark.json (docs/scenes.md).
    Generate {
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// How many objects.
        #[arg(long, default_value_t = 240, value_parser = clap::value_parser!(u64).range(1..))]
        count: u64,
        /// Seeds the objects (shapes, materials, splits); `--seed` seeds the rendering apart from it.
        #[arg(long, default_value_t = 1)]
        object_seed: u64,
        #[command(flatten)]
        render: RenderArgs,
    },
    /// Load a nerfstudio scene directory, check it, and summarise it.
    Check { dir: PathBuf },
    /// Convert a capture into a nerfstudio scene (checked as `scene check` does).
    Import {
        /// What made the capture.
        #[arg(value_enum)]
        kind: ImportKind,
        /// The capture: a COLMAP project or model folder, a Record3D EXR + JPG export, a Polycam
        /// raw data export.
        src: PathBuf,
        /// The scene folder to write (new or empty).
        #[arg(long)]
        out: PathBuf,
        /// COLMAP: the image folder, when it is not `images/` beside the model.
        #[arg(long)]
        images: Option<PathBuf>,
        /// The lowest LiDAR confidence kept (0 low, 1 medium, 2 high) where the capture has
        /// confidence maps (Polycam).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(0..=2))]
        min_confidence: u8,
        /// A description of the object, written to the scene's metadata.json (the caption's
        /// fallback).
        #[arg(long)]
        description: Option<String>,
    },
    /// Write a scene's cameras and images for other tools.
    Export {
        #[arg(value_enum)]
        format: ExportFormat,
        /// The nerfstudio scene folder.
        scene: PathBuf,
        /// The folder to write (new or empty): sparse/0/{cameras,images,points3D}.txt and images/.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::ValueEnum, Clone, Copy)]
pub(crate) enum ImportKind {
    /// A COLMAP sparse model (text or binary) and its images.
    Colmap,
    /// Record3D's EXR + JPG export (metadata.json, rgb/, depth/).
    Record3d,
    /// Polycam's raw data export (keyframes/ with images, cameras, depth, confidence).
    Polycam,
}

#[derive(clap::ValueEnum, Clone, Copy)]
pub(crate) enum ExportFormat {
    /// A COLMAP text model.
    Colmap,
}

/// How synthetic scenes are rendered (`scene synth`, `scene dataset`, `scene generate`).
#[derive(clap::Args, Clone, Copy)]
pub(crate) struct RenderArgs {
    #[arg(long, default_value_t = 30)]
    views: usize,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    size: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Plain RGB images without the object's silhouette as alpha, as a camera gives them (a
    /// description's `surroundings` puts a floor and a backdrop around the object).
    #[arg(long)]
    no_alpha: bool,
}

impl RenderArgs {
    fn options(self) -> n2p_scene::synth::SynthOptions {
        n2p_scene::synth::SynthOptions {
            views: self.views,
            width: self.size,
            height: self.size,
            seed: self.seed,
            alpha: !self.no_alpha,
            ..Default::default()
        }
    }
}

/// A synthetic scene description, or the exit code after printing why it does not load.
fn load_synth_object(desc: &Path) -> std::result::Result<n2p_scene::synth::Object, u8> {
    n2p_scene::synth::Object::load(desc).map_err(|e| {
        output::eprint_line(&format!("error: {e}"));
        exit::GRAPH_ERROR
    })
}

pub(crate) fn scene_command(cmd: SceneCommand) -> Result<u8> {
    match cmd {
        SceneCommand::Synth { desc, out, render } => {
            let object = match load_synth_object(&desc) {
                Ok(o) => o,
                Err(code) => return Ok(code),
            };
            let bar = output::stderr_bar(render.views as u64);
            bar.set_message("rendering views");
            let started = std::time::Instant::now();
            let gt = n2p_scene::synth::write_scene(&object, &out, &render.options(), |done, _| bar.set_position(done as u64))
                .with_context(|| format!("writing the scene to {}", out.display()))?;
            bar.finish_and_clear();
            println!(
                "wrote {} ({} views of {s}x{s}) to {} in {:.1} s: mass {:.4} kg, volume {:.6} m^3",
                gt.name,
                render.views,
                out.display(),
                started.elapsed().as_secs_f64(),
                gt.mass_kg,
                gt.volume_m3,
                s = render.size
            );
            Ok(exit::OK)
        }
        SceneCommand::Dataset { descs, out, split, render } => {
            let mut objects = Vec::with_capacity(descs.len());
            for d in &descs {
                match load_synth_object(d) {
                    Ok(o) => objects.push(o),
                    Err(code) => return Ok(code),
                }
            }
            let bar = output::stderr_bar(objects.len() as u64);
            let started = std::time::Instant::now();
            let written = n2p_scene::synth::write_dataset(&objects, &out, &render.options(), &split, |i, name| {
                bar.set_position(i as u64);
                bar.set_message(format!("rendering {name}"));
            })
            .with_context(|| format!("writing the dataset to {}", out.display()))?;
            bar.finish_and_clear();
            for w in &written {
                println!("  {}: {} ({:.4} kg)", w.scene, w.truth.description, w.truth.mass_kg);
            }
            println!(
                "wrote {} scenes ({} views of {s}x{s}) in split `{split}` to {} in {:.1} s",
                written.len(),
                render.views,
                out.display(),
                started.elapsed().as_secs_f64(),
                s = render.size
            );
            Ok(exit::OK)
        }
        SceneCommand::Generate { out, count, object_seed, render } => {
            use n2p_scene::synth::generate::{Split, generate, write_generated};
            let mut objects = Vec::new();
            for g in generate(object_seed, usize::try_from(count).context("--count is too large")?) {
                let name = g.desc.name.clone();
                let object = n2p_scene::synth::Object::build(g.desc, Path::new("."))
                    .with_context(|| format!("building the generated object {name}"))?;
                objects.push((object, g.split, g.family));
            }
            let bar = output::stderr_bar(objects.len() as u64);
            let started = std::time::Instant::now();
            let written = write_generated(&objects, object_seed, &out, &render.options(), |i, name| {
                bar.set_position(i as u64);
                bar.set_message(format!("rendering {name}"));
            })
            .with_context(|| format!("writing the benchmark to {}", out.display()))?;
            bar.finish_and_clear();
            for (w, (_, split, family)) in written.iter().zip(&objects) {
                println!("  {} [{}] {family}: {} ({:.4} kg)", w.scene, split.as_str(), w.truth.description, w.truth.mass_kg);
            }
            let n = |s: Split| objects.iter().filter(|o| o.1 == s).count();
            println!(
                "wrote {} scenes (train {}, val {}, test {}; object seed {object_seed}; {} views of {s}x{s}) to {} in {:.1} s",
                written.len(),
                n(Split::Train),
                n(Split::Val),
                n(Split::Test),
                render.views,
                out.display(),
                started.elapsed().as_secs_f64(),
                s = render.size
            );
            Ok(exit::OK)
        }
        SceneCommand::Import { kind, src, out, images, min_confidence, description } => {
            use n2p_scene::capture::{CaptureKind, ImportOptions};
            let kind = match kind {
                ImportKind::Colmap => CaptureKind::Colmap,
                ImportKind::Record3d => CaptureKind::Record3d,
                ImportKind::Polycam => CaptureKind::Polycam,
            };
            let opts = ImportOptions { images, min_confidence, description };
            match n2p_scene::capture::import(kind, &src, &out, &opts) {
                Ok(s) => {
                    for n in &s.notes {
                        output::eprint_line(&format!("note: {n}"));
                    }
                    println!(
                        "wrote {} ({} views, {} with depth, {} with a mask); check it with `n2p scene check {}`",
                        out.display(),
                        s.views,
                        s.with_depth,
                        s.with_mask,
                        out.display()
                    );
                    if s.with_mask < s.views {
                        println!(
                            "  {} views have no mask: load_scene masks them by the object's box from depth (crop: auto; see docs/scenes.md)",
                            s.views - s.with_mask
                        );
                    }
                    Ok(exit::OK)
                }
                Err(e) => {
                    output::eprint_line(&format!("error: {e}"));
                    Ok(exit::GRAPH_ERROR)
                }
            }
        }
        SceneCommand::Export { format: ExportFormat::Colmap, scene, out } => match n2p_scene::capture::colmap::export(&scene, &out) {
            Ok(n) => {
                println!("wrote {} views as a COLMAP text model to {}", n, out.join("sparse/0").display());
                Ok(exit::OK)
            }
            Err(e) => {
                output::eprint_line(&format!("error: {e}"));
                Ok(exit::GRAPH_ERROR)
            }
        },
        SceneCommand::Check { dir } => {
            let scene = match n2p_scene::nerfstudio::load(&dir, &Default::default()) {
                Ok(s) => s,
                Err(e) => {
                    output::eprint_line(&format!("error: {e}"));
                    return Ok(exit::GRAPH_ERROR);
                }
            };
            let h = &scene.header;
            println!("scene `{}`: {} views", h.name, h.views.len());
            if let Some(v) = h.views.first() {
                let k = v.camera.intrinsics;
                println!(
                    "  first view {}: {}x{}, fx {:.1} fy {:.1} cx {:.1} cy {:.1}, mask from {:?}",
                    v.name, k.width, k.height, k.fx, k.fy, k.cx, k.cy, v.mask
                );
            }
            let with_depth = h.views.iter().filter(|v| v.depth.is_some()).count();
            println!("  depth maps: {with_depth} of {}", h.views.len());
            println!("  world to field: scale {:.4} (1 field unit = {:.4} world units)", h.transform.scale, 1.0 / h.transform.scale);
            match &h.ground_truth {
                Some(gt) => {
                    println!("  ground truth: mass {} kg (from {})", gt.mass_kg.map_or("unknown".into(), |m| format!("{m:.4}")), gt.source)
                }
                None => println!("  ground truth: none"),
            }
            if let Some(d) = &h.description {
                println!("  description: {d}");
            }
            Ok(exit::OK)
        }
    }
}
