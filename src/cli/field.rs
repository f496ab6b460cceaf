//! `n2p field render`: images from a trained radiance field.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::{CacheSpec, exit, load_blob};
use crate::output;

#[derive(clap::Subcommand)]
pub(crate) enum FieldCommand {
    /// Render RGB (and depth) from a trained field at a training pose or an orbit pose.
    Render {
        /// The `radiance_field` artifact's digest (`n2p graph run` prints it).
        digest: String,
        /// A training camera's index.
        #[arg(long, conflicts_with = "orbit")]
        view: Option<usize>,
        /// An orbit pose around where the cameras look: azimuth and elevation in degrees, `30,20`.
        #[arg(long, value_name = "AZ,EL")]
        orbit: Option<String>,
        /// Render a square image of this many pixels a side (default: the camera's own size).
        #[arg(long)]
        size: Option<u32>,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
}

pub(crate) fn field_command(cmd: FieldCommand, cache: CacheSpec) -> Result<u8> {
    let FieldCommand::Render { digest, view, orbit, size, out } = cmd;
    let (d, bytes) = match load_blob(cache, &digest)? {
        Ok(b) => b,
        Err(code) => return Ok(code),
    };
    let (field, header) = match n2p_kinds::artifacts::radiance_field::from_bytes(&bytes, &format!("artifact {}", d.short())) {
        Ok(f) => f,
        Err(e) => {
            output::eprint_line(&format!("error: {e} (is {} a radiance_field artifact?)", d.short()));
            return Ok(exit::ERROR);
        }
    };
    let Some(first) = header.cameras.first().copied() else {
        output::eprint_line("error: the field has no training cameras to start from");
        return Ok(exit::ERROR);
    };
    let mut camera = match (view, &orbit) {
        (Some(i), _) => match header.cameras.get(i) {
            Some(c) => *c,
            None => {
                output::eprint_line(&format!("error: --view {i}: the field has {} training cameras", header.cameras.len()));
                return Ok(exit::GRAPH_ERROR);
            }
        },
        (None, Some(spec)) => {
            let parts: Vec<f64> = spec.split(',').filter_map(|p| p.trim().parse().ok()).collect();
            let [az, el] = parts[..] else {
                output::eprint_line(&format!("error: --orbit {spec}: write azimuth,elevation in degrees, e.g. 30,20"));
                return Ok(exit::GRAPH_ERROR);
            };
            let target_f = n2p_kinds::depth_extract::look_at_point(&field, &header.cameras);
            let target = field.transform.field_to_world(target_f);
            let radius = header.cameras.iter().map(|c| (c.center() - target).length()).sum::<f64>() / header.cameras.len() as f64;
            let (az, el) = (az.to_radians(), el.to_radians());
            // Orbit in field space (its +Z is the cameras' mean up), then back to world.
            let offset_f = glam::DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let eye = field.transform.field_to_world(target_f + offset_f * field.transform.length_to_field(radius));
            n2p_scene::Camera::look_at(first.intrinsics, eye, target)
        }
        (None, None) => first,
    };
    if let Some(s) = size {
        let k = &mut camera.intrinsics;
        let (sx, sy) = (s as f64 / k.width as f64, s as f64 / k.height as f64);
        *k = n2p_scene::Intrinsics {
            fx: k.fx * sx,
            fy: k.fy * sy,
            cx: k.cx * sx,
            cy: k.cy * sy,
            width: s,
            height: s,
            distortion: k.distortion,
        };
    }
    let (color, _, _) = n2p_nerf::train::render_view(&field, &camera, [1.0; 3]);
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        let c = color[(y * w + x) as usize];
        image::Rgb(c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
    });
    img.save(&out).with_context(|| format!("writing {}", out.display()))?;
    println!("rendered {w}x{h} from the field ({} backend, {} steps) to {}", header.backend, header.steps, out.display());
    Ok(exit::OK)
}
