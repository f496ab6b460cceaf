//! Physics-ready export: total mass, centre of mass and inertia tensor, from `integrate`'s mass
//! body when it is wired (the same cells or cuboids as the mass), else from the dense density
//! field over d x d x t cuboids; either is scaled to the integrated mass, so the carving clamp
//! and c apply alike; written as a URDF link, an MJCF body and a USD prim
//! with UsdPhysics' MassAPI, each beside the PLY point cloud it describes.

use std::path::Path;

use glam::{DMat3, DVec3};

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, kind_params};
use n2p_engine::{NodeContext, Outputs};

use crate::artifacts::MaterialDict;
use crate::artifacts::{MassBody, PropertyField, ScalarRange, Space};
use n2p_scene::ply::{Column, PlyCloud};
use n2p_scene::{MaskSource, Scene};

/// Mass properties in world coordinates (SI units).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Inertial {
    pub mass: f64,
    pub com: [f64; 3],
    /// About the centre of mass, world axes; row-major.
    pub inertia: [[f64; 3]; 3],
    /// The axis-aligned extent of the points, for a collision box.
    pub box_min: [f64; 3],
    pub box_max: [f64; 3],
}

/// Per cuboid `m_i = sum_k p_k rho_k t_k d^2` (centres of the ranges), scaled so the masses sum
/// to `total`; each cuboid contributes its point-mass term and its own inertia as a `d x d x t`
/// block (`t` the expected thickness, along no particular axis: the isotropic mean is used).
pub fn inertial(field: &PropertyField, thickness: &[(f64, f64)], d: f64, total: f64) -> Result<Inertial, String> {
    let n = field.positions.len();
    if n == 0 {
        return Err("the field has no points".into());
    }
    let mut masses = Vec::with_capacity(n);
    let mut self_term = Vec::with_capacity(n);
    for i in 0..n {
        let (mut m, mut t) = (0.0, 0.0);
        for (k, &p) in field.probs(i).iter().enumerate() {
            let rho = 0.5 * (field.materials[k].low + field.materials[k].high);
            let tk = 0.5 * (thickness[k].0 + thickness[k].1);
            m += p as f64 * rho * tk * d * d;
            t += p as f64 * tk;
        }
        masses.push(m);
        // A block of sides (d, d, t): the mean of its three principal moments per unit mass.
        self_term.push(((d * d + t * t) * 2.0 + 2.0 * d * d) / 36.0);
    }
    let raw: f64 = masses.iter().sum();
    if raw <= 0.0 || !raw.is_finite() {
        return Err(format!("the cuboids' mass is {raw}"));
    }
    let scale = total / raw;
    let p = |i: usize| DVec3::new(field.positions[i][0] as f64, field.positions[i][1] as f64, field.positions[i][2] as f64);
    let com = (0..n).map(|i| p(i) * masses[i] * scale).fold(DVec3::ZERO, |a, b| a + b) / total;
    let mut inertia = DMat3::ZERO;
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for i in 0..n {
        let m = masses[i] * scale;
        let r = p(i) - com;
        inertia += (DMat3::IDENTITY * r.length_squared() - outer(r, r)) * m + DMat3::IDENTITY * (m * self_term[i]);
        lo = lo.min(p(i));
        hi = hi.max(p(i));
    }
    // The collision box spans the 1st to 99th percentiles, so stray points do not inflate it.
    let cloud = n2p_scene::geometry::PointCloud::new(field.positions.clone());
    if let Some((a, b)) = n2p_scene::geometry::pointcloud::percentile_bounds(&cloud, 1.0, 99.0)
        && n >= 100
    {
        lo = DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
        hi = DVec3::new(b[0] as f64, b[1] as f64, b[2] as f64);
    }
    let half = DVec3::splat(d / 2.0);
    Ok(Inertial {
        mass: total,
        com: com.to_array(),
        inertia: [inertia.row(0).to_array(), inertia.row(1).to_array(), inertia.row(2).to_array()],
        box_min: (lo - half).to_array(),
        box_max: (hi + half).to_array(),
    })
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

fn f(x: f64) -> String {
    format!("{x:.9e}")
}

/// A URDF robot with one link: `<inertial>` at the centre of mass and a collision box.
pub fn urdf(name: &str, i: &Inertial, points_file: &str) -> String {
    let [c0, c1, c2] = i.com;
    let t = &i.inertia;
    let size: Vec<String> = (0..3).map(|a| f(i.box_max[a] - i.box_min[a])).collect();
    let centre: Vec<String> = (0..3).map(|a| f(0.5 * (i.box_max[a] + i.box_min[a]))).collect();
    format!(
        r#"<?xml version="1.0"?>
<!-- n2p: mass properties estimated from photos; the points are in {points_file} -->
<robot name="{name}">
  <link name="{name}">
    <inertial>
      <origin xyz="{} {} {}" rpy="0 0 0"/>
      <mass value="{}"/>
      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/>
    </inertial>
    <collision>
      <origin xyz="{}" rpy="0 0 0"/>
      <geometry><box size="{}"/></geometry>
    </collision>
  </link>
</robot>
"#,
        f(c0),
        f(c1),
        f(c2),
        f(i.mass),
        f(t[0][0]),
        f(t[0][1]),
        f(t[0][2]),
        f(t[1][1]),
        f(t[1][2]),
        f(t[2][2]),
        centre.join(" "),
        size.join(" ")
    )
}

/// An MJCF model with one free body: `<inertial>` with the full inertia and a box geom.
pub fn mjcf(name: &str, i: &Inertial, points_file: &str) -> String {
    let t = &i.inertia;
    let half: Vec<String> = (0..3).map(|a| f(0.5 * (i.box_max[a] - i.box_min[a]))).collect();
    let centre: Vec<String> = (0..3).map(|a| f(0.5 * (i.box_max[a] + i.box_min[a]))).collect();
    format!(
        r#"<!-- n2p: mass properties estimated from photos; the points are in {points_file} -->
<mujoco model="{name}">
  <worldbody>
    <body name="{name}">
      <freejoint/>
      <inertial pos="{} {} {}" mass="{}" fullinertia="{} {} {} {} {} {}"/>
      <geom type="box" pos="{}" size="{}" mass="0"/>
    </body>
  </worldbody>
</mujoco>
"#,
        f(i.com[0]),
        f(i.com[1]),
        f(i.com[2]),
        f(i.mass),
        f(t[0][0]),
        f(t[1][1]),
        f(t[2][2]),
        f(t[0][1]),
        f(t[0][2]),
        f(t[1][2]),
        centre.join(" "),
        half.join(" ")
    )
}

/// A USD layer: the points as `UsdGeom.Points` on a rigid body with `UsdPhysics.MassAPI`
/// (principal moments and axes, as MassAPI stores them).
pub fn usda(name: &str, i: &Inertial, points: &[[f32; 3]]) -> String {
    let (moments, axes) = principal(&i.inertia);
    let q = glam::DQuat::from_mat3(&axes);
    let pts: Vec<String> = points.iter().map(|p| format!("({}, {}, {})", p[0], p[1], p[2])).collect();
    format!(
        r#"#usda 1.0
(
    doc = "n2p: mass properties estimated from photos"
    metersPerUnit = 1
    upAxis = "Z"
    kilogramsPerUnit = 1
)

def Xform "{name}" (
    prepend apiSchemas = ["PhysicsRigidBodyAPI", "PhysicsMassAPI"]
)
{{
    float physics:mass = {}
    point3f physics:centerOfMass = ({}, {}, {})
    float3 physics:diagonalInertia = ({}, {}, {})
    quatf physics:principalAxes = ({}, {}, {}, {})

    def Points "points"
    {{
        point3f[] points = [{}]
    }}
}}
"#,
        f(i.mass),
        f(i.com[0]),
        f(i.com[1]),
        f(i.com[2]),
        f(moments[0]),
        f(moments[1]),
        f(moments[2]),
        q.w,
        q.x,
        q.y,
        q.z,
        pts.join(", ")
    )
}

/// Eigen-decomposition of a symmetric 3x3 matrix by Jacobi rotations: moments and a rotation
/// whose columns are the principal axes.
pub fn principal(t: &[[f64; 3]; 3]) -> ([f64; 3], DMat3) {
    let mut a = *t;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let (mut p, mut q, mut best) = (0, 1, 0.0);
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            if a[i][j].abs() > best {
                (p, q, best) = (i, j, a[i][j].abs());
            }
        }
        if best < 1e-15 * (a[0][0].abs() + a[1][1].abs() + a[2][2].abs()).max(1e-300) {
            break;
        }
        let theta = 0.5 * (a[q][q] - a[p][p]) / a[p][q];
        let tt = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
        let tt = if theta == 0.0 { 1.0 } else { tt };
        let c = 1.0 / (tt * tt + 1.0).sqrt();
        let s = tt * c;
        for row in a.iter_mut() {
            let (akp, akq) = (row[p], row[q]);
            row[p] = c * akp - s * akq;
            row[q] = s * akp + c * akq;
        }
        let (row_p, row_q) = (a[p], a[q]);
        for k in 0..3 {
            a[p][k] = c * row_p[k] - s * row_q[k];
            a[q][k] = s * row_p[k] + c * row_q[k];
        }
        for row in v.iter_mut() {
            let (vp, vq) = (row[p], row[q]);
            row[p] = c * vp - s * vq;
            row[q] = s * vp + c * vq;
        }
    }
    let mut m = DMat3::from_cols(
        DVec3::new(v[0][0], v[1][0], v[2][0]),
        DVec3::new(v[0][1], v[1][1], v[2][1]),
        DVec3::new(v[0][2], v[1][2], v[2][2]),
    );
    if m.determinant() < 0.0 {
        m.z_axis = -m.z_axis;
    }
    ([a[0][0], a[1][1], a[2][2]], m)
}

kind_params! {
    pub struct Params {
        /// the directory to write (created; files are replaced atomically)
        dir: String = (ParamType::Path, None),
        /// the dense points' voxel size in field units (as `integrate`'s)
        voxel_ns: f64 = (ParamType::Float { min: Some(1e-6), max: None }, Some(n2p_engine::Value::Float(0.005))),
    }
}

pub struct PhysicsExport {
    schema: NodeSchema,
}

impl PhysicsExport {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "physics_export",
            3,
            "Writes the object for simulators into a directory: mass, centre of mass and inertia tensor (from `integrate`'s body when wired, else over cuboids at the points; scaled to the mass) as a URDF link, an MJCF body and a USD prim with UsdPhysics MassAPI, beside a PLY of the points with their density; the masks n2p found for a capture without masks go in masks/, one PNG per view with masks/index.json.",
        )
        .params::<Params>()
        .input("density", types::PROPERTY_FIELD, "density at the dense surface points (world space)")
        .input("thickness", types::MATERIAL_DICT, "thickness of the same materials")
        .input("mass", types::SCALAR_RANGE, "the integrated mass (its centre is the exported mass)")
        .input("scene", types::SCENE, "the scene (its name and scale); wire object_masks' scene to have the masks it found written too")
        .optional_input("body", types::MASS_BODY, "integrate's mass distribution: when wired, the centre of mass and inertia come from the integral's own cells (volumetric) or cuboids, else from cuboids at the points")
        .output("inertial", types::TEXT, "the mass properties as JSON")
        .determinism(Determinism::Sink);
        Self { schema }
    }
}

impl Default for PhysicsExport {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for PhysicsExport {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let field = PropertyField::from_artifact(ctx.input("density")?)?;
        let thick = MaterialDict::from_artifact(ctx.input("thickness")?)?;
        let mass = ScalarRange::from_artifact(ctx.input("mass")?, "mass")?;
        if let Some(why) = &mass.absent {
            return Err(NodeError::failed(format!("the mass to export has no value: {why}")));
        }
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        if field.space != Space::World || field.property != "density" {
            return Err(NodeError::failed("`density` must be a density field in world space"));
        }
        let t: Vec<(f64, f64)> = field
            .materials
            .iter()
            .map(|m| thick.entries.iter().find(|e| e.name.eq_ignore_ascii_case(&m.name)).map(|e| (e.low, e.high)))
            .collect::<Option<_>>()
            .ok_or_else(|| NodeError::failed("the thickness dictionary lacks a material of the density field"))?;
        let d = scene.header.transform.length_to_world(p.voxel_ns);
        let mut inert = inertial(&field, &t, d, mass.point()).map_err(NodeError::failed)?;
        if let Some(body) = ctx.inputs_of("body").first() {
            // The integral's own distribution, scaled to the exported mass (c and any clamp).
            let body = MassBody::from_artifact(body)?;
            if !body.mass.is_finite() || body.mass <= 0.0 {
                return Err(NodeError::failed(format!("the mass body has mass {}", body.mass)));
            }
            let scale = mass.point() / body.mass;
            inert.com = body.com;
            inert.inertia = body.inertia.map(|row| row.map(|v| v * scale));
        }
        let dir = Path::new(&p.dir);
        std::fs::create_dir_all(dir).map_err(|e| NodeError::caused_by(format!("creating {}", dir.display()), e))?;
        let name: String = scene.header.name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
        let points_file = format!("{name}.ply");
        let mean = field.centres();
        let ply = PlyCloud { positions: field.positions.clone(), columns: vec![("density".into(), Column::F32(mean))] }
            .to_binary()
            .map_err(|e| NodeError::failed(e.to_string()))?;
        ctx.write_file(&dir.join(&points_file), &ply)?;
        ctx.write_file(&dir.join(format!("{name}.urdf")), urdf(&name, &inert, &points_file).as_bytes())?;
        ctx.write_file(&dir.join(format!("{name}.xml")), mjcf(&name, &inert, &points_file).as_bytes())?;
        ctx.write_file(&dir.join(format!("{name}.usda")), usda(&name, &inert, &field.positions).as_bytes())?;
        ctx.note(format!("wrote {name}.urdf, {name}.xml (MJCF), {name}.usda and {points_file} to {}", dir.display()));
        if let Some(views) = write_found_masks(ctx, dir, &scene)? {
            ctx.note(format!("wrote the masks found for {views} views to {}", dir.join(MASKS_DIR).display()));
        }
        let json = serde_json::to_vec_pretty(&inert).map_err(|e| NodeError::failed(e.to_string()))?;
        Ok(Outputs::from([("inertial".to_string(), json)]))
    }
}

/// Where the masks n2p found (a capture without masks) are written, beside the object's files.
const MASKS_DIR: &str = "masks";

/// One view's entry in `masks/index.json`.
#[derive(Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct FoundMask {
    /// The view's image, as transforms.json names it.
    pub image: String,
    /// The mask's file, relative to the export directory.
    pub mask: String,
    /// Object pixels; 0 for a view dropped because it sees nothing of the object.
    pub object_pixels: u64,
}

/// Writes the masks `object_masks` found (views whose mask is [`MaskSource::Region`]) as
/// `masks/<image stem>.png` with `masks/index.json`, so a user sees what was taken for the
/// object and a benchmark can score it. Returns how many were written; `None` when the scene
/// has none (its own masks, or none asked for), and an index an earlier run left is removed so
/// no stale masks sit beside this run's object.
fn write_found_masks(ctx: &NodeContext<'_>, dir: &Path, scene: &Scene) -> Result<Option<usize>, NodeError> {
    let index_path = dir.join(MASKS_DIR).join("index.json");
    let found: Vec<usize> = (0..scene.header.views.len()).filter(|&i| scene.header.views[i].mask == MaskSource::Region).collect();
    if found.is_empty() {
        match std::fs::remove_file(&index_path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(NodeError::caused_by(format!("removing the stale {}", index_path.display()), e)),
        }
        return Ok(None);
    }
    let stem = |i: usize| {
        let name = &scene.header.views[i].name;
        Path::new(name).file_stem().map_or_else(|| format!("view_{i:05}"), |s| s.to_string_lossy().into_owned())
    };
    // Two views whose images share a stem (in different folders) are named by index instead.
    let stems: std::collections::BTreeSet<String> = found.iter().map(|&i| stem(i)).collect();
    let by_index = stems.len() < found.len();
    let mut index = Vec::with_capacity(found.len());
    for &i in &found {
        let view = &scene.header.views[i];
        let bytes = scene.masks[i]
            .as_ref()
            .ok_or_else(|| NodeError::failed(format!("the mask found for {} is missing from the scene", view.name)))?;
        let file = format!("{MASKS_DIR}/{}.png", if by_index { format!("view_{i:05}") } else { stem(i) });
        ctx.write_file(&dir.join(&file), bytes)?;
        index.push(FoundMask { image: view.name.clone(), mask: file, object_pixels: view.mask_area });
    }
    let json = serde_json::to_vec_pretty(&index).map_err(|e| NodeError::failed(e.to_string()))?;
    ctx.write_file(&index_path, &json)?;
    Ok(Some(found.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A solid uniform box, as d-cubes on a grid: the analytic inertia M (b^2 + c^2) / 12.
    #[test]
    fn a_uniform_box_gets_the_analytic_inertia() {
        let (a, b, c, d) = (0.4, 0.2, 0.1, 0.01);
        let centre = DVec3::new(1.0, -2.0, 0.5);
        let mut pts = Vec::new();
        let (na, nb, nc) = ((a / d) as usize, (b / d) as usize, (c / d) as usize);
        for i in 0..na {
            for j in 0..nb {
                for k in 0..nc {
                    let p =
                        centre + DVec3::new((i as f64 + 0.5) * d - a / 2.0, (j as f64 + 0.5) * d - b / 2.0, (k as f64 + 0.5) * d - c / 2.0);
                    pts.push(p.as_vec3().to_array());
                }
            }
        }
        let n = pts.len();
        let field = PropertyField::single_material("density", "kg/m^3", "oak", pts, vec![700.0; n]);
        let m = a * b * c * 700.0;
        // Thickness d: each point is a d-cube.
        let i = inertial(&field, &[(d, d)], d, m).expect("inertial");
        let want = [m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0];
        for k in 0..3 {
            assert!((i.inertia[k][k] - want[k]).abs() < 1e-6 * want[0], "I{k}{k} = {} vs {}", i.inertia[k][k], want[k]);
            assert!((i.com[k] - centre[k]).abs() < 1e-6);
        }
        assert!(i.inertia[0][1].abs() < 1e-9 && i.inertia[1][2].abs() < 1e-9);
        // Principal moments of a rotated copy are the same; MassAPI gets those.
        let (moments, axes) = principal(&i.inertia);
        let mut sorted = moments;
        sorted.sort_by(f64::total_cmp);
        let mut w = want;
        w.sort_by(f64::total_cmp);
        assert!(sorted.iter().zip(&w).all(|(x, y)| (x - y).abs() < 1e-6 * w[0]));
        assert!((axes.determinant() - 1.0).abs() < 1e-9);
        let u = urdf("box", &i, "box.ply");
        assert!(u.contains(&format!("<mass value=\"{}\"/>", f(m))) && u.contains(&format!("ixx=\"{}\"", f(i.inertia[0][0]))), "{u}");
        assert!(mjcf("box", &i, "box.ply").contains("fullinertia="));
        assert!(usda("box", &i, &field.positions[..2]).contains("PhysicsMassAPI"));
    }

    /// The masks object_masks found are written as the scene holds them, named by image, with
    /// an index; a later run of a scene with its own masks removes the stale index.
    #[test]
    fn found_masks_are_written_beside_the_object_and_a_stale_index_is_removed() {
        let data = tempfile::tempdir().expect("tmp");
        n2p_scene::testing::small_scene("mug.ron", data.path(), 3, 32).expect("synthetic scene");
        let masked = n2p_scene::nerfstudio::load(data.path(), &Default::default()).expect("loads");
        let mut found = masked.clone();
        for i in 0..3 {
            let png = crate::test_support::png_of(&masked.mask(i).expect("mask"));
            found.header.views[i].mask = MaskSource::Region;
            found.header.views[i].mask_area = if i == 1 { 0 } else { 7 + i as u64 };
            found.masks[i] = Some(png);
        }
        let out = tempfile::tempdir().expect("tmp");
        let (params, inputs, cancel) = (Default::default(), Default::default(), std::sync::atomic::AtomicBool::new(false));
        let ctx = NodeContext::new("export", &params, &inputs, &cancel, &crate::test_support::Quiet);
        assert_eq!(write_found_masks(&ctx, out.path(), &found).expect("writes"), Some(3));
        let index: Vec<FoundMask> =
            serde_json::from_slice(&std::fs::read(out.path().join("masks/index.json")).expect("index")).expect("json");
        let stem = |i: usize| Path::new(&masked.header.views[i].name).file_stem().expect("stem").to_string_lossy().into_owned();
        assert_eq!(
            index[1],
            FoundMask { image: masked.header.views[1].name.clone(), mask: format!("masks/{}.png", stem(1)), object_pixels: 0 }
        );
        let written = std::fs::read(out.path().join(&index[2].mask)).expect("mask file");
        assert_eq!(Some(written), found.masks[2], "the mask as the scene holds it");
        assert_eq!(write_found_masks(&ctx, out.path(), &masked).expect("none"), None);
        assert!(!out.path().join("masks/index.json").exists(), "the stale index is removed");
    }

    #[test]
    fn jacobi_diagonalises_a_rotated_tensor() {
        let r = DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let t = r * DMat3::from_diagonal(DVec3::new(1.0, 2.0, 5.0)) * r.transpose();
        let arr = [t.row(0).to_array(), t.row(1).to_array(), t.row(2).to_array()];
        let (m, axes) = principal(&arr);
        let mut m = m;
        m.sort_by(f64::total_cmp);
        assert!((m[0] - 1.0).abs() < 1e-9 && (m[1] - 2.0).abs() < 1e-9 && (m[2] - 5.0).abs() < 1e-9, "{m:?}");
        let back = axes * DMat3::from_diagonal(DVec3::from_array(principal(&arr).0)) * axes.transpose();
        assert!((back - t).to_cols_array().iter().all(|x| x.abs() < 1e-9));
    }
}
