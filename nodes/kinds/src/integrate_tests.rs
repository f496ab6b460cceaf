//! `integrate`'s volumetric method on shapes of known volume, from exact depth maps: the scene's
//! rendered depth through `depth_points`, as `graphs/rgbd-mass.ron` wires it.

use crate::artifacts::{PropertyField, ScalarRange, SceneArtifact, point_cloud_from_artifact, types};
use crate::integrate::Integrate;
use crate::test_support::{artifact, dict, run};
use n2p_engine::Value;
use n2p_scene::synth::{Object, SynthOptions, write_scene};

/// One material of density 1000, so a mass in kg is a volume in litres.
const WATER: f64 = 1000.0;

struct Rendered {
    _dir: tempfile::TempDir,
    truth: f64,
    scene: n2p_engine::Artifact,
    points: Vec<[f32; 3]>,
    depths: n2p_engine::Artifact,
}

/// `part` (a RON `Part(...)` of material `m`) rendered at 24 views of 160 x 160, and its exact
/// surface points and depth maps from `depth_points`.
fn render(part: &str, dense_samples: i64) -> Rendered {
    let dir = tempfile::tempdir().expect("tmp");
    let desc = format!(
        "SynthScene(name: \"shape\", description: \"a test shape\", materials: {{ \"m\": Material(density: {WATER}) }}, parts: [{part}])"
    );
    std::fs::write(dir.path().join("shape.ron"), desc).expect("writes");
    let obj = Object::load(&dir.path().join("shape.ron")).expect("builds");
    let truth = obj.volume();
    let out = dir.path().join("scene");
    let opts = SynthOptions { views: 24, width: 160, height: 160, seed: 1, surface_points: 100, ..Default::default() };
    write_scene(&obj, &out, &opts, |_, _| {}).expect("renders");
    let scene = n2p_scene::nerfstudio::load(&out, &Default::default()).expect("loads");
    let scene_art = artifact(types::SCENE, scene.to_bytes().expect("bytes"));
    let dp = run(
        &crate::depth_points::DepthPoints::new(),
        &[("samples", Value::Int(dense_samples)), ("voxel_ns", Value::Float(0.005)), ("seed", Value::Int(1))],
        vec![("scene", scene_art.clone())],
    )
    .expect("depth points");
    let points = point_cloud_from_artifact(&artifact(types::POINT_CLOUD, dp["points"].clone())).expect("points").0.positions;
    Rendered { _dir: dir, truth, scene: scene_art, points, depths: artifact(types::DEPTH_MAPS, dp["depths"].clone()) }
}

/// The integrated volume (m^3) with thickness `t` metres, `c` = 1.
fn integrate(r: &Rendered, t: f64, set: &[(&str, Value)]) -> f64 {
    let n = r.points.len();
    let field = PropertyField::single_material("density", "kg/m^3", "m", r.points.clone(), vec![WATER as f32; n]);
    // The range is the materials' alone: one thickness and one density make it a point.
    let mut params = vec![("c", Value::Float(1.0)), ("range_min_half", Value::Float(0.0))];
    params.extend(set.iter().cloned());
    let out = run(
        &Integrate::new(),
        &params,
        vec![
            ("density", artifact(types::PROPERTY_FIELD, field.to_bytes().expect("bytes"))),
            ("thickness", artifact(types::MATERIAL_DICT, dict("thickness", &[("m", t, t)]).to_bytes().expect("bytes"))),
            ("scene", r.scene.clone()),
            ("depths", r.depths.clone()),
        ],
    )
    .expect("integrates");
    let m = ScalarRange::from_artifact(&artifact(types::SCALAR_RANGE, out["mass"].clone()), "mass").expect("mass");
    assert!((m.high - m.low).abs() < 1e-12 * m.high.max(1.0), "one thickness, one density: {m:?}");
    m.low / WATER
}

fn assert_close(what: &str, got: f64, want: f64, tolerance: f64) {
    let err = (got - want) / want;
    eprintln!("{what}: {:+.2}%", err * 100.0);
    assert!(
        err.abs() < tolerance,
        "{what}: {got:.6e} m^3 against {want:.6e} m^3 ({:+.1}%, allowed {:.0}%)",
        err * 100.0,
        tolerance * 100.0
    );
}

// Tolerances at the default grid (1/256 field units: about 3-4 mm cells for these shapes).

#[test]
fn a_solid_box_integrates_to_its_volume() {
    let r = render(
        "Part(name: \"p\", shape: Box(size: (0.3, 0.2, 0.15)), position: (0.0, 0.0, 0.075), rotation_deg: (0.0, 0.0, 20.0), material: \"m\")",
        20_000,
    );
    assert_close("solid box", integrate(&r, 1.0, &[]), r.truth, 0.04);
}

#[test]
fn a_hollow_box_integrates_to_its_walls() {
    let r = render(
        "Part(name: \"p\", shape: Box(size: (0.4, 0.3, 0.2)), position: (0.0, 0.0, 0.1), material: \"m\", wall: Some(0.01))",
        20_000,
    );
    assert_close("hollow box, 1 cm walls", integrate(&r, 0.01, &[]), r.truth, 0.06);
}

#[test]
fn a_plate_thinner_than_twice_the_thickness_counts_once() {
    let r = render(
        "Part(name: \"p\", shape: Box(size: (0.4, 0.3, 0.015)), position: (0.0, 0.0, 0.0075), rotation_deg: (0.0, 0.0, 10.0), material: \"m\")",
        20_000,
    );
    assert_close("1.5 cm plate, 2 cm thickness", integrate(&r, 0.02, &[]), r.truth, 0.10);
    // The paper's cuboids give every seen face the full thickness (the bottom is never seen).
    let cuboids = integrate(&r, 0.02, &[("method", Value::Str("cuboids".into())), ("carve_cell_ns", Value::Float(0.0))]);
    assert!(cuboids > 1.3 * r.truth, "cuboids {cuboids:.4e} vs {:.4e}", r.truth);
}

/// A tray of 1.5 mm sheet: no view sees its floor's underside (the cameras are above it), so the
/// lowest surface points are the floor's top and the walls' bottom edges. With the grid's bounds
/// on cell faces (margin 1) the floor falls between the outside layer and a layer whose centres
/// lie above it, and most of it is lost; with them on cell centres (margin 1.5, the depth graphs'
/// default) the layer straddling the floor keeps it.
#[test]
fn a_trays_floor_that_no_view_sees_from_below_is_kept() {
    let sheet = 0.0015;
    let wall = |name: &str, size: (f64, f64), at: (f64, f64)| {
        format!(
            "Part(name: \"{name}\", shape: Box(size: ({}, {}, 0.04)), position: ({}, {}, 0.02), material: \"m\")",
            size.0, size.1, at.0, at.1
        )
    };
    let parts = [
        format!("Part(name: \"floor\", shape: Box(size: (0.4, 0.3, {sheet})), position: (0.0, 0.0, {}), material: \"m\")", sheet / 2.0),
        wall("side_1", (sheet, 0.3), (0.2 - sheet / 2.0, 0.0)),
        wall("side_2", (sheet, 0.3), (-0.2 + sheet / 2.0, 0.0)),
        wall("end_1", (0.4 - 2.0 * sheet, sheet), (0.0, 0.15 - sheet / 2.0)),
        wall("end_2", (0.4 - 2.0 * sheet, sheet), (0.0, -0.15 + sheet / 2.0)),
    ]
    .join(", ");
    let r = render(&parts, 20_000);
    let faces = integrate(&r, sheet, &[("grid_margin_cells", Value::Float(1.0))]);
    let centres = integrate(&r, sheet, &[("grid_margin_cells", Value::Float(1.5))]);
    eprintln!("tray of 1.5 mm sheet, true {:.3e} m^3: margin 1 {faces:.3e}, margin 1.5 {centres:.3e}", r.truth);
    assert!(faces < 0.7 * r.truth, "the bounds on cell faces were expected to lose the floor: {faces:.3e} of {:.3e}", r.truth);
    assert_close("tray of 1.5 mm sheet, bounds on cell centres", centres, r.truth, 0.2);
}

#[test]
fn a_cylinder_shell_integrates_to_its_walls() {
    let r = render(
        "Part(name: \"p\", shape: Cylinder(radius: 0.1, height: 0.3), position: (0.0, 0.0, 0.15), material: \"m\", wall: Some(0.008))",
        20_000,
    );
    assert_close("cylinder shell, 8 mm walls", integrate(&r, 0.008, &[]), r.truth, 0.08);
}

#[test]
fn the_volumetric_mass_does_not_depend_on_how_densely_the_surface_was_sampled() {
    let part = "Part(name: \"p\", shape: Box(size: (0.4, 0.3, 0.2)), position: (0.0, 0.0, 0.1), material: \"m\", wall: Some(0.004))";
    let (half, full, double) = (render(part, 10_000), render(part, 20_000), render(part, 40_000));
    let at = |r: &Rendered, method: &str| integrate(r, 0.004, &[("method", Value::Str(method.into()))]);
    let v = [at(&half, "volumetric"), at(&full, "volumetric"), at(&double, "volumetric")];
    let c = [at(&half, "cuboids"), at(&full, "cuboids"), at(&double, "cuboids")];
    eprintln!(
        "dense samples 10k/20k/40k: volumetric {v:.4?}, cuboids {c:.4?} (change {:+.1}% / {:+.1}%)",
        (c[0] / c[1] - 1.0) * 100.0,
        (c[2] / c[1] - 1.0) * 100.0
    );
    for (k, x) in [v[0], v[2]].iter().enumerate() {
        assert!((x / v[1] - 1.0).abs() < 0.05, "volumetric changed by {:+.1}% ({})", (x / v[1] - 1.0) * 100.0, ["half", "double"][k]);
    }
}

/// Halving the default grid cell from exact depth (1/256 to 1/512 field units) moves the
/// measured surface area and enclosed volume by under 5%, and both are within 5% of the box's
/// true 0.52 m^2 and 0.024 m^3 (issue 27). With each cell's depth measured from the surface mesh
/// (`cell_depth: surface`), the 4 mm wall's mass moves by under 5% too and is within 5% of the
/// truth at both cells. With the fused signed distance's depth (`fused`) it is not: at the
/// coarser grid, surface cells that a view's mask rules out lose their inside part, and the views'
/// projective distances overstate a cell's depth below an obliquely seen face, so less of a wall
/// thinner than a cell counts (printed; docs/pipelines.md, "Walls thinner than a cell").
#[test]
fn the_measured_geometry_does_not_depend_on_the_grid_cell_from_exact_depth() {
    let part = "Part(name: \"p\", shape: Box(size: (0.4, 0.3, 0.2)), position: (0.0, 0.0, 0.1), rotation_deg: (0.0, 0.0, 25.0), material: \"m\", wall: Some(0.004))";
    let r = render(part, 20_000);
    let at = |cell: f64, depth: &str| {
        let n = r.points.len();
        let field = PropertyField::single_material("density", "kg/m^3", "m", r.points.clone(), vec![WATER as f32; n]);
        let out = run(
            &Integrate::new(),
            // No range floor: with one thickness and one density the range is the estimate.
            &[
                ("c", Value::Float(1.0)),
                ("grid_cell_ns", Value::Float(cell)),
                ("range_min_half", Value::Float(0.0)),
                ("cell_depth", Value::Str(depth.into())),
            ],
            vec![
                ("density", artifact(types::PROPERTY_FIELD, field.to_bytes().expect("bytes"))),
                ("thickness", artifact(types::MATERIAL_DICT, dict("thickness", &[("m", 0.004, 0.004)]).to_bytes().expect("bytes"))),
                ("scene", r.scene.clone()),
                ("depths", r.depths.clone()),
            ],
        )
        .expect("integrates");
        let m = ScalarRange::from_artifact(&artifact(types::SCALAR_RANGE, out["mass"].clone()), "mass").expect("mass");
        let g =
            crate::artifacts::Geometry::from_artifact(&artifact(types::GEOMETRY, out["geometry"].clone()), "geometry").expect("geometry");
        (m.low, g.surface_area_m2, g.enclosed_volume_m3)
    };
    let (coarse, fine) = (at(1.0 / 256.0, "surface"), at(1.0 / 512.0, "surface"));
    let fused = (at(1.0 / 256.0, "fused").0, at(1.0 / 512.0, "fused").0);
    eprintln!("cell 1/256: {coarse:?}; 1/512: {fine:?} (mass kg, area m^2, enclosed m^3)");
    eprintln!(
        "the 4 mm wall's mass: {:.3} kg at 1/256, {:.3} kg at 1/512 from the surface's depth; {:.3} and {:.3} from the fused distance's (true {:.3} kg)",
        coarse.0,
        fine.0,
        fused.0,
        fused.1,
        r.truth * WATER
    );
    for (what, a, b) in [("mass", coarse.0, fine.0), ("area", coarse.1, fine.1), ("enclosed volume", coarse.2, fine.2)] {
        assert!((a / b - 1.0).abs() < 0.05, "{what} moved by {:+.1}% when the cell was halved", (a / b - 1.0) * 100.0);
    }
    assert_close("the 4 mm wall's mass at 1/256", coarse.0, r.truth * WATER, 0.05);
    assert_close("the 4 mm wall's mass at 1/512", fine.0, r.truth * WATER, 0.05);
    assert_close("surface area at 1/256", coarse.1, 0.52, 0.05);
    assert_close("enclosed volume at 1/256", coarse.2, 0.024, 0.05);
}

/// Depth maps with spatially correlated noise of `sigma` metres, like a NeRF's: value noise on
/// a lattice of `spacing` pixels, interpolated, from a fixed hash (deterministic).
fn noisy(depths: &n2p_engine::Artifact, sigma: f64, spacing: u32) -> n2p_engine::Artifact {
    use crate::artifacts::DepthMaps;
    let mut maps = DepthMaps::from_artifact(depths).expect("depth maps");
    // A uniform in [-1, 1] per lattice point; the sum of three is close to a Gaussian (variance 1).
    let lattice = |view: usize, x: u32, y: u32| -> f64 {
        (0..3u64)
            .map(|k| {
                let mut h = (view as u64) << 42 ^ (x as u64) << 21 ^ y as u64 ^ k << 60;
                h = (h ^ (h >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
                h = (h ^ (h >> 33)).wrapping_mul(0xc4ce_b9fe_1a85_ec53);
                ((h >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .sum::<f64>()
    };
    for (view, (map, &(w, _))) in maps.distance.iter_mut().zip(&maps.sizes).enumerate() {
        for (i, d) in map.iter_mut().enumerate() {
            if *d <= 0.0 {
                continue;
            }
            let (px, py) = (i as u32 % w, i as u32 / w);
            let (gx, gy) = (px / spacing, py / spacing);
            let (fx, fy) = ((px % spacing) as f64 / spacing as f64, (py % spacing) as f64 / spacing as f64);
            let n = lattice(view, gx, gy) * (1.0 - fx) * (1.0 - fy)
                + lattice(view, gx + 1, gy) * fx * (1.0 - fy)
                + lattice(view, gx, gy + 1) * (1.0 - fx) * fy
                + lattice(view, gx + 1, gy + 1) * fx * fy;
            *d += (sigma * n) as f32;
        }
    }
    artifact(types::DEPTH_MAPS, maps.to_bytes().expect("bytes"))
}

/// From noisy depth (1 cm, correlated over 3 pixels: independent per view, unlike a NeRF's,
/// whose errors the views share), at the NeRF graphs' cells (1/128 and 1/256 field units) with
/// their truncation band fixed in field units (5/128) and their smoothing (1/256): the measured
/// area and enclosed volume of a solid box move by under 5% when the cell is halved, and stay
/// within 10% of the box's.
#[test]
fn the_measured_geometry_from_noisy_depth_does_not_depend_on_the_grid_cell() {
    let part =
        "Part(name: \"p\", shape: Box(size: (0.4, 0.3, 0.2)), position: (0.0, 0.0, 0.1), rotation_deg: (0.0, 0.0, 25.0), material: \"m\")";
    let r = render(part, 20_000);
    let depths = noisy(&r.depths, 0.01, 3);
    let at = |cell: f64, truncation: f64, smoothing: f64| {
        let n = r.points.len();
        let field = PropertyField::single_material("density", "kg/m^3", "m", r.points.clone(), vec![WATER as f32; n]);
        let out = run(
            &Integrate::new(),
            &[
                ("c", Value::Float(1.0)),
                ("grid_cell_ns", Value::Float(cell)),
                ("truncation_ns", Value::Float(truncation)),
                ("smoothing_ns", Value::Float(smoothing)),
            ],
            vec![
                ("density", artifact(types::PROPERTY_FIELD, field.to_bytes().expect("bytes"))),
                ("thickness", artifact(types::MATERIAL_DICT, dict("thickness", &[("m", 1.0, 1.0)]).to_bytes().expect("bytes"))),
                ("scene", r.scene.clone()),
                ("depths", depths.clone()),
            ],
        )
        .expect("integrates");
        let g =
            crate::artifacts::Geometry::from_artifact(&artifact(types::GEOMETRY, out["geometry"].clone()), "geometry").expect("geometry");
        (g.surface_area_m2, g.enclosed_volume_m3)
    };
    // The NeRF graphs' `truncation` and `smoothing` defaults (graphs/mass.ron).
    let band = 5.0 / 128.0;
    let (coarse, fine) = (at(1.0 / 128.0, band, 0.0), at(1.0 / 256.0, band, 0.0));
    let in_cells = at(1.0 / 256.0, 3.0 / 256.0, 0.0);
    let smoothed = (at(1.0 / 128.0, band, 1.0 / 256.0), at(1.0 / 256.0, band, 1.0 / 256.0));
    eprintln!(
        "noisy depth, (area m^2, enclosed m^3): 1/128 {coarse:?}, 1/256 {fine:?}; 1/256 with the band in cells {in_cells:?}; smoothed by 1/256 {smoothed:?} (true 0.52, 0.024)"
    );
    for (what, a, b) in [("area", coarse.0, fine.0), ("enclosed volume", coarse.1, fine.1), ("smoothed area", smoothed.0.0, smoothed.1.0)] {
        assert!((a / b - 1.0).abs() < 0.05, "{what} moved by {:+.1}% when the cell was halved", (a / b - 1.0) * 100.0);
    }
    assert_close("surface area at 1/256", fine.0, 0.52, 0.10);
    assert_close("enclosed volume at 1/256", fine.1, 0.024, 0.10);
}
