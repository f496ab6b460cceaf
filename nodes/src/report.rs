//! `report`: a self-contained HTML page per scene (PNG renders embedded, and also written beside
//! it): the input views with the canonical view marked, the caption, the material dictionaries,
//! point-cloud renders from training poses coloured by CLIP-feature PCA, by material and by each
//! property (with a colour bar), the predicted values with their ranges next to the ground truth,
//! and the digests of everything it was made from.

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;
use glam::DVec3;
use image::{Rgb, RgbImage};

use n2p_engine::registry::{NodeContext, Outputs};
use n2p_engine::{ArtifactType, Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{Features, PropertyField, ScalarRange, Space};
use crate::colour::{palette, pca_colours, viridis};
use crate::materials::{Caption, MaterialDict};
use crate::scene::{Camera, Scene};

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

fn png(img: &RgbImage) -> Result<Vec<u8>, NodeError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).map_err(|e| NodeError::failed(format!("encoding a PNG: {e}")))?;
    Ok(out.into_inner())
}

/// Element text for HTML: `&`, `<` and `>` escaped.
pub fn esc_text(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Text that may also stand in a quoted attribute.
pub fn esc(s: &str) -> String {
    esc_text(s).replace('"', "&quot;")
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
        .param("dir", ParamType::Path, None, "the directory to write (created)")
        .param("views", ParamType::Int { min: Some(1), max: Some(12) }, Some(Value::Int(3)), "training poses to render the points from")
        .param("size", ParamType::Int { min: Some(64), max: Some(2048) }, Some(Value::Int(320)), "render width in pixels")
        .input("scene", ArtifactType::SCENE, "the scene")
        .optional_input("caption", ArtifactType::CAPTION, "the caption")
        .many_input("materials", ArtifactType::MATERIAL_DICT, "material dictionaries (density, thickness, ...)")
        .optional_input("features", ArtifactType::FEATURES, "point features (rendered by PCA)")
        .many_input("fields", ArtifactType::PROPERTY_FIELD, "property fields (rendered by value and by material)")
        .many_input("values", ArtifactType::SCALAR_RANGE, "predicted values (a mass) and ground truths")
        .output("html", ArtifactType::REPORT, "the report page")
        .determinism(Determinism::Volatile);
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
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let dir = Path::new(ctx.str_param("dir")?);
        std::fs::create_dir_all(dir).map_err(|e| NodeError::failed(format!("creating {}: {e}", dir.display())))?;
        let size = ctx.i64_param("size")? as u32;
        let n_views = (ctx.i64_param("views")? as usize).min(scene.len());
        let cams = scene.cameras();
        let poses: Vec<usize> = (0..n_views).map(|i| i * scene.len() / n_views.max(1)).collect();
        let canonical = scene.header.canonical_view();
        let b64 = |bytes: &[u8]| base64::engine::general_purpose::STANDARD.encode(bytes);
        let mut files = Vec::new();
        let mut save = |name: String, img: &RgbImage| -> Result<String, NodeError> {
            let bytes = png(img)?;
            let path = dir.join(&name);
            std::fs::write(&path, &bytes).map_err(|e| NodeError::failed(format!("writing {}: {e}", path.display())))?;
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
            let img = image::DynamicImage::ImageRgba8(scene.image(i)?).to_rgb8();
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
            let (by_value, lo, hi) = crate::colour::by_value(&f.centres());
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
        crate::write_atomic(&path, h.as_bytes())?;
        ctx.note(format!("wrote {} and {} PNG renders", path.display(), files.len()));
        Ok(Outputs::from([("html".to_string(), h.into_bytes())]))
    }
}

/// Renders are deterministic functions of their inputs; the test checks a splat lands where the
/// camera projects the point and that nearer points win.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Intrinsics;
    use glam::DMat4;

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

/// The batch summary page: the metrics table and predicted against true values on log axes.
/// What must be escaped in one segment of a relative URL (an object's name in a link).
const URL_SEGMENT: &percent_encoding::AsciiSet = &percent_encoding::CONTROLS
    .add(b' ')
    .add(b'"')
    .add(b'#')
    .add(b'%')
    .add(b'<')
    .add(b'>')
    .add(b'?')
    .add(b'`')
    .add(b'{')
    .add(b'}')
    .add(b'/')
    .add(b'\\');

/// `link` is a relative address pattern for each object's own page (`{object}/report.html`), or
/// empty for none.
pub fn summary_html(m: &crate::evaluate::Metrics, link: &str) -> String {
    let num = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$}") } else { "-".to_string() };
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=utf-8><title>n2p: {p} over {n} objects</title><style>body{{font:14px system-ui,sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}td:first-child{{text-align:left}}</style></head><body><h1>{p}: {n} objects</h1>",
        p = esc(&m.property),
        n = m.count
    );
    let _ = write!(
        h,
        "<table><tr><th>metric</th><th>value</th></tr><tr><td>ADE</td><td>{} {}</td></tr><tr><td>ALDE</td><td>{}</td></tr><tr><td>APE</td><td>{}</td></tr><tr><td>MnRE</td><td>{}</td></tr></table>",
        num(m.ade, 4),
        esc(&m.unit),
        num(m.alde, 4),
        num(m.ape, 4),
        num(m.mnre, 4)
    );
    let object_cell = |o: Option<&str>| match (o, link.is_empty()) {
        (Some(name), false) => {
            let segment = percent_encoding::utf8_percent_encode(name, URL_SEGMENT).to_string();
            format!("<a href=\"{}\">{}</a>", esc(&link.replace("{object}", &segment)), esc(name))
        }
        (o, _) => esc(o.unwrap_or("-")),
    };
    h.push_str(&scatter_svg(m));
    h.push_str("<h2>Objects</h2><table><tr><th>object</th><th>truth</th><th>predicted</th><th>low</th><th>high</th><th>ADE</th><th>ALDE</th><th>APE</th><th>MnRE</th></tr>");
    for o in &m.objects {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td></tr>",
            object_cell(o.object.as_deref()),
            o.truth,
            o.predicted,
            o.low,
            o.high,
            o.ade,
            o.alde,
            o.ape,
            o.mnre
        );
    }
    h.push_str("</table>");
    if !m.skipped.is_empty() {
        h.push_str("<h2>Not evaluated</h2><table><tr><th>object</th><th>why</th></tr>");
        for o in &m.skipped {
            let _ =
                write!(h, "<tr><td>{}</td><td style=\"text-align:left\">{}</td></tr>", object_cell(o.object.as_deref()), esc(&o.reason));
        }
        h.push_str("</table>");
    }
    h.push_str("</body></html>");
    h
}

/// Predicted against true on log-log axes, with the y = x line and each prediction's range.
pub fn scatter_svg(m: &crate::evaluate::Metrics) -> String {
    let (w, hgt, pad) = (420.0, 420.0, 50.0);
    let vals: Vec<f64> =
        m.objects.iter().flat_map(|o| [o.truth, o.predicted, o.low.max(1e-9), o.high.max(1e-9)]).filter(|v| *v > 0.0).collect();
    let (mut lo, mut hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if !(lo.is_finite() && hi.is_finite()) {
        return String::new();
    }
    lo = 10f64.powf(lo.log10().floor());
    hi = 10f64.powf(hi.log10().ceil().max(lo.log10() + 1.0));
    let x = |v: f64| pad + (v.max(lo).log10() - lo.log10()) / (hi.log10() - lo.log10()) * (w - 2.0 * pad);
    let y = |v: f64| hgt - pad - (v.max(lo).log10() - lo.log10()) / (hi.log10() - lo.log10()) * (hgt - 2.0 * pad);
    let mut s = format!(
        "<h2>Predicted against true ({}, log axes)</h2><svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{hgt}\" style=\"border:1px solid #ccc\">",
        esc(&m.unit)
    );
    let _ = write!(s, "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#999\" stroke-dasharray=\"4\"/>", x(lo), y(lo), x(hi), y(hi));
    let mut d = lo;
    while d <= hi * 1.0001 {
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"middle\">{d}</text><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"end\">{d}</text>",
            x(d),
            hgt - pad + 14.0,
            pad - 4.0,
            y(d) + 3.0
        );
        d *= 10.0;
    }
    let _ = write!(
        s,
        "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">true</text><text x=\"14\" y=\"{}\" font-size=\"12\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">predicted</text>",
        w / 2.0,
        hgt - 10.0,
        hgt / 2.0,
        hgt / 2.0
    );
    for o in &m.objects {
        let _ = write!(
            s,
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#1f77b4\" stroke-opacity=\"0.4\"/><circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"#1f77b4\"><title>{}: {:.4} vs {:.4}</title></circle>",
            x(o.truth),
            y(o.low.max(lo)),
            x(o.truth),
            y(o.high.max(lo)),
            x(o.truth),
            y(o.predicted),
            esc(o.object.as_deref().unwrap_or("-")),
            o.predicted,
            o.truth
        );
    }
    s.push_str("</svg>");
    s
}

pub struct Summary {
    schema: NodeSchema,
}

impl Summary {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "summary_report",
            2,
            "Writes a batch's summary page (HTML): the metrics table, every object's row, and predicted against true values on log axes.",
        )
        .param("dir", ParamType::Path, None, "the directory to write (created)")
        .param(
            "links",
            ParamType::Str,
            Some(Value::Str(String::new())),
            "each object's own page relative to the summary, `{object}` standing for its name (`{object}/report.html`); empty: no links",
        )
        .input("metrics", ArtifactType::METRICS, "an `evaluate` node's metrics")
        .output("html", ArtifactType::REPORT, "the summary page")
        .determinism(Determinism::Volatile);
        Self { schema }
    }
}

impl Default for Summary {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Summary {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let a = ctx.input("metrics")?;
        let m: crate::evaluate::Metrics =
            serde_json::from_slice(&a.bytes).map_err(|e| NodeError::failed(format!("metrics {}: {e}", a.digest.short())))?;
        let dir = Path::new(ctx.str_param("dir")?);
        std::fs::create_dir_all(dir).map_err(|e| NodeError::failed(format!("creating {}: {e}", dir.display())))?;
        let h = summary_html(&m, ctx.str_param("links")?);
        let path = dir.join("summary.html");
        crate::write_atomic(&path, h.as_bytes())?;
        ctx.note(format!("wrote {}", path.display()));
        Ok(Outputs::from([("html".to_string(), h.into_bytes())]))
    }
}

#[cfg(test)]
mod summary_tests {
    use super::*;
    use crate::artifacts::ScalarRange;

    #[test]
    fn the_summary_plots_every_object_on_log_axes() {
        let r = |o: &str, lo: f64, hi: f64| ScalarRange {
            format: 1,
            property: "mass".into(),
            unit: "kg".into(),
            low: lo,
            high: hi,
            object: Some(o.into()),
            method: None,
            absent: None,
        };
        let pairs = vec![(r("a", 0.5, 1.5), r("a", 2.0, 2.0)), (r("b", 20.0, 40.0), r("b", 25.0, 25.0))];
        let m = crate::evaluate::metrics(&pairs, 0.01, 100.0).expect("metrics");
        let h = summary_html(&m, "");
        assert_eq!(h.matches("<circle").count(), 2);
        assert!(h.contains(">0.1<") && h.contains(">100<"), "decades from 0.1 to 100 label the axes");
        assert!(h.contains("<td>a</td>") && h.contains("<td>b</td>"));
        // Links to each object's page, and the objects without ground truth listed.
        let absent = ScalarRange::absent("mass", "kg", Some("c d#1".into()), "scene `c d#1` has no ground-truth mass".into());
        let with_c = [pairs, vec![(r("c d#1", 1.0, 2.0), absent)]].concat();
        let m = crate::evaluate::metrics(&with_c, 0.01, 100.0).expect("metrics");
        let h = summary_html(&m, "{object}/report.html");
        assert!(h.contains("<a href=\"a/report.html\">a</a>"), "{h}");
        // A name that is not URL-safe is encoded in the link, and written as-is in the text.
        assert!(h.contains("<a href=\"c%20d%231/report.html\">c d#1</a>"), "{h}");
        assert!(h.contains("Not evaluated") && h.contains("has no ground-truth mass"));
        assert_eq!(h.matches("<circle").count(), 2, "an object without a true value is not plotted");
    }
}
