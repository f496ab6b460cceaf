//! Furniture families: shelves, tables, stools and benches, chairs, cabinets, ottomans.
//! Dimensions after ergonomic handbooks (Panero & Zelnik, Human Dimension & Interior Space,
//! 1979) and ANSI/BIFMA X5.1 / X5.5 product geometry, with sizes from retail ranges.

use super::Rng;
use super::assembly::{Kit, a, cm, cuboid};
use super::catalogue::{
    BEECH, BOARD_MM, Choice, Drawn, FABRIC, FOAM, HARDBOARD, Look, MDF, MatSpec, OAK, PARTICLEBOARD, PINE, PLYWOOD, PP, STAINLESS, STEEL,
    TABLE_GLASS, TABLE_GLASS_MM, TOP_BOARD_MM, TUBE_RADIUS, TUBE_WALL_MM, WALNUT, Wall, draw, draw_or_same, opt,
};
use crate::synth::desc::Shape;

/// Legs: their material, size (a square leg's side or a tube's radius), tube wall if any, and
/// half-width (for insets).
struct Legs {
    m: Drawn,
    size: f64,
    tube: Option<f64>,
    half: f64,
}

/// Legs of `wood` (side drawn from `side`) or, with probability `metal`, of steel tube.
fn draw_legs(r: &mut Rng, wood: &Drawn, side: (f64, f64), metal: f64) -> Legs {
    if r.chance(metal) {
        let m = if r.chance(0.5) { draw_or_same(r, &STEEL, wood) } else { draw_or_same(r, &STAINLESS, wood) };
        let radius = r.range(TUBE_RADIUS);
        Legs { m, size: radius, tube: Some(r.mm(TUBE_WALL_MM)), half: radius }
    } else {
        let s = r.range(side);
        Legs { m: wood.clone(), size: s, tube: None, half: s * 0.5 }
    }
}

/// Four legs under the corners of a `w` x `d` top whose underside is at `under`, `inset` in from
/// the edges.
fn four_legs(k: &mut Kit, w: f64, d: f64, under: f64, inset: f64, legs: &Legs) {
    let (x, y) = (w * 0.5 - inset - legs.half, d * 0.5 - inset - legs.half);
    for (i, (sx, sy)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].into_iter().enumerate() {
        k.leg(&format!("leg_{}", i + 1), (sx * x, sy * y), under, legs.size, &legs.m, legs.tube);
    }
}

/// Case-furniture boards (shelves, cabinets): solid wood panels and sheet goods.
const CASE_MATS: &[Choice] = &[
    opt(&PINE, Wall::Stock(BOARD_MM), 0.2),
    opt(&OAK, Wall::Stock(BOARD_MM), 0.15),
    opt(&WALNUT, Wall::Stock(BOARD_MM), 0.05),
    opt(&MDF, Wall::Stock(BOARD_MM), 0.25),
    opt(&PARTICLEBOARD, Wall::Stock(BOARD_MM), 0.2),
    opt(&PLYWOOD, Wall::Stock(BOARD_MM), 0.15),
];

/// Bookcases: a shelf pitch of 22-38 cm (books are 18-30 cm tall), 40-100 cm wide, 22-40 cm deep.
pub(super) fn shelf(r: &mut Rng, k: &mut Kit) -> String {
    let choice = r.weighted(CASE_MATS, |o| o.weight);
    let m = draw(r, choice.mat);
    let t = choice.wall.draw(r);
    let n = r.int(3, 5);
    let pitch = r.range((0.22, 0.38));
    let (w, d) = (r.range((0.40, 1.00)), r.range((0.22, 0.40)));
    let h = (n - 1) as f64 * pitch + t;
    for (i, s) in [1.0, -1.0].into_iter().enumerate() {
        k.part(&format!("side_{}", i + 1), cuboid(t, d, h), (s * (w - t) * 0.5, 0.0, h * 0.5), &m, None);
    }
    for i in 0..n {
        k.part(&format!("shelf_{}", i + 1), cuboid(w - 2.0 * t, d, t), (0.0, 0.0, t * 0.5 + i as f64 * pitch), &m, None);
    }
    if r.chance(0.6) {
        // A hardboard back on the rear faces of the sides and shelves.
        let back = draw(r, &HARDBOARD);
        let b = r.mm((3.0, 6.0));
        k.part("back", cuboid(w, b, h), (0.0, -(d + b) * 0.5, h * 0.5), &back, None);
    }
    let noun = if h >= 1.0 { "bookcase" } else { "shelf" };
    a(&format!("{n}-shelf {} {noun}, {} cm tall", m.words(), cm(h)))
}

struct TableKind {
    noun: &'static str,
    weight: f64,
    height: (f64, f64),
    width: (f64, f64),
    depth: (f64, f64),
    glass: f64,
}

/// Heights: dining tables and desks 70-76 cm, coffee tables 38-48 cm, side tables 45-62 cm.
const TABLES: &[TableKind] = &[
    TableKind { noun: "dining table", weight: 0.3, height: (0.72, 0.76), width: (1.2, 1.8), depth: (0.75, 0.95), glass: 0.0 },
    TableKind { noun: "desk", weight: 0.25, height: (0.70, 0.76), width: (1.0, 1.6), depth: (0.6, 0.8), glass: 0.0 },
    TableKind { noun: "coffee table", weight: 0.25, height: (0.38, 0.48), width: (0.8, 1.3), depth: (0.45, 0.75), glass: 0.3 },
    TableKind { noun: "side table", weight: 0.2, height: (0.45, 0.62), width: (0.4, 0.6), depth: (0.35, 0.55), glass: 0.2 },
];
/// Table tops: glued solid-wood panels 20-40 mm, sheet goods of the thicker stock sizes.
const TOP_MATS: &[Choice] = &[
    opt(&PINE, Wall::Range(20.0, 40.0), 0.2),
    opt(&OAK, Wall::Range(20.0, 40.0), 0.25),
    opt(&WALNUT, Wall::Range(20.0, 40.0), 0.1),
    opt(&BEECH, Wall::Range(20.0, 40.0), 0.1),
    opt(&MDF, Wall::Stock(TOP_BOARD_MM), 0.2),
    opt(&PARTICLEBOARD, Wall::Stock(TOP_BOARD_MM), 0.15),
];
/// Woods for legs under sheet-goods tops.
const LEG_WOODS: &[&MatSpec] = &[&BEECH, &PINE, &OAK];

/// Legs of the same wood as a solid-wood part, else of one of [`LEG_WOODS`].
fn leg_wood(r: &mut Rng, top: &Drawn) -> Drawn {
    match top.spec.look {
        Look::Wood { .. } if top.spec.key != PLYWOOD.key => top.clone(),
        _ => {
            let spec = r.pick(LEG_WOODS);
            draw_or_same(r, spec, top)
        }
    }
}

pub(super) fn table(r: &mut Rng, k: &mut Kit) -> String {
    let kind = r.weighted(TABLES, |t| t.weight);
    let (top, t) = if r.chance(kind.glass) {
        (draw(r, &TABLE_GLASS), Wall::Stock(TABLE_GLASS_MM).draw(r))
    } else {
        let choice = r.weighted(TOP_MATS, |o| o.weight);
        let m = draw(r, choice.mat);
        (m, choice.wall.draw(r))
    };
    let (h, mut w, mut d) = (r.range(kind.height), r.range(kind.width), r.range(kind.depth));
    if d > w {
        std::mem::swap(&mut w, &mut d);
    }
    k.part("top", cuboid(w, d, t), (0.0, 0.0, h - t * 0.5), &top, None);
    let wood = leg_wood(r, &top);
    let metal = if top.spec.key == TABLE_GLASS.key { 1.0 } else { 0.35 };
    let legs = draw_legs(r, &wood, (0.035, 0.065), metal);
    let inset = r.range((0.02, 0.08)).min(0.1 * d);
    four_legs(k, w, d, h - t, inset, &legs);
    let with = if legs.m.spec.key == top.spec.key { String::new() } else { format!(" with {} legs", legs.m.words()) };
    a(&format!("{} x {} cm {} {}{with}", cm(w), cm(d), top.words(), kind.noun))
}

/// Seats: chair and stool seat heights 43-48 cm, counter and bar stools 63-78 cm, benches 42-48
/// cm; seats 30-40 cm across; 22-45 mm solid-wood seat boards.
const SEAT_WOODS: &[Choice] = &[
    opt(&PINE, Wall::Range(22.0, 45.0), 0.3),
    opt(&OAK, Wall::Range(22.0, 45.0), 0.3),
    opt(&BEECH, Wall::Range(22.0, 45.0), 0.25),
    opt(&WALNUT, Wall::Range(22.0, 45.0), 0.15),
];

pub(super) fn stool(r: &mut Rng, k: &mut Kit) -> String {
    let choice = r.weighted(SEAT_WOODS, |o| o.weight);
    let seat = draw(r, choice.mat);
    let t = choice.wall.draw(r);
    let legs = draw_legs(r, &seat, (0.03, 0.05), 0.35);
    let leg_words = if legs.m.spec.key == seat.spec.key { String::new() } else { format!(" with {} legs", legs.m.words()) };
    if r.chance(0.4) {
        let (h, l, d) = (r.range((0.42, 0.48)), r.range((0.8, 1.6)), r.range((0.28, 0.40)));
        k.part("seat", cuboid(l, d, t), (0.0, 0.0, h - t * 0.5), &seat, None);
        four_legs(k, l, d, h - t, r.range((0.03, 0.08)), &legs);
        return a(&format!("{} cm {} bench{leg_words}", cm(l), seat.words()));
    }
    let (noun, h) = if r.chance(0.6) { ("stool", r.range((0.43, 0.48))) } else { ("bar stool", r.range((0.63, 0.78))) };
    let under = h - t;
    let inset = r.range((0.01, 0.03));
    if r.chance(0.6) {
        let radius = r.range((0.15, 0.19));
        k.part("seat", Shape::Cylinder { radius, height: t }, (0.0, 0.0, h - t * 0.5), &seat, None);
        // Three or four legs on a circle; a square leg's corner stays under the seat.
        let n = r.int(3, 4);
        let rho = radius - inset - legs.half * std::f64::consts::SQRT_2;
        for i in 0..n {
            let angle = std::f64::consts::TAU * i as f64 / n as f64 + std::f64::consts::FRAC_PI_4;
            k.leg(&format!("leg_{}", i + 1), (rho * angle.cos(), rho * angle.sin()), under, legs.size, &legs.m, legs.tube);
        }
        a(&format!("round {} {noun}{leg_words}, {} cm tall", seat.words(), cm(h)))
    } else {
        let side = r.range((0.28, 0.38));
        k.part("seat", cuboid(side, side, t), (0.0, 0.0, h - t * 0.5), &seat, None);
        four_legs(k, side, side, under, inset, &legs);
        a(&format!("{} {noun}{leg_words}, {} cm tall", seat.words(), cm(h)))
    }
}

/// Chairs: seat height 40-48 cm, seat 40-50 cm wide and 38-46 cm deep, back rest 30-50 cm above
/// the seat. Seats of solid wood (18-30 mm), plywood or moulded PP (4-6 mm, on steel legs).
const CHAIR_MATS: &[Choice] = &[
    opt(&OAK, Wall::Range(18.0, 30.0), 0.25),
    opt(&BEECH, Wall::Range(18.0, 30.0), 0.25),
    opt(&PINE, Wall::Range(18.0, 30.0), 0.15),
    opt(&WALNUT, Wall::Range(18.0, 30.0), 0.05),
    opt(&PLYWOOD, Wall::Stock(BOARD_MM), 0.15),
    opt(&PP, Wall::Range(4.0, 6.0), 0.15),
];

pub(super) fn chair(r: &mut Rng, k: &mut Kit) -> String {
    let choice = r.weighted(CHAIR_MATS, |o| o.weight);
    let seat = draw(r, choice.mat);
    let t = choice.wall.draw(r);
    let (h, w, d) = (r.range((0.40, 0.48)), r.range((0.40, 0.50)), r.range((0.38, 0.46)));
    k.part("seat", cuboid(w, d, t), (0.0, 0.0, h - t * 0.5), &seat, None);
    // The back board stands on the seat's rear edge.
    let tb = if seat.spec.key == PP.key { t } else { r.range((0.015, 0.025)) };
    let hb = r.range((0.30, 0.50));
    k.part("back", cuboid(w, tb, hb), (0.0, -(d - tb) * 0.5, h + hb * 0.5), &seat, None);
    let metal = if seat.spec.key == PP.key { 1.0 } else { 0.3 };
    let wood = leg_wood(r, &seat);
    let legs = draw_legs(r, &wood, (0.03, 0.045), metal);
    four_legs(k, w, d, h - t, r.range((0.0, 0.02)), &legs);
    let mut with = Vec::new();
    if legs.m.spec.key != seat.spec.key {
        with.push(format!("{} legs", legs.m.words()));
    }
    if r.chance(0.35) {
        // A foam cushion on the seat in front of the back, clear of it by 5 mm.
        let cushion = draw(r, &FOAM);
        let c = r.range((0.03, 0.06));
        let (front, rear) = (d * 0.5 - 0.015, -d * 0.5 + tb + 0.005);
        k.part("cushion", cuboid(w - 0.02, front - rear, c), (0.0, (front + rear) * 0.5, h + c * 0.5), &cushion, None);
        with.push(format!("a {} seat cushion", cushion.words()));
    }
    let with = if with.is_empty() { String::new() } else { format!(" with {}", with.join(" and ")) };
    a(&format!("{} chair{with}", seat.words()))
}

/// Cabinets: 40-100 cm wide, 35-55 cm deep, 50-100 cm tall bodies on 5-15 cm legs.
pub(super) fn cabinet(r: &mut Rng, k: &mut Kit) -> String {
    let choice = r.weighted(CASE_MATS, |o| o.weight);
    let m = draw(r, choice.mat);
    let t = choice.wall.draw(r);
    let (w, d, h, leg_h) = (r.range((0.40, 1.00)), r.range((0.35, 0.55)), r.range((0.50, 1.00)), r.range((0.05, 0.15)));
    k.part("body", cuboid(w, d, h), (0.0, 0.0, leg_h + h * 0.5), &m, Some(t));
    let wood = leg_wood(r, &m);
    let legs = draw_legs(r, &wood, (0.03, 0.05), 0.4);
    four_legs(k, w, d, leg_h, r.range((0.01, 0.04)), &legs);
    a(&format!("{} cabinet, {} cm wide and {} cm tall", m.words(), cm(w), cm(leg_h + h)))
}

/// Ottomans and poufs: seat height 35-46 cm, 35-60 cm across; a fabric cover 0.8-1.5 mm thick
/// over a foam core on a board frame.
pub(super) fn ottoman(r: &mut Rng, k: &mut Kit) -> String {
    let cover = draw(r, &FABRIC);
    let core = draw(r, &FOAM);
    let frame = if r.chance(0.5) { draw(r, &PINE) } else { draw(r, &PLYWOOD) };
    let w = r.mm((0.8, 1.5));
    let f = Wall::Stock(BOARD_MM).draw(r);
    let h = r.range((0.35, 0.46));
    // The frame and core fill the cover's cavity (0.5 mm clear at the sides).
    let (cavity_lo, cavity_h) = (w, h - 2.0 * w);
    if r.chance(0.4) {
        let radius = r.range((0.18, 0.28));
        let inner = radius - w - 0.0005;
        k.part("cover", Shape::Cylinder { radius, height: h }, (0.0, 0.0, h * 0.5), &cover, Some(w));
        k.part("frame", Shape::Cylinder { radius: inner, height: f }, (0.0, 0.0, cavity_lo + f * 0.5), &frame, None);
        let core_h = cavity_h - f;
        k.part("core", Shape::Cylinder { radius: inner, height: core_h }, (0.0, 0.0, cavity_lo + f + core_h * 0.5), &core, None);
        a(&format!("round {} pouf, {} cm across", cover.words(), cm(2.0 * radius)))
    } else {
        let side = r.range((0.35, 0.60));
        let inner = side - 2.0 * w - 0.001;
        k.part("cover", cuboid(side, side, h), (0.0, 0.0, h * 0.5), &cover, Some(w));
        k.part("frame", cuboid(inner, inner, f), (0.0, 0.0, cavity_lo + f * 0.5), &frame, None);
        let core_h = cavity_h - f;
        k.part("core", cuboid(inner, inner, core_h), (0.0, 0.0, cavity_lo + f + core_h * 0.5), &core, None);
        a(&format!("{} ottoman, {} cm wide", cover.words(), cm(side)))
    }
}
