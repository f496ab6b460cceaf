//! Plugin figures (`cargo bench -p n2p-kinds --bench plugins`, after `source scripts/setup.sh`):
//! cold load (compiling the component) against warm load (from the compiled cache on disk), and
//! the per-call overhead of a property plugin's parse (a fresh sandboxed instance that defers to
//! the host grammar, then the grammar) against the built-in Rust parser on the same reply.

use std::path::PathBuf;
use std::time::Instant;

use n2p_materials::grammar::parse_reply;
use n2p_plugin_host::{Host, Parsed};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let dir = PathBuf::from(std::env::var_os("N2P_TEST_PLUGINS").expect("N2P_TEST_PLUGINS: run `source scripts/setup.sh` first"));
    let cache = tempfile::tempdir().expect("tmp");
    let host = Host::global(Some(cache.path())).expect("host");
    let bytes = std::fs::read(dir.join("youngs-modulus.wasm")).expect("plugin");
    println!("n2p plugin benchmarks (youngs-modulus.wasm, {} KiB)", bytes.len() / 1024);

    let (mut cold, mut warm) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        for e in std::fs::read_dir(cache.path()).expect("dir").flatten() {
            std::fs::remove_file(e.path()).expect("rm");
        }
        let t = Instant::now();
        let p = host.load_with(&bytes, "ym", false).expect("loads");
        cold.push(t.elapsed().as_secs_f64());
        assert!(!p.from_cache);
        let t = Instant::now();
        let p = host.load_with(&bytes, "ym", false).expect("loads");
        warm.push(t.elapsed().as_secs_f64());
        assert!(p.from_cache);
    }
    let (c, w) = (median(cold), median(warm));
    println!(
        "load: cold (compile + check + manifest) {:.1} ms, warm (compiled cache + check + manifest) {:.2} ms: {:.0}x",
        c * 1e3,
        w * 1e3,
        c / w
    );

    // How long a guest's endless loop runs before the fuel limit stops it.
    let spin = host.load(&std::fs::read(dir.join("hostile-spin.wasm")).expect("spin"), "spin").expect("loads");
    let mut stops = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let r = spin.parse("x");
        stops.push(t.elapsed().as_secs_f64());
        assert!(matches!(r, Err(n2p_plugin_host::PluginError::Call { stop: n2p_plugin_host::Stop::OutOfFuel, .. })), "{r:?}");
    }
    println!(
        "an endless loop in a property plugin is stopped by its fuel ({} instructions) after {:.0} ms",
        n2p_plugin_host::DEFAULT_FUEL,
        median(stops) * 1e3
    );

    let plugin = host.load(&bytes, "ym").expect("loads");
    let reply = "(oak wood: 9-12 GPa);(stainless steel: 190-200 GPa);(glass: 50-90 GPa);(polypropylene: 1.3-1.8 GPa);(ceramic: 70-300 GPa)";
    let def = n2p_kinds::plugin_adapters::property_def(&plugin, 5).expect("definition");
    let n = 2000;
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(parse_reply(std::hint::black_box(reply), &def, Some(5)).expect("parses"));
    }
    let builtin = t.elapsed().as_secs_f64() / n as f64;
    let t = Instant::now();
    for _ in 0..n {
        match plugin.parse(std::hint::black_box(reply)).expect("parse") {
            Parsed::UseHostGrammar => {
                std::hint::black_box(parse_reply(reply, &def, Some(5)).expect("parses"));
            }
            other => panic!("{other:?}"),
        }
    }
    let via_plugin = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "parse one reply: built-in grammar {:.1} us; through the plugin (fresh sandboxed instance + grammar) {:.1} us: {:.1} us overhead per call ({:.0}x)",
        builtin * 1e6,
        via_plugin * 1e6,
        (via_plugin - builtin) * 1e6,
        via_plugin / builtin
    );
}
