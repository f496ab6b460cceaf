//! The trainer's tests, and the synthetic views other modules' tests train on.

use super::*;
use n2p_scene::synth::{Object, SynthOptions, render_view as synth_view};

pub(crate) fn tiny_field() -> FieldConfig {
    FieldConfig { levels: 8, features: 2, log2_table: 14, base_res: 8, max_res: 128, hidden: 32, geo_features: 7 }
}

/// Synthetic views of a scene description, as training views, plus their true z-depths.
pub(crate) fn synthetic_views(desc: &str, n: usize, size: u32) -> (Vec<View>, Vec<Vec<f32>>, Object) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes").join(desc);
    let obj = Object::load(&path).expect("loads");
    let opts = SynthOptions { views: n, width: size, height: size, ..Default::default() };
    let mut views = Vec::new();
    let mut depths = Vec::new();
    for cam in obj.rig(&opts) {
        let r = synth_view(&obj, cam, 0);
        let rgba =
            r.rgba.pixels().map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, p.0[3] as f32 / 255.0]).collect();
        views.push(View { camera: cam, rgba });
        depths.push(r.depth_z);
    }
    (views, depths, obj)
}

/// One step's loss and gradient, one sample at a time through the reference network, for
/// a batch flattened as the GPU backend receives it.
pub(crate) fn reference_gradients(field: &Field, flat: &crate::gpu::FlatBatch) -> (f32, Vec<f32>) {
    use crate::net::Scratch;
    use crate::render::{composite, composite_backward};
    let layout = &field.layout;
    let mut grads = vec![0.0f32; layout.total];
    let mut cache = SampleCache::new(layout);
    let mut scratch = Scratch::new(layout);
    let mut loss = 0.0f32;
    for (r, span) in flat.spans.iter().enumerate() {
        let (a, n) = (span[0] as usize, span[1] as usize);
        let (mut sig, mut col, mut del, mut caches) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in a..a + n {
            let (s, c) = layout.forward(
                &field.params,
                [flat.pos_dt[i][0], flat.pos_dt[i][1], flat.pos_dt[i][2]],
                [flat.dirs[i][0], flat.dirs[i][1], flat.dirs[i][2]],
                &mut cache,
            );
            sig.push(s);
            col.push(c);
            del.push(flat.pos_dt[i][3]);
            caches.push(cache.clone());
        }
        let bg = flat.backgrounds[r];
        let comp = composite(&sig, &col, &del, [bg[0], bg[1], bg[2]]);
        let tg = flat.targets[r];
        let scale = 2.0 / (3.0 * flat.spans.len() as f32);
        let mut dc = [0.0f32; 3];
        for k in 0..3 {
            let e = comp.color[k] - tg[k];
            loss += e * e / 3.0;
            dc[k] = scale * e;
        }
        let (mut ds, mut dcol) = (Vec::new(), Vec::new());
        composite_backward(&comp, &col, &del, dc, &mut ds, &mut dcol);
        for (k, cc) in caches.iter().enumerate() {
            layout.backward(&field.params, cc, ds[k], dcol[k], &mut grads, &mut scratch);
        }
    }
    (loss / flat.spans.len() as f32, grads)
}

/// Checks that a first Adam step moved every parameter with a clear gradient by lr against
/// its sign and left those without one alone; returns how many moved.
pub(crate) fn assert_first_adam_step(before: &[f32], after: &[f32], grads: &[f32], lr: f32) -> usize {
    let scale = grads.iter().fold(0.0f32, |a, b| a.max(b.abs()));
    let mut compared = 0;
    for i in 0..grads.len() {
        if grads[i].abs() > 1e-3 * scale {
            let want = before[i] - lr * grads[i].signum();
            assert!((after[i] - want).abs() < 1e-5, "param {i}: {} want {want}", after[i]);
            compared += 1;
        } else if grads[i] == 0.0 {
            assert_eq!(after[i], before[i], "param {i} untouched");
        }
    }
    compared
}

fn box_views() -> (Vec<View>, FieldTransform) {
    let (views, _, _) = synthetic_views("plastic_box.ron", 3, 12);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    (views, t)
}

/// The batched, multi-threaded step computes the reference's loss and gradient.
#[test]
fn one_training_step_matches_the_per_sample_reference() {
    let (views, t) = box_views();
    let fc = FieldConfig { levels: 4, features: 2, log2_table: 10, base_res: 4, max_res: 64, hidden: 16, geo_features: 5 };
    // Three blocks of rays, the last one short.
    let cfg = TrainConfig {
        steps: 1,
        rays_per_step: 2 * RAYS_PER_BLOCK + 9,
        samples_per_diagonal: 48,
        max_samples: 48,
        occupancy_res: 8,
        ..Default::default()
    };
    let layout = Layout::new(&fc);
    let before = Field {
        config: fc.clone(),
        params: layout.init(cfg.seed),
        layout,
        occupancy: Occupancy::full(8),
        transform: t,
        march: cfg.march(),
        background: None,
    };
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let flat = crate::gpu::flatten(&before, &views, &make_batch(0, &cfg, &pixels, pixels.iter().sum()));
    let (loss, grads) = reference_gradients(&before, &flat);
    let (after, history) = train(&views, t, &fc, &cfg, |_| true);
    assert!((history[0].loss - loss).abs() < 1e-5 * loss.max(1.0), "loss {} vs reference {loss}", history[0].loss);
    assert_eq!(history[0].samples, flat.pos_dt.len());
    let moved = assert_first_adam_step(&before.params, &after.params, &grads, cfg.lr);
    assert!(moved > 100, "{moved} parameters compared");
}

/// Blocks of a fixed size summed in order: one thread or three give the same bytes.
#[test]
fn the_field_does_not_depend_on_the_thread_count() {
    let (views, t) = box_views();
    let cfg = TrainConfig {
        steps: 5,
        rays_per_step: 300,
        occupancy_warmup: 2,
        occupancy_every: 2,
        occupancy_res: 16,
        samples_per_diagonal: 64,
        max_samples: 64,
        ..Default::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| train(&views, t, &tiny_field(), &cfg, |_| true).0)
    };
    let (one, three) = (run(1), run(3));
    assert_eq!(one.params, three.params);
    assert_eq!(one.occupancy, three.occupancy);
}

/// Training on the CPU backend reaches a stated quality on held-out views of a synthetic
/// scene (a small budget: the benchmark trains the table at 30 views of 200x200).
#[test]
fn training_reaches_a_stated_psnr_and_depth_accuracy_on_held_out_views() {
    let (mut views, mut depths, obj) = synthetic_views("mug.ron", 17, 48);
    let held = views.remove(8);
    let held_depth = depths.remove(8);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let cfg = TrainConfig { steps: 120, rays_per_step: 1024, samples_per_diagonal: 256, max_samples: 256, ..Default::default() };
    let (field, history) = train(&views, t, &tiny_field(), &cfg, |_| true);
    let score = crate::eval::score_view(&field, &held, &held_depth);
    let (lo, hi) = obj.bounds();
    let size = (hi - lo).length() as f32;
    eprintln!(
        "after {} steps: training PSNR {:.2}, held-out PSNR {:.2} dB, depth error {:.4} m ({:.2}% of size)",
        history.len(),
        history.last().map_or(0.0, |s| s.psnr),
        score.psnr,
        score.depth_median_abs_error,
        score.depth_median_abs_error / size * 100.0
    );
    assert!(score.psnr > 20.0, "held-out PSNR {:.2} dB", score.psnr);
    assert!(score.depth_median_abs_error < 0.05 * size, "depth error {} m", score.depth_median_abs_error);
    assert!(score.depth_pixels > 100);
}

/// Photos without masks before a plain backdrop: with random backgrounds the field must
/// paint the backdrop inside its box (opaque floaters where the object is not); with the
/// learned background the backdrop is the map's, and the box stays clear around the object.
#[test]
fn a_learned_background_keeps_the_box_clear_where_photos_show_the_backdrop() {
    let (mut views, _, _) = synthetic_views("mug.ron", 17, 40);
    let backdrop = [0.3f32, 0.5, 0.8];
    let truth: Vec<Vec<f32>> = views.iter().map(|v| v.rgba.iter().map(|p| p[3]).collect()).collect();
    for v in &mut views {
        for p in &mut v.rgba {
            let over = |k: usize| p[k] * p[3] + backdrop[k] * (1.0 - p[3]);
            *p = [over(0), over(1), over(2), 1.0];
        }
    }
    let held = views.remove(8);
    let held_alpha = truth[8].clone();
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let base = TrainConfig { steps: 150, rays_per_step: 1024, samples_per_diagonal: 128, max_samples: 128, ..Default::default() };
    let floaters = |background: BackgroundMode| {
        let (field, _) = train(&views, t, &tiny_field(), &TrainConfig { background, ..base.clone() }, |_| true);
        let (_, opacity, _) = render_view(&field, &held.camera, [0.0; 3]);
        let empty: Vec<usize> = (0..opacity.len()).filter(|&k| held_alpha[k] == 0.0).collect();
        let opaque = empty.iter().filter(|&&k| opacity[k] > 0.5).count() as f32 / empty.len() as f32;
        let object: Vec<usize> = (0..opacity.len()).filter(|&k| held_alpha[k] == 1.0).collect();
        let solid = object.iter().filter(|&&k| opacity[k] > 0.5).count() as f32 / object.len() as f32;
        (opaque, solid, field)
    };
    let (random_floaters, _, without) = floaters(BackgroundMode::Random);
    let (learned_floaters, learned_solid, with) = floaters(BackgroundMode::Learned);
    eprintln!(
        "backdrop pixels rendered opaque: {:.1}% with random backgrounds, {:.1}% with the learned one; object pixels opaque: {:.1}%",
        random_floaters * 100.0,
        learned_floaters * 100.0,
        learned_solid * 100.0
    );
    assert!(without.background.is_none());
    let map = with.background.expect("a learned map");
    assert!(learned_floaters < 0.1 && learned_floaters * 3.0 < random_floaters, "{learned_floaters} against {random_floaters}");
    assert!(learned_solid > 0.8, "the object stays solid: {learned_solid}");
    // What the held-out view sees of the backdrop is the map's colour.
    let w = held.camera.intrinsics.width as usize;
    let corner = field_ray(&t, &held.camera, DVec2::new(1.5, 1.5)).1;
    assert_eq!(held_alpha[w + 1], 0.0);
    let c = map.color(corner);
    assert!((0..3).all(|k| (c[k] - backdrop[k]).abs() < 0.08), "the map shows {c:?} where the backdrop is {backdrop:?}");
}

#[test]
fn a_ray_leaves_through_the_bottom_only_when_it_meets_the_floor_of_the_box_first() {
    // Straight down from inside, and steeply down from a corner of the top.
    assert!(leaves_through_bottom([0.0, 0.0, 0.5], [0.0, 0.0, -1.0]));
    assert!(leaves_through_bottom([0.9, 0.9, 0.9], [-0.3, -0.3, -0.9]));
    // Level, upwards, or down so shallowly that a side comes first.
    assert!(!leaves_through_bottom([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]));
    assert!(!leaves_through_bottom([0.0, 0.0, 0.5], [0.0, 0.6, 0.8]));
    assert!(!leaves_through_bottom([0.0, 0.0, 0.5], [0.99, 0.0, -0.14]));
    // Down a diagonal meeting the bottom edge: the bottom counts (ties go to the floor).
    assert!(leaves_through_bottom([0.0, 0.0, 0.0], [0.0, 0.7071, -0.7071]));
}

/// Photos without masks of a dark kettlebell on a floor of its own colour: with the map
/// behind every ray, the map's ground colour explains the object and the field leaves it
/// empty (issue 31's kettlebell on slate); with the map only behind what leaves the box
/// through its sides or top, the rays through the object must end in the box, and it is
/// solid.
#[test]
fn an_object_the_colour_of_its_floor_stays_solid_when_the_map_stops_at_the_ground() {
    use n2p_scene::synth::{Floor, Surroundings, SynthScene, Texture};
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/kettlebell.ron");
    let mut desc: SynthScene = ron::from_str(&std::fs::read_to_string(&path).expect("kettlebell.ron")).expect("desc");
    let floor = Texture::Solid { color: (0.2, 0.2, 0.21) };
    desc.surroundings = Some(Surroundings { floor: Some(Floor { size: 3.0, texture: floor }), backdrop: (0.95, 0.95, 0.95) });
    let obj = Object::build(desc, path.parent().expect("dir")).expect("builds");
    let size = 40;
    let opts = SynthOptions { views: 17, width: size, height: size, ..Default::default() };
    let (mut views, mut silhouettes) = (Vec::new(), Vec::new());
    for cam in obj.rig(&opts) {
        let r = synth_view(&obj, cam, 0);
        silhouettes.push(r.rgba.pixels().map(|p| p.0[3] > 127).collect::<Vec<bool>>());
        // Photos alone: the alpha the renderer knows is not given to training.
        let rgba = r.rgba.pixels().map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, 1.0]).collect();
        views.push(View { camera: cam, rgba });
    }
    let held = views.remove(8);
    let held_silhouette = silhouettes.remove(8);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let base = TrainConfig { steps: 200, rays_per_step: 1024, samples_per_diagonal: 128, max_samples: 128, ..Default::default() };
    let solid_share = |background: BackgroundMode| {
        let (field, _) = train(&views, t, &tiny_field(), &TrainConfig { background, ..base.clone() }, |_| true);
        let (_, opacity, _) = render_view(&field, &held.camera, [0.0; 3]);
        let object: Vec<usize> = (0..opacity.len()).filter(|&k| held_silhouette[k]).collect();
        object.iter().filter(|&&k| opacity[k] > 0.5).count() as f32 / object.len() as f32
    };
    let everywhere = solid_share(BackgroundMode::Learned);
    let above_ground = solid_share(BackgroundMode::LearnedAboveGround);
    eprintln!(
        "object pixels opaque: {:.1}% with the map behind every ray, {:.1}% above the ground only",
        everywhere * 100.0,
        above_ground * 100.0
    );
    assert!(above_ground > 0.8, "the object is solid: {above_ground}");
    assert!(above_ground > everywhere + 0.2, "{above_ground} against {everywhere}");
}

#[test]
fn a_fixed_seed_gives_the_same_field() {
    let (views, _, _) = synthetic_views("plastic_box.ron", 4, 16);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let cfg = TrainConfig {
        steps: 6,
        rays_per_step: 256,
        occupancy_warmup: 2,
        occupancy_every: 2,
        occupancy_res: 16,
        samples_per_diagonal: 64,
        max_samples: 64,
        ..Default::default()
    };
    let (a, _) = train(&views, t, &tiny_field(), &cfg, |_| true);
    let (b, _) = train(&views, t, &tiny_field(), &cfg, |_| true);
    assert_eq!(a.params, b.params);
    assert_eq!(a.occupancy, b.occupancy);
    let (c, _) = train(&views, t, &tiny_field(), &TrainConfig { seed: 1, ..cfg }, |_| true);
    assert_ne!(a.params, c.params);
}
