//! `n2p scene generate`: a procedural benchmark. Objects of eleven families (closed boxes,
//! bottles, open vessels, trays and crates, solids, shelves, tables, stools, chairs, cabinets,
//! ottomans) are assembled from the synthetic shapes, with sizes, wall thicknesses and materials
//! drawn from tables, so a method tuned on some objects meets new ones from the same
//! distributions rather than the same few hand-written descriptions. Each object falls in train,
//! val or test by a hash of (object seed, index).
//!
//! The tables are the benchmark's definition: changing one changes every object drawn after it,
//! so [`GENERATOR_VERSION`] goes up with any change. Their values come from their own sources
//! (cited at each table), never from the materials knowledge base the method reads, so the
//! benchmark cannot agree with the method by construction.
//!
//! Here: the API, the random numbers, the splits and the writer. `catalogue` holds the material,
//! density, colour and thickness tables; `assembly` the kit of parts a builder fills and the
//! caption words; `families` the family table and the small-object builders (boxes, bottles,
//! vessels, trays, solids); `furniture` the furniture builders.

mod assembly;
mod catalogue;
mod families;
mod furniture;

use std::collections::BTreeMap;
use std::path::Path;

use super::desc::SynthScene;
use super::{DatasetScene, Object, SynthError, SynthOptions};
use assembly::Kit;
use families::FAMILIES;

/// The version of the distributions; `benchmark.json` records it. Bump it with any table change.
pub const GENERATOR_VERSION: &str = "1";

/// The split an object belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

/// One generated object: its description, split and family.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    pub desc: SynthScene,
    pub split: Split,
    pub family: &'static str,
}

/// `count` objects for a seed. Object `i` depends on (seed, i) only, so a longer run starts with
/// the objects of a shorter one.
pub fn generate(object_seed: u64, count: usize) -> Vec<Generated> {
    (0..count).map(|i| generate_one(object_seed, i)).collect()
}

/// An object's split: 60% train, 20% val, 20% test (ABO-500's 300/100/100), from a hash of
/// (seed, index) apart from the stream its shape is drawn from, so the split says nothing about
/// the family.
pub fn split_of(object_seed: u64, index: usize) -> Split {
    let u = Rng::new(object_seed, index, STREAM_SPLIT).unit();
    if u < 0.6 {
        Split::Train
    } else if u < 0.8 {
        Split::Val
    } else {
        Split::Test
    }
}

/// The families and their probabilities.
pub fn families() -> Vec<(&'static str, f64)> {
    FAMILIES.iter().map(|f| (f.name, f.probability)).collect()
}

fn generate_one(object_seed: u64, index: usize) -> Generated {
    let mut r = Rng::new(object_seed, index, STREAM_OBJECT);
    let family = r.weighted(FAMILIES, |f| f.probability);
    let mut kit = Kit::default();
    let caption = (family.build)(&mut r, &mut kit);
    Generated {
        desc: SynthScene {
            name: format!("gen{index:05}{}", family.name),
            description: caption,
            materials: kit.materials,
            parts: kit.parts,
            surroundings: None,
        },
        split: split_of(object_seed, index),
        family: family.name,
    }
}

/// Writes generated objects as an ABO-500 layout (as [`super::write_dataset`] does), each object
/// in its own split, and `benchmark.json`: the generator version, the object seed, the count and
/// the objects per family and per split.
pub fn write_generated(
    objects: &[(Object, Split, &'static str)],
    object_seed: u64,
    root: &Path,
    opts: &SynthOptions,
    on_scene: impl FnMut(usize, &str),
) -> Result<Vec<DatasetScene>, SynthError> {
    let placed: Vec<(&Object, &str)> = objects.iter().map(|(o, s, _)| (o, s.as_str())).collect();
    let written = super::write_abo_dataset(&placed, root, opts, on_scene)?;
    let mut families: BTreeMap<&str, usize> = BTreeMap::new();
    let mut splits: BTreeMap<&str, usize> = Split::ALL.iter().map(|s| (s.as_str(), 0)).collect();
    for (_, split, family) in objects {
        *families.entry(*family).or_default() += 1;
        *splits.entry(split.as_str()).or_default() += 1;
    }
    let bench = serde_json::json!({
        "generator": format!("n2p scene generate {GENERATOR_VERSION}"),
        "object_seed": object_seed,
        "count": objects.len(),
        "families": families,
        "splits": splits,
    });
    let p = root.join("benchmark.json");
    let werr = |e: String| SynthError::Write { path: p.display().to_string(), problem: e };
    let text = serde_json::to_vec_pretty(&bench).map_err(|e| werr(e.to_string()))?;
    std::fs::write(&p, text).map_err(|e| werr(e.to_string()))?;
    Ok(written)
}

// ---------------------------------------------------------------------------------------------
// Random numbers.

/// splitmix64 (Steele, Lea & Flood 2014): tiny, and the same numbers on every platform, which a
/// benchmark defined by its seed needs.
struct Rng(u64);

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;
const STREAM_OBJECT: u64 = 1;
const STREAM_SPLIT: u64 = 2;

fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    fn new(object_seed: u64, index: usize, stream: u64) -> Self {
        Self(mix64(mix64(object_seed.wrapping_add(stream.wrapping_mul(GOLDEN))) ^ index as u64))
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix64(self.0)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, (lo, hi): (f64, f64)) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Millimetres drawn from a range, in metres.
    fn mm(&mut self, range: (f64, f64)) -> f64 {
        self.range(range) * 1e-3
    }

    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// An integer in `lo..=hi`.
    fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + ((self.unit() * (hi - lo + 1) as f64) as usize).min(hi - lo)
    }

    /// One of a table's entries (tables are never empty).
    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        let i = (self.unit() * items.len() as f64) as usize;
        items[i.min(items.len().saturating_sub(1))]
    }

    fn weighted<'a, T>(&mut self, items: &'a [T], weight: impl Fn(&T) -> f64) -> &'a T {
        let total: f64 = items.iter().map(&weight).sum();
        let mut u = self.unit() * total;
        for it in items {
            let w = weight(it);
            if u < w {
                return it;
            }
            u -= w;
        }
        // Only rounding gets here.
        &items[items.len().saturating_sub(1)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generation_is_deterministic_for_a_seed() {
        let a = generate(7, 40);
        assert_eq!(a, generate(7, 40));
        let b = generate(8, 40);
        assert!(a.iter().zip(&b).filter(|(x, y)| x.desc != y.desc).count() > 30);
        // Each object depends on its index only: a longer run starts with the shorter one.
        assert_eq!(generate(7, 60)[..40], a[..]);
    }

    #[test]
    fn splits_are_60_20_20_by_object() {
        let g = generate(1, 500);
        for (split, want) in [(Split::Train, 60.0), (Split::Val, 20.0), (Split::Test, 20.0)] {
            let pct = g.iter().filter(|o| o.split == split).count() as f64 / 5.0;
            assert!((pct - want).abs() <= 6.0, "{}: {pct}%", split.as_str());
        }
        assert!(g.iter().enumerate().all(|(i, o)| o.split == split_of(1, i)));
    }

    #[test]
    fn write_generated_puts_each_object_in_its_split() {
        let d = tempfile::tempdir().expect("tmp");
        let objects: Vec<(Object, Split, &'static str)> =
            generate(3, 3).into_iter().map(|g| (Object::build(g.desc, Path::new(".")).expect("builds"), g.split, g.family)).collect();
        let opts = SynthOptions { views: 2, width: 16, height: 16, surface_points: 50, ..Default::default() };
        let written = write_generated(&objects, 3, d.path(), &opts, |_, _| {}).expect("writes");
        assert_eq!(written.len(), 3);
        let ds = crate::dataset::Dataset::open(d.path()).expect("opens");
        for (w, (obj, split, _)) in written.iter().zip(&objects) {
            for s in Split::ALL {
                let listed = ds.split(s.as_str()).expect("split").contains(&w.scene);
                assert_eq!(listed, s == *split, "{} in {}", w.scene, s.as_str());
            }
            assert_eq!(ds.mass(&w.scene), Some(obj.mass()));
            assert!(ds.scene_dir(&w.scene).join("synth_truth.json").is_file());
        }
        let text = std::fs::read_to_string(d.path().join("benchmark.json")).expect("benchmark.json");
        let b: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(b["generator"], format!("n2p scene generate {GENERATOR_VERSION}"));
        assert_eq!((b["object_seed"].as_u64(), b["count"].as_u64()), (Some(3), Some(3)));
        let sum = |key: &str| b[key].as_object().map(|m| m.values().filter_map(serde_json::Value::as_u64).sum::<u64>());
        assert_eq!((sum("families"), sum("splits")), (Some(3), Some(3)));
        for (_, split, family) in &objects {
            assert!(b["splits"][split.as_str()].as_u64() >= Some(1) && b["families"][*family].as_u64() >= Some(1));
        }
    }
}
