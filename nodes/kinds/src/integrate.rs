//! `integrate`: mass from the density field, by one of two methods. `cuboids` is the paper's:
//! density times thickness over a d x d cuboid at every dense surface point, scaled down to the
//! carved volume where the cuboids exceed it. `volumetric` fuses the depth maps into a solid
//! voxel model and integrates density over the cells within each material's thickness of the
//! surface (docs/pipelines.md says why it is the default).

use crate::files::failed;
use glam::{DMat3, DVec3};

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::MaterialDict;
use crate::artifacts::{DepthMaps, Geometry, MassBody, MaterialVolume, PropertyField, ScalarRange, Space};
use crate::volumetric::{CellDepth, shell_mass, volumetric_mass};
use n2p_scene::Scene;
use n2p_scene::geometry::solid::inside_silhouettes;
use n2p_scene::geometry::{CarveView, DepthConvention, FusionOptions, Grid, Solid, carve};

/// Mass of the surface cuboids: per point `sum_k p_k rho_k t_k d^2` (low and high separately),
/// and their volume `sum_k p_k t_k d^2`; `rho` are the field's material ranges.
pub fn cuboid_mass(field: &PropertyField, thickness: &[(f64, f64)], d: f64) -> ((f64, f64), (f64, f64)) {
    cuboid_totals(field, &cuboid_volumes(field, thickness, d))
}

/// The cuboids' low and high mass and volume from their per-material volumes (each material's
/// low density with its low-thickness volume, high with high).
fn cuboid_totals(field: &PropertyField, volumes: &[[f64; 3]]) -> ((f64, f64), (f64, f64)) {
    let (mut m, mut v) = ((0.0, 0.0), (0.0, 0.0));
    for (e, vol) in field.materials.iter().zip(volumes) {
        m.0 += e.low * vol[0];
        m.1 += e.high * vol[2];
        v.0 += vol[0];
        v.1 += vol[2];
    }
    (m, v)
}

/// The paper's scale factor, used by `cuboids` when `c` is 0.
pub const CUBOIDS_C: f64 = 0.6;
/// A physical integral needs no fudge factor.
pub const VOLUMETRIC_C: f64 = 1.0;

/// The mass range's widening about its centre, chosen on the mass benchmark's train and val
/// splits from exact depth (the NeRF graphs set 1.5, chosen on the NeRF val split).
pub const RANGE_WIDEN: f64 = 1.35;

/// `[low, high]` widened about its centre by `w`, the low end never below `low / w` (a range
/// much wider than its centre would otherwise reach zero).
pub fn widen_range(low: f64, high: f64, w: f64) -> (f64, f64) {
    let centre = 0.5 * (low + high);
    ((centre - w * (centre - low)).max(low / w), centre + w * (high - centre))
}

/// The least half-width of the mass range, as a share of the point estimate, chosen with
/// [`RANGE_WIDEN`] on the mass benchmark's train and val splits.
pub const RANGE_MIN_HALF: f64 = 0.2;

/// `[low, high]` grown, about its centre, to at least `centre * (1 -+ share)`: a material with a
/// narrow range (granite, cast iron) says nothing of the reconstruction's own error, which a
/// range people act on must hold too.
pub fn floor_range(low: f64, high: f64, share: f64) -> (f64, f64) {
    let centre = 0.5 * (low + high);
    let half = (0.5 * (high - low)).max(share * centre);
    (centre - half, centre + half)
}

/// Grids beyond this many cells are coarsened (with a note) so memory stays bounded.
const MAX_CELLS: usize = 64 << 20;

kind_params! {
    pub struct Params {
        /// `volumetric`: over the fused solid, independent of how densely the surface was sampled; `shell`: the same solid's surface area times each material's thickness, capped by half the solid's depth below (a wall thinner than a cell keeps its thickness); `cuboids`: the paper's surface sum
        method: String = (ParamType::Choice { options: vec!["volumetric".into(), "shell".into(), "cuboids".into()] }, Some(Value::Str("volumetric".into()))),
        /// cuboids: the dense points' voxel size in field units (cuboid side d = voxel / scale)
        voxel_ns: f64 = (ParamType::Float { min: Some(1e-6), max: None }, Some(Value::Float(0.005))),
        /// cuboids: carving grid cell, field units (0 disables carving)
        carve_cell_ns: f64 = (ParamType::Float { min: Some(1e-5), max: None }, Some(Value::Float(1.0 / 512.0))),
        /// volumetric: the solid grid's cell, field units (the object spans about 1)
        grid_cell_ns: f64 = (ParamType::Float { min: Some(1e-4), max: None }, Some(Value::Float(1.0 / 256.0))),
        /// volumetric: the grid's margin around the surface points' bounds, in cells, its outermost layer outside. 1: the bounds fall on cell faces, and nothing behind the outermost surface the views see is kept (a tray's floor, whose underside no view sees, has no cell behind its top); 1.5: they fall on cell centres, so the outermost layer straddles that surface as any surface straddles a cell (the depth graphs; chosen on the benchmark's train and val splits, docs/pipelines.md)
        grid_margin_cells: f64 = (ParamType::Float { min: Some(1.0), max: Some(8.0) }, Some(Value::Float(1.0))),
        /// volumetric: where a cell's depth below the surface comes from. `fused`: the fused signed distance within 1.5 cells of the surface, the distance transform deeper (each view's distance runs along its ray, so an obliquely seen face's cells look deeper than they are, and a wall thinner than a cell loses a share that grows with the cell); `surface`: the Euclidean distance from the cell's centre to the surface mesh, so a wall keeps its thickness at any cell (a sheet much thinner than a cell, seen from both sides, comes out light). The NeRF graphs take `surface`, the depth graphs `fused` (chosen on the mass benchmark's train and val splits; docs/pipelines.md, "A cell's depth from the surface mesh")
        cell_depth: String = (ParamType::Choice { options: vec!["fused".into(), "surface".into()] }, Some(Value::Str("fused".into()))),
        /// volumetric: a view votes on a cell at most this far behind the surface it sees, field units (fixed, not in cells, so a finer grid averages as many views)
        truncation_ns: f64 = (ParamType::Float { min: Some(1e-5), max: None }, Some(Value::Float(3.0 / 256.0))),
        /// volumetric: the standard deviation of a Gaussian that smooths the fused signed distance before it decides the surface, field units (0: none; the NeRF graphs smooth out the field's depth noise)
        smoothing_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
        /// a cell survives unless it is in front of the observed depth by more than this
        carve_tolerance_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.05))),
        /// the final scale factor; 0: the method's own (0.6 for cuboids, the paper's c; 1 for volumetric)
        c: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
        /// widens the mass range about its centre by this factor (the centre, the point estimate, stays): the materials' ranges alone held the truth for 67% of the benchmark's train and val objects from exact depth; 1.35, with range_min_half 0.2, holds it for 83% (docs/pipelines.md, "The mass benchmark"; with the offline caption match's own temperature the depth graphs widen by 1.15 and the NeRF graphs by 1.4); 1: the materials' range alone
        range_widen: f64 = (ParamType::Float { min: Some(1.0), max: Some(10.0) }, Some(Value::Float(RANGE_WIDEN))),
        /// after widening, the mass range reaches at least this share of the point estimate either side (0.2: [0.8, 1.2] times it): a material with a narrow density range says nothing of the reconstruction's own error (docs/pipelines.md, "The mass benchmark"); 0: none
        range_min_half: f64 = (ParamType::Float { min: Some(0.0), max: Some(0.9) }, Some(Value::Float(RANGE_MIN_HALF))),
    }
}

pub struct Integrate {
    schema: NodeSchema,
}

impl Integrate {
    pub fn new() -> Self {
        let schema = NodeSchema::new("integrate", 12, "Mass [low, high] in kg, how it is distributed, and the geometry it measured (enclosed volume, surface area, material volume per material). `volumetric`: the depth maps fused into a solid voxel grid inside the carved hull (a mask found from depth carves grown by 2 pixels), density integrated over the cells within each material's thickness of the surface (each cell takes the nearest surface point's materials). `cuboids` (the paper's): density times thickness over d x d cuboids at the dense surface points, scaled down to the carved volume where they exceed it. Either is then multiplied by c.")
            .params::<Params>()
            .input("density", types::PROPERTY_FIELD, "density at the dense surface points")
            .input("thickness", types::MATERIAL_DICT, "thickness of the same materials")
            .input("scene", types::SCENE, "masks and cameras for carving")
            .input("depths", types::DEPTH_MAPS, "per-view depth for carving and fusion")
            .output("mass", types::SCALAR_RANGE, "the predicted mass range")
            .output("body", types::MASS_BODY, "the mass's centre and inertia, over the same cells or cuboids (for physics_export)")
            .output("geometry", types::GEOMETRY, "what the integral measured: the reconstructed solid's enclosed volume and surface area (volumetric: the fused solid and its surface mesh; cuboids: the carved volume and the cuboids' total face d^2 per point), and the material volume counted per material");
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
        let p: Params = ctx.typed()?;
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
        if field.positions.is_empty() {
            return Err(NodeError::failed_with_help(
                "the density field has no points",
                "check the dense points upstream (depth_extract or depth_points)",
            ));
        }
        if depths.distance.len() != scene.len() {
            return Err(NodeError::failed(format!("{} depth maps for {} views", depths.distance.len(), scene.len())));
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
        let method = p.method.as_str();
        let (lo, hi, body, mut geometry) = if method == "cuboids" {
            integrate_cuboids(ctx, &p, &field, &t, &scene, &depths)?
        } else {
            integrate_volumetric(ctx, &p, &field, &t, &scene, &depths)?
        };
        let c = match p.c {
            0.0 if method == "cuboids" => CUBOIDS_C,
            0.0 => VOLUMETRIC_C,
            c => c,
        };
        let (low, high) = widen_range(lo * c, hi * c, p.range_widen);
        let (low, high) = floor_range(low, high, p.range_min_half);
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: "mass".into(),
            unit: "kg".into(),
            low,
            high,
            object: Some(scene.header.name.clone()),
            method: Some(field.method.clone()),
            absent: None,
        };
        geometry.object = Some(scene.header.name.clone());
        // `c` scales the mass as if it scaled the material: the counted volume says so too.
        for m in &mut geometry.materials {
            m.low_m3 *= c;
            m.mid_m3 *= c;
            m.high_m3 *= c;
        }
        geometry.material_volume_m3 *= c;
        Ok(Outputs::from([
            ("mass".to_string(), out.to_bytes()),
            ("body".to_string(), body.to_bytes()),
            ("geometry".to_string(), geometry.to_bytes()),
        ]))
    }
}

/// The views with their masks and depth maps.
fn views_of<'a>(cams: &'a [n2p_scene::Camera], masks: &'a [image::GrayImage], depths: &'a DepthMaps) -> Vec<CarveView<'a>> {
    cams.iter()
        .zip(masks)
        .zip(&depths.distance)
        .map(|((c, m), dd)| CarveView { camera: c, mask: m, depth: Some((dd.as_slice(), DepthConvention::Distance)) })
        .collect()
}

/// The masks carving uses. A mask n2p found from depth (a capture without masks) is not quite a
/// silhouette: a pixel on the object's edge holds the depth of what lies behind the edge, so the
/// mask leaves it out. It carves grown by [`REGION_MASK_GROWTH`] pixels. (Before `integrate`
/// 12 such a mask carved only where the depth was empty, as the learned background showed; a
/// field whose floor is opaque, `nerf_train` 4, is seen at every pixel under the horizon, and
/// the floor under the object then stayed in the solid.)
fn masks_of(scene: &Scene, depths: &DepthMaps) -> Result<Vec<image::GrayImage>, NodeError> {
    (0..scene.len())
        .map(|i| {
            let m = scene.mask(i).map_err(failed)?;
            match (scene.header.views[i].mask, depths.distance.get(i)) {
                (n2p_scene::MaskSource::Region, Some(_)) => Ok(grown(&m, REGION_MASK_GROWTH)),
                _ => Ok(m),
            }
        })
        .collect()
}

/// How many pixels a mask found from depth grows by before it carves: the edge pixel it leaves
/// out, and one for the depth's own scatter at the edge.
const REGION_MASK_GROWTH: i64 = 2;

/// `mask` with every pixel within `by` pixels (a square) of a set one set.
fn grown(mask: &image::GrayImage, by: i64) -> image::GrayImage {
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    image::GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        let (x, y) = (x as i64, y as i64);
        let near = (-by..=by).any(|dy| {
            (-by..=by).any(|dx| {
                let (u, v) = (x + dx, y + dy);
                u >= 0 && v >= 0 && u < w && v < h && mask.get_pixel(u as u32, v as u32).0[0] > 0
            })
        });
        image::Luma([if near { 255 } else { 0 }])
    })
}

/// The world-space bounding box of points.
fn bounds_of(points: &[[f32; 3]]) -> (DVec3, DVec3) {
    let (mut a, mut b) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in points {
        let v = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        a = a.min(v);
        b = b.max(v);
    }
    (a, b)
}

/// What one method measured: its low and high mass, the mass body and the geometry.
type Integrated = (f64, f64, MassBody, Geometry);

/// The measured geometry, with per-material volumes `(low, mid, high)` in the field's order.
fn measured(field: &PropertyField, source: &str, enclosed: f64, area: f64, volumes: &[[f64; 3]]) -> Geometry {
    let materials: Vec<MaterialVolume> = field
        .materials
        .iter()
        .zip(volumes)
        .map(|(m, v)| MaterialVolume { material: m.name.clone(), low_m3: v[0], mid_m3: v[1], high_m3: v[2] })
        .collect();
    Geometry {
        format: Geometry::FORMAT,
        object: None,
        source: source.into(),
        enclosed_volume_m3: enclosed,
        surface_area_m2: area,
        material_volume_m3: materials.iter().map(|m| m.mid_m3).sum(),
        materials,
        shell_mass_kg: None,
        solid_mass_kg: None,
        absent: None,
    }
}

/// Per material, the cuboids' volume `sum_i p_ik t_k d^2` at the low, middle and high thickness.
fn cuboid_volumes(field: &PropertyField, t: &[(f64, f64)], d: f64) -> Vec<[f64; 3]> {
    let mut v = vec![[0.0; 3]; field.materials.len()];
    for i in 0..field.positions.len() {
        for (k, &p) in field.probs(i).iter().enumerate() {
            let w = p as f64 * d * d;
            v[k][0] += w * t[k].0;
            v[k][1] += w * 0.5 * (t[k].0 + t[k].1);
            v[k][2] += w * t[k].1;
        }
    }
    v
}

/// The paper's method, unchanged: cuboids at the points, clamped by the carved volume.
fn integrate_cuboids(
    ctx: &NodeContext<'_>,
    p: &Params,
    field: &PropertyField,
    t: &[(f64, f64)],
    scene: &Scene,
    depths: &DepthMaps,
) -> Result<Integrated, NodeError> {
    let d = scene.header.transform.length_to_world(p.voxel_ns);
    // One pass over the points; the mass and total volume follow from the per-material volumes.
    let mut volumes = cuboid_volumes(field, t, d);
    let ((mut lo, mut hi), (vlo, vhi)) = cuboid_totals(field, &volumes);
    // Without carving the cuboids' own volume stands for the enclosed one.
    let mut enclosed = 0.5 * (vlo + vhi);
    let cell_ns = p.carve_cell_ns;
    if cell_ns > 0.0 {
        let tr = scene.header.transform;
        let (a, b) = bounds_of(&field.positions);
        let grid = Grid::covering(a, b, tr.length_to_world(cell_ns));
        let masks = masks_of(scene, depths)?;
        let cams = scene.cameras();
        let views = views_of(&cams, &masks, depths);
        ctx.check_cancelled()?;
        let carved = carve(grid, &views, tr.length_to_world(p.carve_tolerance_ns)).volume();
        enclosed = carved;
        // The counted volumes follow the mass down to the carved bound.
        let (mut s_lo, mut s_hi) = (1.0, 1.0);
        if vlo > carved && vlo > 0.0 {
            s_lo = carved / vlo;
            lo *= s_lo;
        }
        if vhi > carved && vhi > 0.0 {
            s_hi = carved / vhi;
            hi *= s_hi;
        }
        for v in volumes.iter_mut() {
            v[0] *= s_lo;
            v[1] *= 0.5 * (s_lo + s_hi);
            v[2] *= s_hi;
        }
        ctx.note(format!("carved volume {carved:.3e} m^3; cuboid volume {vlo:.3e}..{vhi:.3e} m^3"));
    }
    let inertial = crate::physics_export::inertial(field, t, d, 0.5 * (lo + hi)).map_err(NodeError::failed)?;
    let body =
        MassBody { format: MassBody::FORMAT, method: "cuboids".into(), mass: inertial.mass, com: inertial.com, inertia: inertial.inertia };
    let area = field.positions.len() as f64 * d * d;
    Ok((lo, hi, body, measured(field, "cuboids", enclosed, area, &volumes)))
}

/// The fused solid, integrated within each material's thickness of the surface.
fn integrate_volumetric(
    ctx: &NodeContext<'_>,
    p: &Params,
    field: &PropertyField,
    t: &[(f64, f64)],
    scene: &Scene,
    depths: &DepthMaps,
) -> Result<Integrated, NodeError> {
    let tr = scene.header.transform;
    let masks = masks_of(scene, depths)?;
    let cams = scene.cameras();
    let views = views_of(&cams, &masks, depths);
    // The grid spans the surface points that every silhouette agrees with (floaters would
    // stretch it over unobserved space, which would then count as inside).
    let kept: Vec<[f32; 3]> =
        field.positions.iter().copied().filter(|p| inside_silhouettes(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64), &views)).collect();
    let dropped = field.positions.len() - kept.len();
    let (a, b) = if kept.len() * 2 >= field.positions.len() {
        bounds_of(&kept)
    } else {
        // Masks that disagree with most of the surface: keep every point, and say so.
        ctx.note(format!("{dropped} of {} surface points lie outside a silhouette: the grid spans them all", field.positions.len()));
        bounds_of(&field.positions)
    };
    let mut cell = tr.length_to_world(p.grid_cell_ns);
    let margin = p.grid_margin_cells;
    // At least one layer of outside cells around the points' bounds.
    let mut grid = Grid::covering(a - margin * cell, b + margin * cell, cell);
    if grid.len() > MAX_CELLS {
        cell *= (grid.len() as f64 / MAX_CELLS as f64).cbrt() * 1.01;
        grid = Grid::covering(a - margin * cell, b + margin * cell, cell);
        ctx.note(format!(
            "the points span {:.3?} m: the solid grid was coarsened to {cell:.3e} m cells to stay under {MAX_CELLS} cells",
            (b - a).to_array()
        ));
    }
    let options = FusionOptions {
        // Never under one cell: a band narrower than a cell would miss the cells it crosses.
        truncation: tr.length_to_world(p.truncation_ns).max(cell),
        carve_tolerance: tr.length_to_world(p.carve_tolerance_ns),
        smoothing: tr.length_to_world(p.smoothing_ns),
    };
    ctx.check_cancelled()?;
    let solid = Solid::fuse(grid, &views, options);
    ctx.check_cancelled()?;
    let method = if p.method == "shell" { "shell" } else { "volumetric" };
    let depth = if p.cell_depth == "surface" { CellDepth::Surface } else { CellDepth::Fused };
    let m = if method == "shell" { shell_mass(field, t, &solid) } else { volumetric_mass(field, t, &solid, depth) }.map_err(|e| {
        NodeError::failed_with_help(e, "the depth maps and masks carve nothing solid: check the scene's masks and the depth maps upstream")
    })?;
    let (enclosed, area) = (solid.volume(), solid.surface_area());
    ctx.note(format!(
        "solid volume {enclosed:.3e} m^3, surface {area:.3e} m^2 ({} cells of {cell:.2e} m, {dropped} floating points outside a silhouette left out of its bounds); counted within the thickness {:.3e}..{:.3e} m^3",
        solid.count(),
        m.volume.0,
        m.volume.1
    ));
    let rows = |i: DMat3| [i.row(0).to_array(), i.row(1).to_array(), i.row(2).to_array()];
    let body = MassBody {
        format: MassBody::FORMAT,
        method: method.into(),
        mass: m.moments.mass,
        com: m.moments.com.to_array(),
        inertia: rows(m.moments.inertia),
    };
    let geometry = measured(field, method, enclosed, area, &m.material_volumes);
    Ok((m.mass.0, m.mass.1, body, geometry))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifacts::SceneArtifact;
    use n2p_engine::Artifact;

    use crate::test_support::{artifact, dict, run};

    /// The plastic box: a closed 0.4 x 0.3 x 0.2 m shell with 3 mm walls of polypropylene.
    fn box_inputs() -> (Scene, Artifact, Artifact, f64) {
        let dir = tempfile::tempdir().expect("tmp");
        n2p_scene::testing::small_scene("plastic_box.ron", dir.path(), 16, 64).expect("synthetic scene");
        let scene = n2p_scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
        let bytes = scene.to_bytes().expect("bytes");
        let scene_art = artifact(types::SCENE, bytes);
        let out = run(&crate::depth_points::DepthPoints::new(), &[], vec![("scene", scene_art.clone())]).expect("depth points");
        let depths = artifact(types::DEPTH_MAPS, out["depths"].clone());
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
        let out = run(
            &Integrate::new(),
            &[
                ("method", Value::Str("cuboids".into())),
                ("c", Value::Float(1.0)),
                ("carve_cell_ns", Value::Float(1.0 / 128.0)),
                ("range_widen", Value::Float(1.0)),
                ("range_min_half", Value::Float(0.0)),
            ],
            vec![
                ("density", artifact(types::PROPERTY_FIELD, fb)),
                ("thickness", artifact(types::MATERIAL_DICT, tb)),
                ("scene", scene_art),
                ("depths", depths),
            ],
        )
        .expect("integrates");
        let m = ScalarRange::from_artifact(&artifact(types::SCALAR_RANGE, out["mass"].clone()), "mass").expect("mass");
        (m.low, m.high)
    }

    #[test]
    fn the_range_widens_about_its_centre() {
        let (lo, hi) = widen_range(2.0, 4.0, 1.5);
        assert!((lo - 1.5).abs() < 1e-12 && (hi - 4.5).abs() < 1e-12, "{lo} {hi}");
        // Where the widened low end would fall below low / w, it stops there.
        let (lo, _) = widen_range(1.0, 3.0, 1.5);
        assert!((lo - 1.0 / 1.5).abs() < 1e-12, "{lo}");
        assert_eq!(widen_range(1.0, 3.0, 1.0), (1.0, 3.0));
        // A range much wider than its centre keeps a positive low end.
        let (lo, hi) = widen_range(0.1, 10.0, 2.0);
        assert!((lo - 0.05).abs() < 1e-12 && (hi - 14.95).abs() < 1e-12, "{lo} {hi}");
    }

    #[test]
    fn a_narrow_range_grows_to_the_least_half_width_about_its_centre() {
        let (lo, hi) = floor_range(9.9, 10.1, 0.2);
        assert!((lo - 8.0).abs() < 1e-12 && (hi - 12.0).abs() < 1e-12, "{lo} {hi}");
        // A range already wider keeps its ends; 0 keeps every range.
        assert_eq!(floor_range(5.0, 15.0, 0.2), (5.0, 15.0));
        assert_eq!(floor_range(9.9, 10.1, 0.0), (9.9, 10.1));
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

    /// A mask found from depth carves grown by two pixels, square, clipped at the image's border:
    /// the regression test for photos whose opaque floor stayed in the solid (integrate 11
    /// carved such a view only where its depth was empty).
    #[test]
    fn a_found_mask_carves_grown_by_two_pixels() {
        let mut m = image::GrayImage::new(8, 6);
        m.put_pixel(1, 3, image::Luma([255]));
        let g = grown(&m, REGION_MASK_GROWTH);
        let set: Vec<(u32, u32)> = (0..6).flat_map(|y| (0..8).map(move |x| (x, y))).filter(|&(x, y)| g.get_pixel(x, y).0[0] > 0).collect();
        let expected: Vec<(u32, u32)> = (1..6).flat_map(|y| (0..4).map(move |x| (x, y))).collect();
        assert_eq!(set, expected);
        assert_eq!(grown(&image::GrayImage::new(4, 4), 2).pixels().filter(|p| p.0[0] > 0).count(), 0);
    }
}
