//! Geometry benchmarks that print figures (`cargo bench -p n2p-scene --bench geometry`): scene load time (30 views
//! of 800x800 RGBA), synthetic render time per view, kNN queries per second on 1 M points, carving
//! cells per second, and carving's volume error against grid size.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use n2p_scene::geometry::Knn;
use n2p_scene::geometry::carve::shape_carving::carve_shape;
use n2p_scene::nerfstudio::{LoadOptions, load};
use n2p_scene::synth::{Object, Shape, SynthOptions, write_scene};

fn lcg(s: &mut u64) -> f32 {
    *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*s >> 40) as f32) / (1u64 << 24) as f32
}

fn main() {
    let threads = rayon::current_num_threads();
    println!("n2p geometry benchmarks ({threads} threads)");
    let dir = tempfile::tempdir().expect("tmp");
    let desc = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/table.ron");
    let obj = Object::load(&desc).expect("table");

    let opts = SynthOptions { views: 30, width: 800, height: 800, ..Default::default() };
    let t = Instant::now();
    write_scene(&obj, dir.path(), &opts, |_, _| {}).expect("writes");
    let render = t.elapsed();
    println!("synthetic render + PNG write: {:.0} ms per 800x800 view", render.as_secs_f64() * 1e3 / 30.0);

    let mut loads = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        black_box(load(dir.path(), &LoadOptions::default()).expect("loads"));
        loads.push(t.elapsed());
    }
    loads.sort();
    println!("scene load (30 views of 800x800 RGBA + 16-bit depth, decoded and checked): {:.0} ms", loads[1].as_secs_f64() * 1e3);

    let mut s = 42u64;
    let points: Vec<[f32; 3]> = (0..1_000_000).map(|_| [lcg(&mut s), lcg(&mut s), lcg(&mut s)]).collect();
    let t = Instant::now();
    let knn = Knn::new(&points);
    let build = t.elapsed();
    let queries: Vec<[f32; 3]> = (0..200_000).map(|_| [lcg(&mut s), lcg(&mut s), lcg(&mut s)]).collect();
    for k in [1usize, 20] {
        let t = Instant::now();
        use rayon::prelude::*;
        let total: usize = queries.par_iter().map(|q| knn.nearest(q, k).len()).sum();
        black_box(total);
        let qps = queries.len() as f64 / t.elapsed().as_secs_f64();
        println!("kNN on 1 M points, k = {k}: {:.2} M queries/s (tree built in {:.0} ms)", qps / 1e6, build.as_secs_f64() * 1e3);
    }

    println!("carving error against grid size (30 views of 160x160, depth tolerance 0.05 ns):");
    for (name, shape) in [
        ("box 0.3x0.2x0.15 m", Shape::Box { size: (0.3, 0.2, 0.15) }),
        ("cylinder r 0.1 h 0.25 m", Shape::Cylinder { radius: 0.1, height: 0.25 }),
    ] {
        for cells in [64.0, 128.0, 256.0, 512.0] {
            let (carved, truth, n, secs) = carve_shape(shape.clone(), cells, 30, 160);
            println!(
                "  {name}, 1/{cells} ns cells: {:+.2}% volume error, {n} cells carved in {:.3} s ({:.1} M cells/s against 30 views)",
                (carved - truth) / truth * 100.0,
                secs,
                n as f64 / secs / 1e6
            );
        }
    }
}
