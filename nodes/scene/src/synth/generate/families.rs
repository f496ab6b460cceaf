//! The families and their probabilities, and the builders of the small objects: closed
//! thin-walled boxes, bottles, open vessels, trays and crates, solids. The furniture builders
//! are in `furniture`.

use super::Rng;
use super::assembly::{Kit, a, capacity, cm, cuboid};
use super::catalogue::{
    ABS, ALUMINIUM, ALUMINIUM_SHEET_MM, CARDBOARD, CAST_IRON, CERAMIC, CHROME_STEEL, CONCRETE, Choice, FLUTE_MM, GALVANIZED, GLASS, HDPE,
    MARBLE, MatSpec, OAK, PET, PINE, PLYWOOD, PP, STAINLESS, STEEL, STEEL_GAUGE_MM, TERRACOTTA, WALNUT, Wall, draw, opt,
};
use super::furniture::{cabinet, chair, ottoman, shelf, stool, table};
use crate::synth::desc::Shape;

pub(super) type Builder = fn(&mut Rng, &mut Kit) -> String;

pub(super) struct Family {
    pub(super) name: &'static str,
    pub(super) probability: f64,
    pub(super) build: Builder,
}

/// The families, with fixed probabilities (summing to 1): small objects and furniture about
/// equally, as in ABO-500's product types.
pub(super) const FAMILIES: &[Family] = &[
    Family { name: "box", probability: 0.11, build: closed_box },
    Family { name: "bottle", probability: 0.11, build: bottle },
    Family { name: "vessel", probability: 0.12, build: vessel },
    Family { name: "tray", probability: 0.08, build: tray },
    Family { name: "solid", probability: 0.10, build: solid },
    Family { name: "shelf", probability: 0.08, build: shelf },
    Family { name: "table", probability: 0.09, build: table },
    Family { name: "stool", probability: 0.08, build: stool },
    Family { name: "chair", probability: 0.09, build: chair },
    Family { name: "cabinet", probability: 0.08, build: cabinet },
    Family { name: "ottoman", probability: 0.06, build: ottoman },
];

// ---------------------------------------------------------------------------------------------
// Closed thin-walled boxes.

struct BoxKind {
    noun: &'static str,
    weight: f64,
    length: (f64, f64),
    width: (f64, f64),
    height: (f64, f64),
    shells: &'static [Choice],
}

/// Outer sizes, m: storage boxes of 10-60 L and toolboxes as retail catalogues list them;
/// shipping boxes (FEFCO 0201 cases) across parcel carriers' common sizes. Plastic walls:
/// injection-moulding design guides give 1-3 mm nominal walls for PP and ABS boxes.
const BOXES: &[BoxKind] = &[
    BoxKind {
        noun: "storage box",
        weight: 0.4,
        length: (0.30, 0.60),
        width: (0.20, 0.40),
        height: (0.15, 0.40),
        shells: &[opt(&PP, Wall::Range(1.0, 3.0), 0.7), opt(&ABS, Wall::Range(1.5, 3.0), 0.3)],
    },
    BoxKind {
        noun: "toolbox",
        weight: 0.25,
        length: (0.35, 0.60),
        width: (0.16, 0.26),
        height: (0.15, 0.26),
        shells: &[
            opt(&STEEL, Wall::Stock(STEEL_GAUGE_MM), 0.6),
            opt(&ALUMINIUM, Wall::Stock(ALUMINIUM_SHEET_MM), 0.25),
            opt(&PP, Wall::Range(2.0, 3.0), 0.15),
        ],
    },
    BoxKind {
        noun: "shipping box",
        weight: 0.35,
        length: (0.20, 0.60),
        width: (0.15, 0.45),
        height: (0.10, 0.45),
        shells: &[opt(&CARDBOARD, Wall::Bands(FLUTE_MM), 1.0)],
    },
];

fn closed_box(r: &mut Rng, k: &mut Kit) -> String {
    let kind = r.weighted(BOXES, |b| b.weight);
    let shell = r.weighted(kind.shells, |s| s.weight);
    let m = draw(r, shell.mat);
    let (mut l, mut w, h) = (r.range(kind.length), r.range(kind.width), r.range(kind.height));
    if w > l {
        std::mem::swap(&mut l, &mut w);
    }
    let wall = shell.wall.draw(r);
    k.part("shell", cuboid(l, w, h), (0.0, 0.0, h * 0.5), &m, Some(wall));
    a(&format!("{} x {} x {} cm {} {}", cm(l), cm(w), cm(h), m.words(), kind.noun))
}

// ---------------------------------------------------------------------------------------------
// Bottles.

struct BottleKind {
    mat: &'static MatSpec,
    weight: f64,
    wall_mm: (f64, f64),
    noun: &'static str,
    litres: &'static [f64],
    cap: bool,
}

/// Nominal capacities from beverage and water bottle product ranges (0.33, 0.5, 0.75, 1, 1.5 L;
/// EU Directive 2007/45/EC's nominal quantities). Walls: drawn single-wall metal bottles
/// 0.3-1 mm and blow-moulded plastic bottles 0.5-1 mm (product datasheets); glass containers
/// 2-4 mm (container-glass makers' design minimums of about 1.5-2 mm and typical walls).
const BOTTLES: &[BottleKind] = &[
    BottleKind { mat: &STAINLESS, weight: 0.2, wall_mm: (0.3, 1.0), noun: "water bottle", litres: &[0.5, 0.75, 1.0], cap: true },
    BottleKind { mat: &ALUMINIUM, weight: 0.15, wall_mm: (0.3, 1.0), noun: "water bottle", litres: &[0.5, 0.75, 1.0], cap: true },
    BottleKind { mat: &PET, weight: 0.2, wall_mm: (0.5, 1.0), noun: "bottle", litres: &[0.33, 0.5, 1.0, 1.5], cap: true },
    BottleKind { mat: &HDPE, weight: 0.1, wall_mm: (0.5, 1.0), noun: "bottle", litres: &[0.5, 1.0, 1.5], cap: true },
    BottleKind { mat: &GLASS, weight: 0.35, wall_mm: (2.0, 4.0), noun: "bottle", litres: &[0.33, 0.5, 0.75, 1.0], cap: false },
];
/// Body height over diameter, from those products' datasheet dimensions (a 0.75 L wine bottle's
/// body is about 2.6 diameters tall, a 0.5 L water bottle's about 3).
const BOTTLE_ASPECT: (f64, f64) = (2.0, 3.4);

fn bottle(r: &mut Rng, k: &mut Kit) -> String {
    let kind = r.weighted(BOTTLES, |b| b.weight);
    let m = draw(r, kind.mat);
    let litres = r.pick(kind.litres);
    let wall = r.mm(kind.wall_mm);
    // The body holds most of the capacity; the neck the rest.
    let inner = litres * 1e-3 * r.range((0.9, 0.95));
    let aspect = r.range(BOTTLE_ASPECT);
    let ri = (inner / (2.0 * std::f64::consts::PI * aspect)).cbrt();
    let (radius, height) = (ri + wall, 2.0 * aspect * ri + 2.0 * wall);
    k.part("body", Shape::Cylinder { radius, height }, (0.0, 0.0, height * 0.5), &m, Some(wall));
    let neck_r = (radius * r.range((0.28, 0.45))).max(0.011);
    let neck_h = height * r.range((0.12, 0.3));
    k.part("neck", Shape::Cylinder { radius: neck_r, height: neck_h }, (0.0, 0.0, height + neck_h * 0.5), &m, Some(wall));
    if kind.cap {
        // A screw cap on the neck's top face (closures like PCO 1881: about 30 mm across, 17 mm tall).
        let cap = draw(r, &PP);
        let (cap_r, cap_h) = (neck_r * r.range((1.0, 1.15)), r.range((0.012, 0.025)));
        let z = height + neck_h + cap_h * 0.5;
        k.part("cap", Shape::Cylinder { radius: cap_r, height: cap_h }, (0.0, 0.0, z), &cap, Some(r.mm((1.0, 1.5))));
    }
    a(&format!("{} {} {}", capacity(litres), m.words(), kind.noun))
}

// ---------------------------------------------------------------------------------------------
// Open vessels.

#[derive(Clone, Copy)]
enum SizeBy {
    Diameter,
    Height,
    Millilitres,
    Litres,
}

struct VesselKind {
    noun: &'static str,
    weight: f64,
    radius: (f64, f64),
    /// Height over diameter.
    aspect: (f64, f64),
    mats: &'static [Choice],
    handle: bool,
    size_by: SizeBy,
}

/// Sizes from tableware, garden and household product ranges (mugs of 250-450 ml, 10-20 L
/// buckets); walls as such products are made: glazed ceramic 4-8 mm, terracotta 7-14 mm, cast
/// concrete 15-30 mm, soda-lime glass 3-6 mm, deep-drawn stainless 0.6-1 mm, galvanized buckets
/// 0.5-0.8 mm, moulded PP/HDPE 1.5-3.5 mm (pottery references and manufacturers' specifications).
const VESSELS: &[VesselKind] = &[
    VesselKind {
        noun: "bowl",
        weight: 0.25,
        radius: (0.06, 0.14),
        aspect: (0.3, 0.5),
        mats: &[
            opt(&CERAMIC, Wall::Range(4.0, 7.0), 0.4),
            opt(&GLASS, Wall::Range(3.0, 5.0), 0.2),
            opt(&STAINLESS, Wall::Range(0.6, 1.0), 0.15),
            opt(&PP, Wall::Range(1.5, 2.5), 0.15),
            opt(&WALNUT, Wall::Range(6.0, 10.0), 0.1),
        ],
        handle: false,
        size_by: SizeBy::Diameter,
    },
    VesselKind {
        noun: "mug",
        weight: 0.2,
        radius: (0.036, 0.046),
        aspect: (0.95, 1.3),
        mats: &[
            opt(&CERAMIC, Wall::Range(4.0, 6.0), 0.7),
            opt(&STAINLESS, Wall::Range(0.6, 1.0), 0.15),
            opt(&GLASS, Wall::Range(3.0, 4.5), 0.15),
        ],
        handle: true,
        size_by: SizeBy::Millilitres,
    },
    VesselKind {
        noun: "planter",
        weight: 0.25,
        radius: (0.06, 0.20),
        aspect: (0.7, 1.1),
        mats: &[
            opt(&TERRACOTTA, Wall::Range(7.0, 14.0), 0.4),
            opt(&CERAMIC, Wall::Range(6.0, 10.0), 0.25),
            opt(&CONCRETE, Wall::Range(15.0, 30.0), 0.15),
            opt(&PP, Wall::Range(2.0, 3.5), 0.2),
        ],
        handle: false,
        size_by: SizeBy::Diameter,
    },
    VesselKind {
        noun: "bucket",
        weight: 0.15,
        radius: (0.12, 0.16),
        aspect: (0.8, 1.05),
        mats: &[opt(&HDPE, Wall::Range(1.5, 2.5), 0.5), opt(&PP, Wall::Range(1.5, 2.5), 0.2), opt(&GALVANIZED, Wall::Range(0.5, 0.8), 0.3)],
        handle: false,
        size_by: SizeBy::Litres,
    },
    VesselKind {
        noun: "vase",
        weight: 0.15,
        radius: (0.04, 0.09),
        aspect: (1.5, 3.0),
        mats: &[opt(&GLASS, Wall::Range(3.0, 6.0), 0.5), opt(&CERAMIC, Wall::Range(4.0, 8.0), 0.5)],
        handle: false,
        size_by: SizeBy::Height,
    },
];

fn vessel(r: &mut Rng, k: &mut Kit) -> String {
    let kind = r.weighted(VESSELS, |v| v.weight);
    let choice = r.weighted(kind.mats, |o| o.weight);
    let m = draw(r, choice.mat);
    let radius = r.range(kind.radius);
    let height = 2.0 * radius * r.range(kind.aspect);
    let wall = choice.wall.draw(r);
    let bottom = wall * r.range((1.0, 1.6));
    k.part("body", Shape::Cup { radius, height, wall, bottom }, (0.0, 0.0, height * 0.5), &m, None);
    if kind.handle {
        // A flat box beside a round wall overlaps it or leaves a gap: it stands 0.5 mm off.
        let (hx, hy, hz) = (r.range((0.02, 0.03)), r.range((0.008, 0.014)), height * r.range((0.5, 0.7)));
        k.part("handle", cuboid(hx, hy, hz), (radius + 0.0005 + hx * 0.5, 0.0, height * 0.5), &m, None);
    }
    let inside = std::f64::consts::PI * (radius - wall).powi(2) * (height - bottom) * 1e3;
    let words = m.wood_words();
    match kind.size_by {
        SizeBy::Diameter => a(&format!("{} cm {} {}", cm(2.0 * radius), words, kind.noun)),
        SizeBy::Height => a(&format!("{} cm tall {} {}", cm(height), words, kind.noun)),
        SizeBy::Millilitres => a(&format!("{:.0} ml {} {}", (inside * 100.0).round() * 10.0, words, kind.noun)),
        SizeBy::Litres => a(&format!("{:.0} L {} {}", inside.round().max(1.0), words, kind.noun)),
    }
}

// ---------------------------------------------------------------------------------------------
// Open trays and crates.

/// Trays: serving-tray sizes from retail ranges, 3-7 cm rims. Crates: footprints of the
/// 600 x 400 mm modular container system (ISO 3394: 60 x 40, 40 x 30, 30 x 20 cm), 15-32 cm tall.
/// Solid-wood plates 6-15 mm, plywood 6.5-12 mm, moulded PP 2-4 mm, stainless 0.8-1.2 mm
/// (retail product specifications).
const TRAY_MATS: &[Choice] = &[
    opt(&PINE, Wall::Range(6.0, 12.0), 0.3),
    opt(&OAK, Wall::Range(6.0, 12.0), 0.2),
    opt(&PLYWOOD, Wall::Range(6.5, 9.0), 0.2),
    opt(&STAINLESS, Wall::Range(0.8, 1.2), 0.15),
    opt(&PP, Wall::Range(2.0, 3.0), 0.15),
];
const CRATE_MATS: &[Choice] =
    &[opt(&PINE, Wall::Range(10.0, 15.0), 0.4), opt(&PLYWOOD, Wall::Range(9.0, 12.0), 0.2), opt(&PP, Wall::Range(2.5, 4.0), 0.4)];
const CRATE_FOOTPRINTS: &[(f64, f64)] = &[(0.6, 0.4), (0.4, 0.3), (0.3, 0.2)];

fn tray(r: &mut Rng, k: &mut Kit) -> String {
    let is_crate = r.chance(0.5);
    let choice = r.weighted(if is_crate { CRATE_MATS } else { TRAY_MATS }, |o| o.weight);
    let m = draw(r, choice.mat);
    let (l, w, h) = if is_crate {
        let (l, w) = r.pick(CRATE_FOOTPRINTS);
        (l, w, r.range((0.15, 0.32)))
    } else {
        let (l, w) = (r.range((0.30, 0.55)), r.range((0.20, 0.40)));
        (l.max(w), l.min(w), r.range((0.03, 0.07)))
    };
    let t = choice.wall.draw(r);
    // A bottom plate, two side walls standing on it, front and back walls between them: faces
    // meet, volumes do not.
    let wall_h = h - t;
    let z = t + wall_h * 0.5;
    k.part("bottom", cuboid(l, w, t), (0.0, 0.0, t * 0.5), &m, None);
    for (i, s) in [1.0, -1.0].into_iter().enumerate() {
        k.part(&format!("side_{}", i + 1), cuboid(t, w, wall_h), (s * (l - t) * 0.5, 0.0, z), &m, None);
        k.part(&format!("end_{}", i + 1), cuboid(l - 2.0 * t, t, wall_h), (0.0, s * (w - t) * 0.5, z), &m, None);
    }
    if is_crate {
        a(&format!("{} x {} x {} cm {} crate", cm(l), cm(w), cm(h), m.words()))
    } else {
        a(&format!("{} x {} cm {} tray", cm(l), cm(w), m.wood_words()))
    }
}

// ---------------------------------------------------------------------------------------------
// Solids.

/// The kinds of solid object and how often each is drawn.
const SOLIDS: &[(f64, Builder)] = &[(0.3, kettlebell), (0.25, dumbbell), (0.2, bookend), (0.1, doorstop), (0.15, sphere)];

fn solid(r: &mut Rng, k: &mut Kit) -> String {
    let &(_, build) = r.weighted(SOLIDS, |s| s.0);
    build(r, k)
}

/// Cast iron kettlebells of 4-32 kg are 11-21 cm across the ball (manufacturers' size charts):
/// solid spheres of radius 5-10 cm hold that mass.
const KETTLEBELL_RADIUS: (f64, f64) = (0.05, 0.10);

fn kettlebell(r: &mut Rng, k: &mut Kit) -> String {
    let m = draw(r, &CAST_IRON);
    let radius = r.range(KETTLEBELL_RADIUS);
    k.part("ball", Shape::Sphere { radius }, (0.0, 0.0, radius), &m, None);
    // Two horns rising from the ball and a grip across them. A flat-ended horn on a sphere
    // overlaps it or leaves a gap: its end stands 0.5 mm above the ball's highest point under it.
    let horn_r = radius * r.range((0.16, 0.2));
    let horn_x = radius * r.range((0.5, 0.65));
    let nearest = horn_x - horn_r;
    let bottom = radius + (radius * radius - nearest * nearest).sqrt() + 0.0005;
    let top = 2.0 * radius + radius * r.range((0.35, 0.5));
    for (i, s) in [1.0, -1.0].into_iter().enumerate() {
        let shape = Shape::Cylinder { radius: horn_r, height: top - bottom };
        k.part(&format!("horn_{}", i + 1), shape, (s * horn_x, 0.0, (top + bottom) * 0.5), &m, None);
    }
    let grip = cuboid(2.0 * (horn_x + horn_r), 2.0 * horn_r, 2.0 * horn_r);
    k.part("grip", grip, (0.0, 0.0, top + horn_r), &m, None);
    a(&format!("{} kettlebell, {} cm tall", m.words(), cm(top + 2.0 * horn_r)))
}

/// Fixed dumbbells: handles 25-32 mm thick and 10-15 cm long between the plates; plates 9-20 cm
/// across, 2-5 cm thick (manufacturers' specifications).
fn dumbbell(r: &mut Rng, k: &mut Kit) -> String {
    let bar = draw(r, &CHROME_STEEL);
    let plates = if r.chance(0.6) { draw(r, &CAST_IRON) } else { bar.clone() };
    let (bar_r, bar_l) = (r.range((0.0125, 0.016)), r.range((0.10, 0.15)));
    let (plate_r, plate_t) = (r.range((0.045, 0.10)), r.range((0.02, 0.05)));
    // Along x, resting on the plates; the plates touch the bar's end faces.
    let along_x = (0.0, 90.0, 0.0);
    k.rotated("bar", Shape::Cylinder { radius: bar_r, height: bar_l }, (0.0, 0.0, plate_r), along_x, &bar, None);
    for (i, s) in [1.0, -1.0].into_iter().enumerate() {
        let shape = Shape::Cylinder { radius: plate_r, height: plate_t };
        k.rotated(&format!("plate_{}", i + 1), shape, (s * (bar_l + plate_t) * 0.5, 0.0, plate_r), along_x, &plates, None);
    }
    a(&format!("{} dumbbell, {} cm long", plates.words(), cm(bar_l + 2.0 * plate_t)))
}

/// Bookends: an upright on a base plate, 12-20 cm tall, bases 10-15 cm square (retail ranges).
const BOOKEND_MATS: &[(f64, &MatSpec)] = &[(0.35, &MARBLE), (0.2, &CONCRETE), (0.2, &CAST_IRON), (0.15, &OAK), (0.1, &WALNUT)];

fn bookend(r: &mut Rng, k: &mut Kit) -> String {
    let &(_, spec) = r.weighted(BOOKEND_MATS, |o| o.0);
    let m = draw(r, spec);
    let (w, d, t) = (r.range((0.10, 0.15)), r.range((0.10, 0.15)), r.range((0.008, 0.02)));
    let (tu, h) = (r.range((0.015, 0.03)), r.range((0.12, 0.20)));
    k.part("base", cuboid(w, d, t), (0.0, 0.0, t * 0.5), &m, None);
    k.part("upright", cuboid(w, tu, h), (0.0, -(d - tu) * 0.5, t + h * 0.5), &m, None);
    a(&format!("{} bookend, {} cm tall", m.wood_words(), cm(t + h)))
}

/// Doorstops: cylinders 8-14 cm across, 4-10 cm tall (retail ranges).
const DOORSTOP_MATS: &[(f64, &MatSpec)] = &[(0.5, &CAST_IRON), (0.3, &CONCRETE), (0.2, &MARBLE)];

fn doorstop(r: &mut Rng, k: &mut Kit) -> String {
    let &(_, spec) = r.weighted(DOORSTOP_MATS, |o| o.0);
    let m = draw(r, spec);
    let (radius, height) = (r.range((0.04, 0.07)), r.range((0.04, 0.10)));
    k.part("block", Shape::Cylinder { radius, height }, (0.0, 0.0, height * 0.5), &m, None);
    a(&format!("{} doorstop, {} cm wide", m.words(), cm(2.0 * radius)))
}

/// Glass paperweights 6-9 cm and decorative marble spheres 8-16 cm across (retail ranges).
const SPHERES: &[(f64, &MatSpec, &str, (f64, f64))] =
    &[(0.5, &GLASS, "paperweight", (0.03, 0.045)), (0.5, &MARBLE, "sphere", (0.04, 0.08))];

fn sphere(r: &mut Rng, k: &mut Kit) -> String {
    let (_, spec, noun, radius) = *r.weighted(SPHERES, |o| o.0);
    let m = draw(r, spec);
    let radius = r.range(radius);
    k.part("ball", Shape::Sphere { radius }, (0.0, 0.0, radius), &m, None);
    a(&format!("{} cm {} {}", cm(2.0 * radius), m.words(), noun))
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::{families, generate};
    use super::*;
    use crate::synth::Object;
    use crate::synth::desc::{Part, SynthScene};
    use crate::synth::shapes::rotation_xyz_deg;
    use glam::{DMat3, DVec3};

    #[test]
    fn every_family_appears_and_every_object_builds() {
        let g = generate(1, 200);
        let total: f64 = families().iter().map(|f| f.1).sum();
        assert!((total - 1.0).abs() < 1e-12);
        for (family, _) in families() {
            assert!(g.iter().any(|o| o.family == family), "no {family} in 200 objects");
        }
        let mut names = std::collections::BTreeSet::new();
        let mut masses = Vec::new();
        for o in &g {
            let d = &o.desc;
            assert!(d.name.chars().all(|c| c.is_ascii_alphanumeric()) && names.insert(d.name.clone()), "{}", d.name);
            assert!(!d.description.contains("kg"), "{}", d.description);
            assert!(d.description.starts_with("a ") || d.description.starts_with("an "), "{}", d.description);
            let obj = Object::build(d.clone(), Path::new(".")).unwrap_or_else(|e| panic!("{}: {e}", d.name));
            let mass = obj.mass();
            assert!(mass.is_finite() && mass > 0.0, "{}: {mass}", d.name);
            masses.push(mass);
        }
        let (lo, hi) = masses.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), m| (lo.min(*m), hi.max(*m)));
        assert!(lo <= 0.05 && hi >= 20.0, "masses {lo} .. {hi} kg");
    }

    /// Whether a local point lies in a part's material deeper than `eps` (a shell: between its
    /// outer and inner surfaces).
    fn inside(shape: &Shape, wall: Option<f64>, p: DVec3, eps: f64) -> bool {
        match *shape {
            Shape::Box { size } => {
                let h = DVec3::new(size.0, size.1, size.2) * 0.5;
                let q = p.abs();
                let outer = q.x < h.x - eps && q.y < h.y - eps && q.z < h.z - eps;
                outer && wall.is_none_or(|w| q.x > h.x - w + eps || q.y > h.y - w + eps || q.z > h.z - w + eps)
            }
            Shape::Cylinder { radius, height } => {
                let (rho, z, hh) = (p.truncate().length(), p.z.abs(), height * 0.5);
                let outer = rho < radius - eps && z < hh - eps;
                outer && wall.is_none_or(|w| rho > radius - w + eps || z > hh - w + eps)
            }
            Shape::Sphere { radius } => {
                let l = p.length();
                l < radius - eps && wall.is_none_or(|w| l > radius - w + eps)
            }
            Shape::Cup { radius, height, wall: cw, bottom } => {
                let (rho, hh) = (p.truncate().length(), height * 0.5);
                rho < radius - eps && p.z.abs() < hh - eps && (rho > radius - cw + eps || p.z < -hh + bottom - eps)
            }
            Shape::Mesh { .. } => false,
        }
    }

    fn half_extent(shape: &Shape) -> DVec3 {
        match *shape {
            Shape::Box { size } => DVec3::new(size.0, size.1, size.2) * 0.5,
            Shape::Cylinder { radius, height } | Shape::Cup { radius, height, .. } => DVec3::new(radius, radius, height * 0.5),
            Shape::Sphere { radius } => DVec3::splat(radius),
            Shape::Mesh { .. } => DVec3::ZERO,
        }
    }

    fn world_box(rot: DMat3, pos: DVec3, half: DVec3) -> (DVec3, DVec3) {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            );
            let w = rot * c + pos;
            lo = lo.min(w);
            hi = hi.max(w);
        }
        (lo, hi)
    }

    /// Pairs of parts with a point deeper than 1 um inside both: points are drawn where the two
    /// parts' world boxes meet (so touching faces are probed right at the face).
    fn overlaps(desc: &SynthScene, samples: usize) -> Vec<String> {
        let placed: Vec<(&Part, DMat3, DVec3)> = desc
            .parts
            .iter()
            .map(|p| (p, rotation_xyz_deg(p.rotation_deg), DVec3::new(p.position.0, p.position.1, p.position.2)))
            .collect();
        let mut r = Rng::new(0, desc.parts.len(), 99);
        let mut found = Vec::new();
        for (i, (a, ra, pa)) in placed.iter().enumerate() {
            for (b, rb, pb) in &placed[i + 1..] {
                let (alo, ahi) = world_box(*ra, *pa, half_extent(&a.shape));
                let (blo, bhi) = world_box(*rb, *pb, half_extent(&b.shape));
                let (lo, hi) = (alo.max(blo), ahi.min(bhi));
                if lo.cmpgt(hi).any() {
                    continue;
                }
                let hit = (0..samples).any(|_| {
                    let w = DVec3::new(r.range((lo.x, hi.x)), r.range((lo.y, hi.y)), r.range((lo.z, hi.z)));
                    inside(&a.shape, a.wall, ra.transpose() * (w - *pa), 1e-6) && inside(&b.shape, b.wall, rb.transpose() * (w - *pb), 1e-6)
                });
                if hit {
                    found.push(format!("{}: `{}` and `{}`", desc.name, a.name, b.name));
                }
            }
        }
        found
    }

    #[test]
    fn parts_do_not_overlap() {
        // The check finds an overlap of 1 mm, and none where faces touch.
        let m = draw(&mut Rng::new(0, 0, 0), &OAK);
        let mut k = Kit::default();
        k.part("a", cuboid(0.1, 0.1, 0.1), (0.0, 0.0, 0.05), &m, None);
        k.part("b", cuboid(0.1, 0.1, 0.1), (0.0, 0.0, 0.149), &m, None);
        k.part("c", cuboid(0.1, 0.1, 0.1), (0.1, 0.0, 0.05), &m, None);
        let desc =
            SynthScene { name: "probe".into(), description: String::new(), materials: k.materials, parts: k.parts, surroundings: None };
        assert_eq!(overlaps(&desc, 4000), vec!["probe: `a` and `b`".to_string()]);
        let found: Vec<String> = generate(1, 200).iter().flat_map(|g| overlaps(&g.desc, 4000)).collect();
        assert!(found.is_empty(), "overlapping parts:\n{}", found.join("\n"));
    }
}
