//! `report`: a self-contained HTML page per scene (PNG renders embedded, and also written beside
//! it): the input views with the canonical view marked, the caption, the material dictionaries,
//! point-cloud renders from training poses coloured by CLIP-feature PCA, by material and by each
//! property (with a colour bar), the predicted values with their ranges next to the ground truth,
//! and the digests of everything it was made from.

use crate::files::failed;
use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;
use glam::DVec3;
use image::{Rgb, RgbImage};

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value, kind_params};
use n2p_engine::{NodeContext, Outputs};

use crate::artifacts::{Caption, MaterialDict};
use crate::artifacts::{Features, PropertyField, ScalarRange, Space};
use crate::html::{esc, png};
use n2p_scene::colour::{palette, pca_colours, viridis};
use n2p_scene::{Camera, Scene};

/// Splats points into a camera's image with a z-buffer: a `radius`-pixel disc per point on white.
pub fn render_points(camera: &Camera, points: &[[f32; 3]], colours: &[[u8; 3]], width: u32, radius: i32) -> RgbImage {
    let scale = width as f64 / camera.intrinsics.width as f64;
    let height = ((camera.intrinsics.height as f64 * scale).round() as u32).max(1);
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let mut z = vec![f64::INFINITY; (width * height) as usize];
    for (p, c) in points.iter().zip(colours) {
        let w = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let Some(uv) = camera.project(w) else { continue };
        let depth = camera.world_to_cv(w).z;
        let (cx, cy) = ((uv.x * scale) as i32, (uv.y * scale) as i32);
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy > radius * radius {
                    continue;
                }
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= width as i32 || y >= height as i32 {
                    continue;
                }
                let k = (y as u32 * width + x as u32) as usize;
                if depth < z[k] {
                    z[k] = depth;
                    img.put_pixel(x as u32, y as u32, Rgb(*c));
                }
            }
        }
    }
    img
}

fn colour_bar(lo: f32, hi: f32, unit: &str) -> String {
    let stops: Vec<String> = (0..=8)
        .map(|i| {
            let c = viridis(i as f64 / 8.0);
            format!("rgb({},{},{}) {}%", c[0], c[1], c[2], i * 100 / 8)
        })
        .collect();
    format!(
        "<div class=bar><span>{lo:.4}</span><div class=grad style=\"background:linear-gradient(to right,{})\"></div><span>{hi:.4} {}</span></div>",
        stops.join(","),
        esc(unit)
    )
}

kind_params! {
    pub struct Params {
        /// the directory to write (created)
        dir: String = (ParamType::Path, None),
        /// training poses to render the points from
        views: i64 = (ParamType::Int { min: Some(1), max: Some(12) }, Some(Value::Int(3))),
        /// render width in pixels
        size: i64 = (ParamType::Int { min: Some(64), max: Some(2048) }, Some(Value::Int(320))),
    }
}

pub struct Report {
    schema: NodeSchema,
}

impl Report {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "report",
            1,
            "Writes a self-contained HTML report of a scene (and its PNG renders) into a directory: the views with the canonical one marked, the caption, the material dictionaries, point renders by CLIP-feature PCA, by material and by property with colour bars, the predicted values beside the ground truth, and the digests of its inputs.",
        )
        .params::<Params>()
        .input("scene", types::SCENE, "the scene")
        .optional_input("caption", types::CAPTION, "the caption")
        .many_input("materials", types::MATERIAL_DICT, "material dictionaries (density, thickness, ...)")
        .optional_input("features", types::FEATURES, "point features (rendered by PCA)")
        .many_input("fields", types::PROPERTY_FIELD, "property fields (rendered by value and by material)")
        .many_input("values", types::SCALAR_RANGE, "predicted values (a mass) and ground truths")
        .output("html", types::REPORT, "the report page")
        .determinism(Determinism::Sink);
        Self { schema }
    }
}

impl Default for Report {
    fn default() -> Self {
        Self::new()
    }
}

fn world(scene: &Scene, positions: &[[f32; 3]], space: Space) -> Vec<[f32; 3]> {
    match space {
        Space::World => positions.to_vec(),
        Space::Field => scene.header.transform.points_to_world(positions),
    }
}

impl NodeKind for Report {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let dir = Path::new(p.dir.as_str());
        std::fs::create_dir_all(dir).map_err(|e| NodeError::caused_by(format!("creating {}", dir.display()), e))?;
        let size = p.size as u32;
        let n_views = (p.views as usize).min(scene.len());
        let cams = scene.cameras();
        let poses: Vec<usize> = (0..n_views).map(|i| i * scene.len() / n_views.max(1)).collect();
        let canonical = scene.header.canonical_view();
        let b64 = |bytes: &[u8]| base64::engine::general_purpose::STANDARD.encode(bytes);
        let mut files = Vec::new();
        let mut save = |name: String, img: &RgbImage| -> Result<String, NodeError> {
            let bytes = png(img)?;
            let path = dir.join(&name);
            ctx.write_file(&path, &bytes)?;
            files.push(name.clone());
            Ok(format!(
                "<figure><img src=\"data:image/png;base64,{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                b64(&bytes),
                esc(&name),
                esc(&name)
            ))
        };

        let name = esc(&scene.header.name);
        let mut h = String::new();
        let _ = write!(
            h,
            "<!doctype html><html><head><meta charset=utf-8><title>n2p: {name}</title><style>body{{font:14px system-ui,sans-serif;margin:2em;max-width:1200px}}figure{{display:inline-block;margin:4px;text-align:center}}img{{max-width:{size}px;border:1px solid #ccc}}.canon img{{border:3px solid #d62728}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:left}}.bar{{display:flex;align-items:center;gap:6px;margin:4px 0}}.grad{{width:240px;height:12px}}.sw{{display:inline-block;width:12px;height:12px;margin-right:4px}}</style></head><body><h1>{name}</h1>"
        );

        // Values beside ground truth.
        let values: Vec<ScalarRange> = ctx
            .inputs_of("values")
            .iter()
            .enumerate()
            .map(|(i, a)| ScalarRange::from_artifact(a, &format!("value {i}")))
            .collect::<Result<_, _>>()?;
        if !values.is_empty() {
            h.push_str("<h2>Results</h2><table><tr><th>what</th><th>value</th><th>range</th><th>method</th></tr>");
            for v in &values {
                if let Some(why) = &v.absent {
                    let _ = write!(h, "<tr><td>{}</td><td>not known</td><td></td><td>{}</td></tr>", esc(&v.property), esc(why));
                    continue;
                }
                let range = if (v.high - v.low).abs() > 1e-12 { format!("[{:.4}, {:.4}]", v.low, v.high) } else { String::new() };
                let _ = write!(
                    h,
                    "<tr><td>{}</td><td>{:.4} {}</td><td>{range}</td><td>{}</td></tr>",
                    esc(&v.property),
                    v.point(),
                    esc(&v.unit),
                    esc(v.method.as_deref().unwrap_or(""))
                );
            }
            h.push_str("</table>");
        }

        if let Some(a) = ctx.inputs_of("caption").first() {
            let c = Caption::from_artifact(a)?;
            let _ = write!(
                h,
                "<h2>Caption</h2><p>“{}” <small>({}{})</small></p>",
                esc(&c.text),
                esc(&c.source),
                c.view_name.map(|v| format!(", view {}", esc(&v))).unwrap_or_default()
            );
        }

        h.push_str("<h2>Views</h2><p>The canonical view (75th percentile of mask area) is outlined in red.</p>");
        // Every eighth view or so, and the canonical one if that skipped it.
        let step = (scene.len() / 8).max(1);
        for i in (0..scene.len()).step_by(step).chain(canonical.filter(|c| c % step != 0)) {
            ctx.check_cancelled()?;
            let img = image::DynamicImage::ImageRgba8(scene.image(i).map_err(failed)?).to_rgb8();
            let thumb = image::imageops::resize(
                &img,
                size / 2,
                ((img.height() * (size / 2)) / img.width().max(1)).max(1),
                image::imageops::FilterType::Triangle,
            );
            let fig = save(format!("view_{i:03}.png"), &thumb)?;
            if Some(i) == canonical {
                let _ = write!(h, "<span class=canon>{fig}</span>");
            } else {
                h.push_str(&fig);
            }
        }

        for a in ctx.inputs_of("materials") {
            let d = MaterialDict::from_artifact(a)?;
            let _ = write!(
                h,
                "<h2>Materials: {} <small>({}, {})</small></h2><table><tr><th>material</th><th>low</th><th>high</th></tr>",
                esc(&d.property),
                esc(&d.provider),
                esc(&d.model)
            );
            for (i, e) in d.entries.iter().enumerate() {
                let c = palette(i);
                let _ = write!(
                    h,
                    "<tr><td><span class=sw style=\"background:rgb({},{},{})\"></span>{}</td><td>{} {}</td><td>{} {}</td></tr>",
                    c[0],
                    c[1],
                    c[2],
                    esc(&e.name),
                    e.low,
                    esc(&d.unit),
                    e.high,
                    esc(&d.unit)
                );
            }
            h.push_str("</table>");
        }

        let radius = (size as i32 / 160).max(1);
        if let Some(a) = ctx.inputs_of("features").first() {
            let f = Features::from_artifact(a)?;
            if let Some((pos, space)) = &f.positions {
                let pts = world(&scene, pos, *space);
                let colours = pca_colours(&f.vectors, f.dim);
                let _ = write!(
                    h,
                    "<h2>CLIP features <small>({}, {} points, first three principal components as RGB)</small></h2>",
                    esc(&f.model),
                    pts.len()
                );
                for &v in &poses {
                    h.push_str(&save(format!("features_view{v:03}.png"), &render_points(&cams[v], &pts, &colours, size, radius))?);
                }
            }
        }

        for (k, a) in ctx.inputs_of("fields").iter().enumerate() {
            ctx.check_cancelled()?;
            let f = PropertyField::from_artifact(a)?;
            let pts = world(&scene, &f.positions, f.space);
            let (by_value, lo, hi) = n2p_scene::colour::by_value(&f.centres());
            let by_material: Vec<[u8; 3]> = crate::regress::material_index(&f).into_iter().map(palette).collect();
            let _ = write!(h, "<h2>{} <small>({} points; {})</small></h2>", esc(&f.property), pts.len(), esc(&f.method));
            h.push_str(&colour_bar(lo, hi, &f.unit));
            for &v in &poses {
                h.push_str(&save(format!("{}_{k}_view{v:03}.png", f.property), &render_points(&cams[v], &pts, &by_value, size, radius))?);
            }
            h.push_str("<p>By most probable material: ");
            for (i, m) in f.materials.iter().enumerate() {
                let c = palette(i);
                let _ = write!(h, "<span class=sw style=\"background:rgb({},{},{})\"></span>{} ", c[0], c[1], c[2], esc(&m.name));
            }
            h.push_str("</p>");
            for &v in &poses {
                h.push_str(&save(
                    format!("{}_{k}_material_view{v:03}.png", f.property),
                    &render_points(&cams[v], &pts, &by_material, size, radius),
                )?);
            }
        }

        h.push_str("<h2>Provenance</h2><table><tr><th>input</th><th>digest</th></tr>");
        let ports = ["scene", "caption", "materials", "features", "fields", "values"];
        for port in ports {
            for a in ctx.inputs_of(port) {
                let _ = write!(h, "<tr><td>{port} ({})</td><td><code>{}</code></td></tr>", a.ty, a.digest.hex());
            }
        }
        let _ = write!(
            h,
            "</table><p><small>written by n2p {} ({} PNG files beside this page)</small></p></body></html>",
            env!("CARGO_PKG_VERSION"),
            files.len()
        );
        let path = dir.join("report.html");
        ctx.write_file(&path, h.as_bytes())?;
        ctx.note(format!("wrote {} and {} PNG renders", path.display(), files.len()));
        Ok(Outputs::from([("html".to_string(), h.into_bytes())]))
    }
}

/// Renders are deterministic functions of their inputs; the test checks a splat lands where the
/// camera projects the point and that nearer points win.
#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;
    use n2p_scene::Intrinsics;

    #[test]
    fn points_splat_where_they_project_and_the_nearest_wins() {
        let cam = Camera {
            intrinsics: Intrinsics { fx: 50.0, fy: 50.0, cx: 50.0, cy: 50.0, width: 100, height: 100, distortion: Default::default() },
            camera_to_world: DMat4::from_translation(DVec3::new(0.0, 0.0, 3.0)),
        };
        let pts = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.5, 0.0, 0.0]];
        let cols = [[255, 0, 0], [0, 0, 255], [0, 255, 0]];
        let img = render_points(&cam, &pts, &cols, 100, 1);
        assert_eq!(img.get_pixel(50, 50).0, [0, 0, 255], "the nearer point covers the farther one");
        let uv = cam.project(DVec3::new(0.5, 0.0, 0.0)).expect("projects");
        assert_eq!(img.get_pixel(uv.x as u32, uv.y as u32).0, [0, 255, 0]);
        assert_eq!(img.get_pixel(5, 5).0, [255, 255, 255]);
    }
}
