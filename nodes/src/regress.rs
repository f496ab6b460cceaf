//! `regress` and `integrate`: per-point properties by zero-shot kernel regression over the
//! material dictionary (REFERENCE section 1), and mass by integrating density times thickness
//! over the surface, bounded by the carved volume.

use glam::DVec3;

use n2p_engine::registry::{NodeContext, Outputs};
use n2p_engine::{ArtifactType, NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{DepthMaps, Features, PropertyField, ScalarRange, Space, point_cloud_from_artifact};
use crate::geometry::{CarveView, DepthConvention, Grid, Knn, carve};
use crate::materials::MaterialDict;
use crate::scene::Scene;

/// `softmax(cos(z, text_k) / T)`; `z` and the text rows are L2-normalised.
pub fn material_probabilities(z: &[f32], texts: &Features, temperature: f32, out: &mut Vec<f32>) {
    out.clear();
    let t = temperature.max(1e-6);
    for k in 0..texts.count() {
        out.push(z.iter().zip(texts.row(k)).map(|(a, b)| a * b).sum::<f32>() / t);
    }
    let m = out.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for v in out.iter_mut() {
        *v = (*v - m).exp();
        sum += *v;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
}

/// Kernel regression at `query` points: each takes the probabilities of its nearest source point.
pub fn regress(
    source: &Features,
    texts: &Features,
    dict: &MaterialDict,
    query: &[[f32; 3]],
    temperature: f32,
) -> Result<PropertyField, String> {
    let names = texts.names.clone().ok_or("the text features carry no names")?;
    let dict_names = dict.names();
    if names.len() != dict_names.len() || names.iter().zip(&dict_names).any(|(a, b)| !a.eq_ignore_ascii_case(b)) {
        return Err(format!("the text features are of [{}] but the dictionary holds [{}]", names.join(", "), dict_names.join(", ")));
    }
    if source.model != texts.model || source.dim != texts.dim {
        return Err(format!(
            "point features come from `{}` ({}-d) but text features from `{}` ({}-d)",
            source.model, source.dim, texts.model, texts.dim
        ));
    }
    let (positions, space) = source.positions.as_ref().ok_or("the point features carry no positions")?;
    if positions.is_empty() {
        return Err("there are no source points".into());
    }
    let knn = Knn::new(positions);
    let k = names.len();
    let mut src_p = Vec::with_capacity(source.count() * k);
    let mut row = Vec::new();
    for i in 0..source.count() {
        material_probabilities(source.row(i), texts, temperature, &mut row);
        src_p.extend_from_slice(&row);
    }
    let mut field = PropertyField {
        property: dict.property.clone(),
        unit: dict.unit.clone(),
        materials: dict.entries.clone(),
        positions: query.to_vec(),
        space: *space,
        probabilities: Vec::with_capacity(query.len() * k),
        low: Vec::with_capacity(query.len()),
        high: Vec::with_capacity(query.len()),
        method: format!("clip kernel regression (T = {temperature}, {})", source.model),
    };
    for q in query {
        let (nearest, _) = knn.nearest_one(q).ok_or("no source points")?;
        let p = &src_p[nearest * k..(nearest + 1) * k];
        field.probabilities.extend_from_slice(p);
        field.low.push(p.iter().zip(&dict.entries).map(|(p, e)| p * e.low as f32).sum());
        field.high.push(p.iter().zip(&dict.entries).map(|(p, e)| p * e.high as f32).sum());
    }
    Ok(field)
}

/// The temperature standing in for T -> 0: softmax of cosines (at most 2 apart) is then one-hot
/// to within f32 precision.
pub const RETRIEVAL_T: f32 = 1e-4;

/// The `uniform` ablation: one global feature's material probabilities for every query point.
pub fn regress_uniform(
    global: &Features,
    texts: &Features,
    dict: &MaterialDict,
    query: &[[f32; 3]],
    temperature: f32,
) -> Result<PropertyField, String> {
    if global.count() != 1 {
        return Err(format!("the global feature has {} rows; one was expected", global.count()));
    }
    let one = Features { positions: Some((vec![[0.0; 3]], Space::World)), ..global.clone() };
    let mut f = regress(&one, texts, dict, &[[0.0; 3]], temperature)?;
    let n = query.len();
    f.probabilities = f.probabilities.repeat(n);
    f.low = f.low.repeat(n);
    f.high = f.high.repeat(n);
    f.positions = query.to_vec();
    f.method = format!("clip uniform: the canonical view's global feature for every point (T = {temperature}, {})", global.model);
    Ok(f)
}

/// Per point, the index of its most probable material (for material-segmentation pictures).
pub fn material_index(field: &PropertyField) -> Vec<usize> {
    (0..field.positions.len())
        .map(|i| field.probs(i).iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (k, &p)| if p > b.1 { (k, p) } else { b }).0)
        .collect()
}

pub struct Regress {
    schema: NodeSchema,
}

impl Regress {
    pub fn new() -> Self {
        let schema = NodeSchema::new("regress", 1, "Per-point property ranges: softmax over the cosine similarity of each point's CLIP feature to each material name's text feature, at temperature T, weighting the dictionary's ranges; query points take their nearest source point's weights.")
            .param("temperature", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0)), "T; 0 takes the property's (density 0.1, friction and hardness 0.01)")
            .param("mode", ParamType::Choice { options: vec!["kernel".into(), "retrieval".into(), "uniform".into()] }, Some(Value::Str("kernel".into())), "kernel: the method; retrieval: argmax material per point (T -> 0); uniform: the canonical view's global feature for every point (the paper's ablations)")
            .input("features", ArtifactType::FEATURES, "point features (source points)")
            .input("text", ArtifactType::FEATURES, "text features of the dictionary's material names, in its order")
            .input("materials", ArtifactType::MATERIAL_DICT, "the material dictionary")
            .optional_input("points", ArtifactType::POINT_CLOUD, "query points (default: the source points)")
            .optional_input("global", ArtifactType::FEATURES, "one global image feature, for mode `uniform`")
            .output("field", ArtifactType::PROPERTY_FIELD, "per point: material probabilities and the property's range");
        Self { schema }
    }
}

impl Default for Regress {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Regress {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let source = Features::from_artifact(ctx.input("features")?)?;
        let texts = Features::from_artifact(ctx.input("text")?)?;
        let dict = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let query = match ctx.inputs_of("points").first() {
            Some(a) => {
                let (cloud, space) = point_cloud_from_artifact(a)?;
                if Some(space) != source.positions.as_ref().map(|p| p.1) {
                    return Err(NodeError::failed("query points and source points are in different spaces"));
                }
                cloud.positions
            }
            None => source.positions.as_ref().map(|p| p.0.clone()).unwrap_or_default(),
        };
        let t = ctx.f64_param("temperature")?;
        let t = if t > 0.0 { t } else { dict.temperature } as f32;
        let field = match ctx.str_param("mode")? {
            "kernel" => regress(&source, &texts, &dict, &query, t),
            // T -> 0: each point takes its most similar material outright.
            "retrieval" => regress(&source, &texts, &dict, &query, RETRIEVAL_T).map(|mut f| {
                f.method = format!("clip retrieval: the most similar material per point ({})", source.model);
                f
            }),
            _ => {
                let global = Features::from_artifact(ctx.input("global").map_err(|_| {
                    NodeError::failed_with_help("mode `uniform` needs the `global` input", "wire fuse_clip's `global` output to it")
                })?)?;
                regress_uniform(&global, &texts, &dict, &query, t)
            }
        }
        .map_err(NodeError::failed)?;
        Ok(Outputs::from([("field".to_string(), field.to_bytes()?)]))
    }
}

/// Mass of the surface cuboids: per point `sum_k p_k rho_k t_k d^2` (low and high separately),
/// and their volume `sum_k p_k t_k d^2`; `rho` are the field's material ranges.
pub fn cuboid_mass(field: &PropertyField, thickness: &[(f64, f64)], d: f64) -> ((f64, f64), (f64, f64)) {
    let rho: Vec<(f64, f64)> = field.materials.iter().map(|e| (e.low, e.high)).collect();
    let (mut m, mut v) = ((0.0, 0.0), (0.0, 0.0));
    let area = d * d;
    for i in 0..field.positions.len() {
        for (k, &p) in field.probs(i).iter().enumerate() {
            let p = p as f64;
            m.0 += p * rho[k].0 * thickness[k].0 * area;
            m.1 += p * rho[k].1 * thickness[k].1 * area;
            v.0 += p * thickness[k].0 * area;
            v.1 += p * thickness[k].1 * area;
        }
    }
    (m, v)
}

pub struct Integrate {
    schema: NodeSchema,
}

impl Integrate {
    pub fn new() -> Self {
        let schema = NodeSchema::new("integrate", 1, "Mass [low, high] in kg: density times thickness over d x d cuboids at the dense surface points, scaled down to the carved volume where the cuboids exceed it, times c.")
            .param("voxel_ns", ParamType::Float { min: Some(1e-6), max: None }, Some(Value::Float(0.005)), "the dense points' voxel size in field units (cuboid side d = voxel / scale)")
            .param("carve_cell_ns", ParamType::Float { min: Some(1e-5), max: None }, Some(Value::Float(1.0 / 512.0)), "carving grid cell, field units (0 disables carving)")
            .param("carve_tolerance_ns", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.05)), "a cell survives unless it is in front of the observed depth by more than this")
            .param("c", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.6)), "the final scale factor (the paper's c)")
            .input("density", ArtifactType::PROPERTY_FIELD, "density at the dense surface points")
            .input("thickness", ArtifactType::MATERIAL_DICT, "thickness of the same materials")
            .input("scene", ArtifactType::SCENE, "masks and cameras for carving")
            .input("depths", ArtifactType::DEPTH_MAPS, "per-view depth for carving")
            .output("mass", ArtifactType::SCALAR_RANGE, "the predicted mass range");
        Self { schema }
    }
}

impl Default for Integrate {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Integrate {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let field = PropertyField::from_artifact(ctx.input("density")?)?;
        let thick = MaterialDict::from_artifact(ctx.input("thickness")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let depths = DepthMaps::from_artifact(ctx.input("depths")?)?;
        if field.space != Space::World {
            return Err(NodeError::failed("the density field must be in world space"));
        }
        if field.property != "density" {
            return Err(NodeError::failed(format!("`density` is a field of `{}`", field.property)));
        }
        // Thickness per material, in the field's order (densities travel in the field).
        let mut t = Vec::with_capacity(field.materials.len());
        for m in &field.materials {
            let e = thick.entries.iter().find(|e| e.name.eq_ignore_ascii_case(&m.name)).ok_or_else(|| {
                NodeError::failed_with_help(
                    format!("the thickness dictionary has no `{}`", m.name),
                    "wire the thickness proposed for the same materials",
                )
            })?;
            t.push((e.low, e.high));
        }
        let d = scene.header.transform.length_to_world(ctx.f64_param("voxel_ns")?);
        let ((mut lo, mut hi), (vlo, vhi)) = cuboid_mass(&field, &t, d);
        let cell_ns = ctx.f64_param("carve_cell_ns")?;
        if cell_ns > 0.0 && !field.positions.is_empty() {
            let tr = scene.header.transform;
            let (mut a, mut b) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for p in &field.positions {
                let v = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                a = a.min(v);
                b = b.max(v);
            }
            let grid = Grid::covering(a, b, tr.length_to_world(cell_ns));
            let masks: Vec<image::GrayImage> = (0..scene.len()).map(|i| scene.mask(i)).collect::<Result<_, _>>()?;
            let cams = scene.cameras();
            if depths.distance.len() != cams.len() {
                return Err(NodeError::failed(format!("{} depth maps for {} views", depths.distance.len(), cams.len())));
            }
            let views: Vec<CarveView<'_>> = cams
                .iter()
                .zip(&masks)
                .zip(&depths.distance)
                .map(|((c, m), dd)| CarveView { camera: c, mask: m, depth: Some((dd.as_slice(), DepthConvention::Distance)) })
                .collect();
            ctx.check_cancelled()?;
            let carved = carve(grid, &views, tr.length_to_world(ctx.f64_param("carve_tolerance_ns")?)).volume();
            if vlo > carved && vlo > 0.0 {
                lo *= carved / vlo;
            }
            if vhi > carved && vhi > 0.0 {
                hi *= carved / vhi;
            }
            ctx.note(format!("carved volume {carved:.3e} m^3; cuboid volume {vlo:.3e}..{vhi:.3e} m^3"));
        }
        let c = ctx.f64_param("c")?;
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: "mass".into(),
            unit: "kg".into(),
            low: lo * c,
            high: hi * c,
            object: Some(scene.header.name.clone()),
            method: Some(field.method.clone()),
            absent: None,
        };
        Ok(Outputs::from([("mass".to_string(), out.to_bytes())]))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::atomic::AtomicBool;

    use n2p_engine::registry::{Artifact, ProgressSink};
    use n2p_engine::{Digest, NodeContext};

    use super::*;
    use crate::materials::Entry;

    struct Quiet;
    impl ProgressSink for Quiet {
        fn progress(&self, _: &str, _: u64, _: u64, _: &str) {}
    }

    fn dict(property: &str, entries: &[(&str, f64, f64)]) -> MaterialDict {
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
        }
    }

    fn unit(v: [f32; 4]) -> [f32; 4] {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.map(|x| x / n)
    }

    fn texts() -> Features {
        let rows = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
        Features {
            model: "m".into(),
            dim: 4,
            vectors: rows.iter().flatten().copied().collect(),
            positions: None,
            names: Some(vec!["oak".into(), "steel".into(), "glass".into()]),
        }
    }

    #[test]
    fn kernel_regression_weights_materials_by_similarity() {
        let t = texts();
        let mut p = Vec::new();
        material_probabilities(&[1.0, 0.0, 0.0, 0.0], &t, 0.1, &mut p);
        let want = 10f32.exp() / (10f32.exp() + 2.0);
        assert!((p[0] - want).abs() < 1e-6 && (p[1] - p[2]).abs() < 1e-9);
        // Retrieval as T -> 0; uniform as T grows.
        material_probabilities(&unit([0.6, 0.5, 0.0, 0.1]), &t, 1e-4, &mut p);
        assert!(p[0] > 0.999);
        material_probabilities(&unit([0.6, 0.5, 0.0, 0.1]), &t, 1e4, &mut p);
        assert!((p[0] - 1.0 / 3.0).abs() < 1e-3);

        // Oak points on the left, steel points on the right; query points take their neighbour's.
        let mut positions = Vec::new();
        let mut vectors = Vec::new();
        for i in 0..10 {
            positions.push([-1.0 - i as f32 * 0.1, 0.0, 0.0]);
            vectors.extend(unit([1.0, 0.005 * i as f32, 0.02, 0.0]));
            positions.push([1.0 + i as f32 * 0.1, 0.0, 0.0]);
            vectors.extend(unit([0.03, 1.0, 0.0, 0.05]));
        }
        let source = Features { model: "m".into(), dim: 4, vectors, positions: Some((positions, Space::World)), names: None };
        let d = dict("density", &[("oak", 600.0, 900.0), ("steel", 7800.0, 7900.0), ("glass", 2400.0, 2800.0)]);
        let f = regress(&source, &t, &d, &[[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]], 0.1).expect("regresses");
        assert!((f.low[0] - 600.0).abs() < 600.0 * 0.02 && (f.high[0] - 900.0).abs() < 900.0 * 0.02, "{:?}", (f.low[0], f.high[0]));
        assert!((f.low[1] - 7800.0).abs() < 7800.0 * 0.02);
        assert_eq!(material_index(&f), vec![0, 1]);
        // Retrieval takes the endpoints of the winning material exactly.
        let r = regress(&source, &t, &d, &[[-5.0, 0.0, 0.0]], RETRIEVAL_T).expect("regresses");
        assert_eq!((r.low[0], r.high[0]), (600.0, 900.0));
        // Uniform: every point gets the global feature's mixture.
        let global = Features { model: "m".into(), dim: 4, vectors: unit([0.0, 0.0, 1.0, 0.0]).to_vec(), positions: None, names: None };
        let u = regress_uniform(&global, &t, &d, &[[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]], 0.1).expect("regresses");
        assert_eq!(material_index(&u), vec![2, 2]);
        assert_eq!(u.low[0], u.low[1]);
        let wrong = dict("density", &[("oak", 1.0, 2.0), ("glass", 1.0, 2.0), ("steel", 1.0, 2.0)]);
        assert!(regress(&source, &t, &wrong, &[[0.0; 3]], 0.1).unwrap_err().contains("dictionary holds"));
    }

    /// The plastic box: a closed 0.4 x 0.3 x 0.2 m shell with 3 mm walls of polypropylene.
    fn box_inputs() -> (Scene, Artifact, Artifact, f64) {
        let dir = tempfile::tempdir().expect("tmp");
        crate::scene::tests::small_scene("plastic_box.ron", dir.path(), 16, 64);
        let scene = crate::scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
        let bytes = scene.to_bytes().expect("bytes");
        let scene_art = Artifact { ty: ArtifactType::SCENE, digest: Digest::of(&bytes), bytes: bytes.into() };
        let dp = crate::DepthPoints::new();
        let params: BTreeMap<String, Value> =
            dp.schema().params.iter().map(|p| (p.name.clone(), p.default.clone().expect("default"))).collect();
        let inputs = BTreeMap::from([("scene".to_string(), vec![scene_art.clone()])]);
        let cancel = AtomicBool::new(false);
        let out = dp.run(&NodeContext::new("d", &params, &inputs, &cancel, &Quiet)).expect("depth points");
        let depths = Artifact { ty: ArtifactType::DEPTH_MAPS, digest: Digest::of(&out["depths"]), bytes: out["depths"].clone().into() };
        let d = scene.header.transform.length_to_world(0.005);
        (scene, scene_art, depths, d)
    }

    /// Points tiling the box's surface at spacing `d`, one cuboid each.
    fn box_surface(d: f64) -> Vec<[f32; 3]> {
        let (sx, sy, sz, cz) = (0.4, 0.3, 0.2, 0.1);
        let mut pts = Vec::new();
        let mut face = |n_u: f64, n_v: f64, f: &dyn Fn(f64, f64) -> [f64; 3]| {
            let (nu, nv) = ((n_u / d).round() as usize, (n_v / d).round() as usize);
            for i in 0..nu {
                for j in 0..nv {
                    let p = f((i as f64 + 0.5) / nu as f64, (j as f64 + 0.5) / nv as f64);
                    pts.push([p[0] as f32, p[1] as f32, p[2] as f32]);
                }
            }
        };
        for s in [-0.5, 0.5] {
            face(sx, sy, &|u, v| [(u - 0.5) * sx, (v - 0.5) * sy, cz + s * sz]);
            face(sx, sz, &|u, v| [(u - 0.5) * sx, s * sy, cz + (v - 0.5) * sz]);
            face(sy, sz, &|u, v| [s * sx, (u - 0.5) * sy, cz + (v - 0.5) * sz]);
        }
        pts
    }

    fn integrate_box(thickness_cm: f64) -> (f64, f64) {
        let (_scene, scene_art, depths, d) = box_inputs();
        let pts = box_surface(d);
        let n = pts.len();
        let field = PropertyField::single_material("density", "kg/m^3", "polypropylene", pts, vec![905.0; n]);
        let fb = field.to_bytes().expect("bytes");
        let t = dict("thickness", &[("polypropylene", thickness_cm / 100.0, thickness_cm / 100.0)]);
        let tb = t.to_bytes().expect("bytes");
        let node = Integrate::new();
        let mut params: BTreeMap<String, Value> =
            node.schema().params.iter().map(|p| (p.name.clone(), p.default.clone().expect("default"))).collect();
        params.insert("c".into(), Value::Float(1.0));
        params.insert("carve_cell_ns".into(), Value::Float(1.0 / 128.0));
        let inputs = BTreeMap::from([
            ("density".to_string(), vec![Artifact { ty: ArtifactType::PROPERTY_FIELD, digest: Digest::of(&fb), bytes: fb.into() }]),
            ("thickness".to_string(), vec![Artifact { ty: ArtifactType::MATERIAL_DICT, digest: Digest::of(&tb), bytes: tb.into() }]),
            ("scene".to_string(), vec![scene_art]),
            ("depths".to_string(), vec![depths]),
        ]);
        let cancel = AtomicBool::new(false);
        let out = node.run(&NodeContext::new("i", &params, &inputs, &cancel, &Quiet)).expect("integrates");
        let a = Artifact { ty: ArtifactType::SCALAR_RANGE, digest: Digest::of(&out["mass"]), bytes: out["mass"].clone().into() };
        let m = ScalarRange::from_artifact(&a, "mass").expect("mass");
        (m.low, m.high)
    }

    #[test]
    fn integrating_a_thin_shell_gives_area_times_thickness_times_density() {
        let (lo, hi) = integrate_box(0.3);
        let want = 0.52 * 0.003 * 905.0; // surface area 0.52 m^2
        assert!((lo - want).abs() < 0.03 * want && (hi - lo).abs() < 1e-9, "{lo} vs {want}");
        // The box's true mass (3 mm walls) is 1.3827 kg: the cuboids overcount the edges slightly.
        assert!((lo - 1.3827).abs() < 0.05 * 1.3827);
    }

    #[test]
    fn cuboids_larger_than_the_carved_volume_are_scaled_down_to_it() {
        let (lo, _) = integrate_box(50.0);
        let solid = 0.4 * 0.3 * 0.2 * 905.0; // the carved volume is about the box's
        assert!(lo < 0.52 * 0.5 * 905.0 * 0.5, "not clamped: {lo}");
        assert!((lo - solid).abs() < 0.15 * solid, "{lo} vs the solid box's {solid}");
    }
}
