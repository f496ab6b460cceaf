//! Photos alone (no masks) of the planter on a wooden floor, the photos-alone benchmark's
//! failing case (issue 31; scripts/benchmark-photos.sh): the learned map behind every ray
//! against the map above the ground only, with a photo's rays stopping where the occupancy grid
//! is opaque. Both train the same field, at the sample's CPU settings (12 levels, 2^17 entries,
//! 32 wide, 600 steps of 2048 rays, 30 views of 128 px), in the same run: the seconds, the
//! samples per ray, the training PSNR and the share of the object's pixels the field renders
//! opaque on 3 of the views.

use std::time::Instant;

use n2p_nerf::net::FieldConfig;
use n2p_nerf::train::{BackgroundMode, TrainConfig, View, render_view, train};
use n2p_scene::FieldTransform;
use n2p_scene::synth::{Floor, Object, Surroundings, SynthOptions, SynthScene, Texture, render_view as synth_view};
use serde_json::{Value, json};

pub fn photos_on_a_floor() -> Value {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/planter.ron");
    let text = std::fs::read_to_string(&path).expect("planter.ron");
    let mut desc: SynthScene = ron::from_str(&text).expect("the planter's description");
    // The photos-alone benchmark's `wood` surroundings.
    let wood = Texture::Wood { light: (0.8, 0.65, 0.45), dark: (0.5, 0.35, 0.2), ring: 0.02 };
    desc.surroundings = Some(Surroundings { floor: Some(Floor { size: 4.0, texture: wood }), backdrop: (0.5, 0.55, 0.6) });
    let obj = Object::build(desc, path.parent().expect("the scenes folder")).expect("the planter builds");
    let opts = SynthOptions { views: 30, width: 128, height: 128, ..Default::default() };
    let (mut views, mut silhouettes) = (Vec::new(), Vec::new());
    for cam in obj.rig(&opts) {
        let r = synth_view(&obj, cam, 0);
        silhouettes.push(r.rgba.pixels().map(|p| p.0[3] > 127).collect::<Vec<bool>>());
        let rgba = r.rgba.pixels().map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, 1.0]).collect();
        views.push(View { camera: cam, rgba });
    }
    let transform = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let field_cfg = FieldConfig { levels: 12, log2_table: 17, max_res: 1024, hidden: 32, ..FieldConfig::default() };
    println!("photos alone: the planter on a wooden floor, 30 views of 128 px, 600 steps (the sample's CPU field):");
    let mut rows = serde_json::Map::new();
    let mut seconds = Vec::new();
    for (name, background) in [("learned", BackgroundMode::Learned), ("learned_above_ground", BackgroundMode::LearnedAboveGround)] {
        let cfg = TrainConfig { steps: 600, rays_per_step: 2048, background, ..TrainConfig::default() };
        let started = Instant::now();
        let (field, history) = train(&views, transform, &field_cfg, &cfg, |_| true);
        let secs = started.elapsed().as_secs_f64();
        let samples: usize = history.iter().map(|s| s.samples).sum();
        let per_ray = samples as f64 / (history.len() * cfg.rays_per_step) as f64;
        let tail = &history[history.len().saturating_sub(10)..];
        let psnr = tail.iter().map(|s| s.psnr as f64).sum::<f64>() / tail.len().max(1) as f64;
        let (mut object, mut opaque) = (0usize, 0usize);
        for i in [5, 15, 25] {
            let (_, opacity, _) = render_view(&field, &views[i].camera, [0.0; 3]);
            for (k, inside) in silhouettes[i].iter().enumerate() {
                if *inside {
                    object += 1;
                    opaque += (opacity[k] > 0.5) as usize;
                }
            }
        }
        let share = opaque as f64 / object.max(1) as f64;
        println!(
            "  {name}: {secs:.1} s, {per_ray:.1} samples per ray, training PSNR {psnr:.2} dB, object pixels opaque {:.1}%",
            share * 100.0
        );
        rows.insert(name.into(), json!({"seconds": secs, "samples_per_ray": per_ray, "psnr": psnr, "object_opaque": share}));
        seconds.push(secs);
    }
    let ratio = seconds[1] / seconds[0];
    println!("  the map above the ground only takes {ratio:.2}x the time of the map behind every ray");
    rows.insert("time_ratio".into(), json!(ratio));
    Value::Object(rows)
}
