//! The benchmark's tables: materials (density ranges and looks), colours, and the wall and
//! board thicknesses materials come in, each with its source. They are the benchmark's
//! definition: any change here changes the objects drawn, so bump [`super::GENERATOR_VERSION`].
//! No value comes from the materials knowledge base the method reads.

use super::Rng;
use crate::synth::desc::{Material, Texture};

pub(super) type Rgb = (f64, f64, f64);

/// A colour a material comes in, and how a catalogue names it ("" where it goes unsaid, as for
/// bare metal or wood).
#[derive(Clone, Copy)]
pub(super) struct Colour {
    name: &'static str,
    rgb: Rgb,
}

const fn col(name: &'static str, r: f64, g: f64, b: f64) -> Colour {
    Colour { name, rgb: (r, g, b) }
}

/// How a material looks: its texture kind and the colours it comes in.
#[derive(Clone, Copy)]
pub(super) enum Look {
    /// Growth rings between a light and a dark tone.
    Wood {
        light: Rgb,
        dark: Rgb,
    },
    /// Brushed metal.
    Metal(&'static [Colour]),
    /// Smooth and shiny: plastics, glass, paint.
    Shiny(&'static [Colour]),
    /// Matte: ceramic, stone, boards, cardboard.
    Matte(&'static [Colour]),
    Fabric(&'static [Colour]),
}

/// A material: its key in descriptions (and the truth), its catalogue word, its density range
/// (kg/m^3; each object draws one true value inside it) and its look.
pub(super) struct MatSpec {
    pub(super) key: &'static str,
    pub(super) word: &'static str,
    pub(super) density: (f64, f64),
    pub(super) look: Look,
}

const PAINT: &[Colour] = &[
    col("red", 0.75, 0.12, 0.1),
    col("black", 0.09, 0.09, 0.1),
    col("grey", 0.45, 0.46, 0.48),
    col("blue", 0.14, 0.3, 0.62),
    col("green", 0.18, 0.45, 0.24),
    col("white", 0.9, 0.9, 0.88),
    col("yellow", 0.88, 0.72, 0.12),
];
const PLASTIC_COLOURS: &[Colour] = &[
    col("red", 0.78, 0.14, 0.12),
    col("black", 0.1, 0.1, 0.11),
    col("grey", 0.5, 0.51, 0.53),
    col("blue", 0.16, 0.34, 0.7),
    col("green", 0.2, 0.55, 0.3),
    col("white", 0.92, 0.92, 0.9),
    col("clear", 0.84, 0.87, 0.88),
];
const BARE_STEEL: &[Colour] = &[col("", 0.78, 0.79, 0.8), col("", 0.72, 0.73, 0.75)];
const BARE_ALUMINIUM: &[Colour] = &[col("", 0.83, 0.84, 0.86)];
const CHROME: &[Colour] = &[col("", 0.88, 0.89, 0.9)];
const ZINC: &[Colour] = &[col("", 0.66, 0.68, 0.7)];
const IRON: &[Colour] = &[col("", 0.16, 0.16, 0.17), col("", 0.24, 0.24, 0.25)];
const GLASS_COLOURS: &[Colour] =
    &[col("clear", 0.82, 0.88, 0.88), col("green", 0.16, 0.44, 0.22), col("amber", 0.5, 0.28, 0.08), col("blue", 0.2, 0.34, 0.6)];
const TABLE_GLASS_COLOURS: &[Colour] = &[col("clear", 0.8, 0.87, 0.86), col("smoked", 0.3, 0.31, 0.33)];
const GLAZE: &[Colour] = &[
    col("white", 0.93, 0.92, 0.9),
    col("cream", 0.93, 0.89, 0.78),
    col("blue", 0.2, 0.32, 0.6),
    col("black", 0.1, 0.1, 0.11),
    col("grey", 0.55, 0.56, 0.57),
    col("green", 0.42, 0.56, 0.45),
];
const TERRACOTTA_COLOURS: &[Colour] = &[col("", 0.72, 0.36, 0.22), col("", 0.65, 0.32, 0.2)];
const CONCRETE_COLOURS: &[Colour] = &[col("", 0.6, 0.6, 0.58), col("", 0.5, 0.5, 0.49)];
const MARBLE_COLOURS: &[Colour] = &[col("white", 0.9, 0.9, 0.88), col("grey", 0.62, 0.62, 0.64), col("black", 0.12, 0.12, 0.13)];
const KRAFT: &[Colour] = &[col("", 0.68, 0.53, 0.36), col("", 0.62, 0.47, 0.3), col("white", 0.9, 0.9, 0.87)];
const UPHOLSTERY: &[Colour] = &[
    col("grey", 0.5, 0.5, 0.52),
    col("blue", 0.2, 0.28, 0.5),
    col("green", 0.25, 0.4, 0.3),
    col("beige", 0.78, 0.7, 0.58),
    col("black", 0.1, 0.1, 0.11),
    col("red", 0.6, 0.15, 0.15),
];
const BOARD_FINISH: &[Colour] =
    &[col("white", 0.92, 0.92, 0.9), col("black", 0.1, 0.1, 0.11), col("grey", 0.5, 0.5, 0.52), col("", 0.66, 0.52, 0.36)];

// Metals. Densities as tabulated in the ASM Handbook (Vol. 1 for irons and steels, Vol. 2 for
// aluminium alloys) and in producers' datasheets.

/// Austenitic and ferritic stainless sheet: 430 7.75, 304 7.90-8.00 g/cm^3.
pub(super) const STAINLESS: MatSpec =
    MatSpec { key: "stainless_steel", word: "stainless steel", density: (7750.0, 8000.0), look: Look::Metal(BARE_STEEL) };
/// Painted low-carbon sheet and tube: 7.85-7.87 g/cm^3.
pub(super) const STEEL: MatSpec = MatSpec { key: "steel", word: "steel", density: (7850.0, 7870.0), look: Look::Shiny(PAINT) };
/// Chrome-plated carbon steel (the plating is too thin to count).
pub(super) const CHROME_STEEL: MatSpec =
    MatSpec { key: "chrome_steel", word: "chrome-plated steel", density: (7850.0, 7870.0), look: Look::Metal(CHROME) };
/// Hot-dip galvanized sheet (zinc 7.14 g/cm^3, tens of micrometres: the steel's density).
pub(super) const GALVANIZED: MatSpec =
    MatSpec { key: "galvanized_steel", word: "galvanized steel", density: (7840.0, 7870.0), look: Look::Metal(ZINC) };
/// Wrought sheet alloys 1100, 3003, 5052, 6061: 2.68-2.73 g/cm^3.
pub(super) const ALUMINIUM: MatSpec =
    MatSpec { key: "aluminium", word: "aluminum", density: (2680.0, 2730.0), look: Look::Metal(BARE_ALUMINIUM) };
/// Grey iron classes 20-60: 7.05-7.30 g/cm^3.
pub(super) const CAST_IRON: MatSpec = MatSpec { key: "cast_iron", word: "cast iron", density: (7050.0, 7300.0), look: Look::Metal(IRON) };

// Polymers. Manufacturers' datasheets (ISO 1183 densities) and PlasticsEurope's material pages.

/// PP homopolymer and copolymer: 0.895-0.910 g/cm^3.
pub(super) const PP: MatSpec =
    MatSpec { key: "polypropylene", word: "polypropylene", density: (895.0, 910.0), look: Look::Shiny(PLASTIC_COLOURS) };
/// HDPE: 0.941-0.965 g/cm^3 (ASTM D4976's high-density classes).
pub(super) const HDPE: MatSpec = MatSpec { key: "hdpe", word: "HDPE plastic", density: (941.0, 965.0), look: Look::Shiny(PLASTIC_COLOURS) };
/// Bottle-grade PET, stretch-blown (partly crystalline): 1.33-1.39 g/cm^3.
pub(super) const PET: MatSpec = MatSpec { key: "pet", word: "PET plastic", density: (1330.0, 1390.0), look: Look::Shiny(PLASTIC_COLOURS) };
/// General-purpose ABS: 1.03-1.07 g/cm^3.
pub(super) const ABS: MatSpec = MatSpec { key: "abs", word: "ABS plastic", density: (1030.0, 1070.0), look: Look::Shiny(PLASTIC_COLOURS) };
/// Flexible polyurethane foam grades, 1.2-3 lb/ft^3 (Polyurethane Foam Association grade
/// tables): 19-48 kg/m^3.
pub(super) const FOAM: MatSpec = MatSpec { key: "foam", word: "foam", density: (20.0, 48.0), look: Look::Fabric(UPHOLSTERY) };
/// Upholstery fabric: 250-500 g/m^2 over 0.6-1.0 mm (upholstery suppliers' specifications),
/// as bulk density.
pub(super) const FABRIC: MatSpec = MatSpec { key: "fabric", word: "fabric", density: (350.0, 550.0), look: Look::Fabric(UPHOLSTERY) };

// Glass, ceramics, stone. CRC Handbook of Chemistry and Physics density tables, container-glass
// makers' data, ASM Engineered Materials Handbook Vol. 4 (Ceramics and Glasses), ASTM standards.

/// Soda-lime container and float glass: 2.46-2.53 g/cm^3.
pub(super) const GLASS: MatSpec = MatSpec { key: "glass", word: "glass", density: (2460.0, 2530.0), look: Look::Shiny(GLASS_COLOURS) };
/// Tempered soda-lime float glass for table tops (EN 12150): the same density.
pub(super) const TABLE_GLASS: MatSpec =
    MatSpec { key: "tempered_glass", word: "tempered glass", density: (2480.0, 2530.0), look: Look::Shiny(TABLE_GLASS_COLOURS) };
/// Glazed stoneware and porcelain tableware: 2.2-2.45 g/cm^3 (vitrified bodies).
pub(super) const CERAMIC: MatSpec = MatSpec { key: "ceramic", word: "ceramic", density: (2200.0, 2450.0), look: Look::Matte(GLAZE) };
/// Fired earthenware, porous: bulk 1.7-2.0 g/cm^3.
pub(super) const TERRACOTTA: MatSpec =
    MatSpec { key: "terracotta", word: "terracotta", density: (1700.0, 2000.0), look: Look::Matte(TERRACOTTA_COLOURS) };
/// Normal-weight concrete, 2240-2400 kg/m^3 (ACI 318 / ASTM C138 unit weight).
pub(super) const CONCRETE: MatSpec =
    MatSpec { key: "concrete", word: "concrete", density: (2240.0, 2400.0), look: Look::Matte(CONCRETE_COLOURS) };
/// Calcite marble: at least 2595 kg/m^3 (ASTM C503), up to about 2.75 g/cm^3 (CRC).
pub(super) const MARBLE: MatSpec = MatSpec { key: "marble", word: "marble", density: (2600.0, 2750.0), look: Look::Matte(MARBLE_COLOURS) };

// Paper and wood. Woods: USDA Forest Products Laboratory, Wood Handbook (FPL-GTR-282, 2021),
// table 5-3: specific gravity at 12% moisture content on oven-dry mass, times 1.12 for the
// water's mass. Panels: the ANSI A208.1/A208.2 grade tables and manufacturers' datasheets.

/// Corrugated board as bulk density: 400-700 g/m^2 combined board over a 3-5 mm caliper
/// (board makers' grade tables): 120-200 kg/m^3.
pub(super) const CARDBOARD: MatSpec = MatSpec { key: "cardboard", word: "cardboard", density: (120.0, 200.0), look: Look::Matte(KRAFT) };
/// Northern red oak SG 0.63 (706), southern red oak 0.59 (661), white oak 0.68 (762 kg/m^3).
pub(super) const OAK: MatSpec =
    MatSpec { key: "oak", word: "oak", density: (660.0, 765.0), look: Look::Wood { light: (0.78, 0.6, 0.4), dark: (0.55, 0.38, 0.22) } };
/// Eastern white pine SG 0.35 (392), ponderosa 0.40 (448), loblolly 0.51 (571 kg/m^3).
pub(super) const PINE: MatSpec =
    MatSpec { key: "pine", word: "pine", density: (390.0, 575.0), look: Look::Wood { light: (0.88, 0.74, 0.52), dark: (0.7, 0.52, 0.32) } };
/// American beech SG 0.64 (717 kg/m^3); European beech is tabulated at about 0.62-0.66.
pub(super) const BEECH: MatSpec = MatSpec {
    key: "beech",
    word: "beech",
    density: (690.0, 740.0),
    look: Look::Wood { light: (0.85, 0.68, 0.5), dark: (0.72, 0.52, 0.36) },
};
/// Black walnut SG 0.55 (616 kg/m^3).
pub(super) const WALNUT: MatSpec = MatSpec {
    key: "walnut",
    word: "walnut",
    density: (590.0, 640.0),
    look: Look::Wood { light: (0.45, 0.3, 0.2), dark: (0.28, 0.17, 0.1) },
};
/// Birch plywood: 630-720 kg/m^3 (plywood mills' datasheets, EN 636 panels).
pub(super) const PLYWOOD: MatSpec = MatSpec {
    key: "birch_plywood",
    word: "plywood",
    density: (630.0, 720.0),
    look: Look::Wood { light: (0.9, 0.82, 0.66), dark: (0.78, 0.66, 0.48) },
};
/// MDF: 650-800 kg/m^3 (ANSI A208.2 grades; manufacturers' datasheets).
pub(super) const MDF: MatSpec = MatSpec { key: "mdf", word: "MDF", density: (650.0, 800.0), look: Look::Matte(BOARD_FINISH) };
/// Particleboard, M grades: 640-750 kg/m^3 (ANSI A208.1).
pub(super) const PARTICLEBOARD: MatSpec =
    MatSpec { key: "particleboard", word: "particleboard", density: (640.0, 750.0), look: Look::Matte(BOARD_FINISH) };
/// Hardboard back panels: at least 900 kg/m^3 (EN 622-2), up to about 1050.
pub(super) const HARDBOARD: MatSpec = MatSpec { key: "hardboard", word: "hardboard", density: (900.0, 1050.0), look: Look::Matte(KRAFT) };

/// A material drawn for one object: one true density, one texture, one colour.
#[derive(Clone)]
pub(super) struct Drawn {
    pub(super) spec: &'static MatSpec,
    colour: &'static str,
    pub(super) material: Material,
    pub(super) texture: Texture,
}

impl Drawn {
    /// The colour and material words, as a catalogue names them ("red polypropylene", "oak").
    pub(super) fn words(&self) -> String {
        if self.colour.is_empty() { self.spec.word.to_string() } else { format!("{} {}", self.colour, self.spec.word) }
    }

    /// As [`Drawn::words`], with "wood" after a solid wood ("pine wood").
    pub(super) fn wood_words(&self) -> String {
        match self.spec.look {
            Look::Wood { .. } if self.spec.key != PLYWOOD.key => format!("{} wood", self.words()),
            _ => self.words(),
        }
    }
}

/// A colour varied a little, so no two objects share one exactly.
fn jitter(r: &mut Rng, c: Rgb) -> Rgb {
    let mut v = |x: f64| (x + r.range((-0.03, 0.03))).clamp(0.0, 1.0);
    (v(c.0), v(c.1), v(c.2))
}

pub(super) fn draw(r: &mut Rng, spec: &'static MatSpec) -> Drawn {
    let (colour, texture) = match spec.look {
        Look::Wood { light, dark } => {
            let (light, dark) = (jitter(r, light), jitter(r, dark));
            ("", Texture::Wood { light, dark, ring: r.range((0.008, 0.03)) })
        }
        Look::Metal(cs) => {
            let c = r.pick(cs);
            (c.name, Texture::BrushedMetal { color: jitter(r, c.rgb) })
        }
        Look::Shiny(cs) => {
            let c = r.pick(cs);
            (c.name, Texture::Plastic { color: jitter(r, c.rgb) })
        }
        Look::Matte(cs) => {
            let c = r.pick(cs);
            (c.name, Texture::Solid { color: jitter(r, c.rgb) })
        }
        Look::Fabric(cs) => {
            let c = r.pick(cs);
            let warp = jitter(r, c.rgb);
            let weft = (warp.0 * 0.85, warp.1 * 0.85, warp.2 * 0.85);
            (c.name, Texture::Fabric { warp, weft, period: r.mm((2.0, 6.0)) })
        }
    };
    // Friction and hardness are left unknown: no source here gives them per draw.
    let material = Material { density: r.range(spec.density), friction: None, shore: None };
    Drawn { spec, colour, material, texture }
}

/// `spec` drawn, or `other` again when it is the same material (one density per material).
pub(super) fn draw_or_same(r: &mut Rng, spec: &'static MatSpec, other: &Drawn) -> Drawn {
    if spec.key == other.spec.key { other.clone() } else { draw(r, spec) }
}

/// A wall or board thickness: a range, or a table of stock sizes (mm).
#[derive(Clone, Copy)]
pub(super) enum Wall {
    Range(f64, f64),
    Stock(&'static [f64]),
    /// One of several bands (corrugated flutes), then within it.
    Bands(&'static [(f64, f64)]),
}

impl Wall {
    /// Metres.
    pub(super) fn draw(self, r: &mut Rng) -> f64 {
        match self {
            Wall::Range(lo, hi) => r.mm((lo, hi)),
            Wall::Stock(s) => r.pick(s) * 1e-3,
            Wall::Bands(b) => {
                let band = r.pick(b);
                r.mm(band)
            }
        }
    }
}

/// A material with the wall or board thickness it comes in, and how often it is chosen.
#[derive(Clone, Copy)]
pub(super) struct Choice {
    pub(super) mat: &'static MatSpec,
    pub(super) wall: Wall,
    pub(super) weight: f64,
}

pub(super) const fn opt(mat: &'static MatSpec, wall: Wall, weight: f64) -> Choice {
    Choice { mat, wall, weight }
}

// Thicknesses.

/// Uncoated sheet steel, Manufacturers' Standard Gauge 24-16 (0.607-1.519 mm).
pub(super) const STEEL_GAUGE_MM: &[f64] = &[0.607, 0.759, 0.912, 1.214, 1.519];
/// Aluminium sheet, standard thicknesses of ASTM B209 / EN 485-4 stock lists (mm).
pub(super) const ALUMINIUM_SHEET_MM: &[f64] = &[0.8, 1.0, 1.2, 1.5, 2.0];
/// Corrugated board calipers by flute (FEFCO / board makers): B 2.5-3.2, C 3.5-4.5, A 4.5-5 mm.
pub(super) const FLUTE_MM: &[(f64, f64)] = &[(2.5, 3.2), (3.5, 4.5), (4.5, 5.0)];
/// Stock panel thicknesses of sheet goods and glued solid-wood panels (manufacturers' ranges:
/// 12, 15, 16, 18 mm in Europe; 3/4 in = 19 mm in the US).
pub(super) const BOARD_MM: &[f64] = &[12.0, 15.0, 16.0, 18.0, 19.0];
/// Sheet-goods table tops (the same ranges' thicker panels), mm.
pub(super) const TOP_BOARD_MM: &[f64] = &[18.0, 19.0, 22.0, 25.0];
/// Tempered glass table tops: 8, 10, 12 mm (glass processors' standard thicknesses).
pub(super) const TABLE_GLASS_MM: &[f64] = &[8.0, 10.0, 12.0];
/// Round furniture tube: outer radius 10-19 mm (OD 20-38 mm) with walls 1.2-2.0 mm (EN 10305-3 /
/// ASTM A513 size tables).
pub(super) const TUBE_RADIUS: (f64, f64) = (0.010, 0.019);
pub(super) const TUBE_WALL_MM: (f64, f64) = (1.2, 2.0);
