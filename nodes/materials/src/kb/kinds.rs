//! The kinds of object the knowledge base knows: the caption words naming each, its usual
//! materials, and each material's thickness in it (or that it is solid), with the sources.

/// A kind of object the knowledge base knows: the caption words naming it, the materials such
/// objects are usually made of, and how thick each material is in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Category {
    /// A short name, for notes.
    pub name: &'static str,
    /// Words or phrases ("water bottle") of a caption that name this kind; a plural matches.
    pub words: &'static [&'static str],
    /// The materials such objects are usually made of, most likely first.
    pub materials: &'static [&'static str],
    /// Per material of [`MATERIALS`](super::MATERIALS), its thickness in this kind of object. A material not
    /// listed keeps its household range (`properties/thickness.rs`), and so does every material
    /// of a kind with no entries (a `pot` may be for cooking or for plants).
    pub thickness: &'static [Thick],
}

/// One material's thickness in one kind of object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thick {
    pub material: &'static str,
    pub wall: Wall,
    /// Where the value comes from.
    pub source: &'static str,
}

/// How thick a material is in a kind of object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wall {
    /// A shell, board or layer, `(low, high)` in cm.
    Cm(f64, f64),
    /// The material fills the object (a cast iron kettlebell, a wax candle): answered as
    /// [`SOLID_CM`].
    Solid,
}

/// A solid material's thickness in a reply, in cm: deeper than any solid household object's
/// half-width, so the mass integral counts the whole solid (the volumetric integral counts no
/// cell deeper than the object's own interior; the cuboids are clamped to the carved volume),
/// and well inside the thickness property's plausible 0-2 m.
pub const SOLID_CM: (f64, f64) = (20.0, 50.0);

impl Wall {
    /// The range a reply gives, in cm.
    pub fn cm(&self) -> (f64, f64) {
        match self {
            Wall::Cm(lo, hi) => (*lo, *hi),
            Wall::Solid => SOLID_CM,
        }
    }
}

const fn cm(material: &'static str, low: f64, high: f64, source: &'static str) -> Thick {
    Thick { material, wall: Wall::Cm(low, high), source }
}

const fn solid(material: &'static str, source: &'static str) -> Thick {
    Thick { material, wall: Wall::Solid, source }
}

// Where the kind entries come from. Values marked ESTIMATE are typical dimensions of such
// products, not a standard's; the mass integral multiplies them by the density of the solid
// material, so a layered or corrugated wall is given as the solid material it amounts to.
const PANEL: &str = "EN 622-5 (MDF) and EN 312 (particleboard) nominal thicknesses: carcasses 16-19 mm, tops and shelves to 25 mm";
const LUMBER: &str = "lumber standard sizes (PS 20: a nominal 1 in board is 19 mm; USDA Wood Handbook); legs and rails 3-5 cm";
const TUBE: &str = "steel and aluminium tube tables (EN 10305, ASTM A513): furniture tube walls 1-2 mm";
const SHEET: &str = "sheet-metal gauge tables (Manufacturers' Standard Gauge 26-18 = 0.45-1.2 mm)";
const MOULDED: &str = "injection- and blow-moulding design guides (nominal walls 1-4 mm for PP, PE, ABS and PC parts)";
const UPHOLSTERY: &str = "upholstery references (seat foam 5-15 cm, upholstery fabric 0.5-1.5 mm, upholstery leather 0.9-1.4 mm)";
const FLAT_GLASS: &str = "flat-glass standards (EN 572-2 nominal 2-12 mm; EN 1036 mirrors 3-6 mm; tempered tops and shelves 6-12 mm)";
const CONTAINER_GLASS: &str = "container-glass references (bottle and jar walls 2-4 mm; tumblers 2-4 mm, stemware 1-1.5 mm)";
const CERAMIC_WARE: &str =
    "tableware makers' and potters' walls (mugs 4-6 mm, cups 2-5 mm, plates and bowls 4-7 mm, vases and pots 5-15 mm)";
const STONE: &str = "natural-stone slab standard thicknesses (2 cm and 3 cm)";
const COOKWARE: &str =
    "cookware makers' specifications (cast iron 3.5-6 mm, cast aluminium 3-5 mm, clad stainless 2.5-3 mm, copper 1.5-2.5 mm)";
const DRINK_METAL: &str = "metal drink bottles and tumblers (single walls 0.5-1 mm; a vacuum-insulated one's two walls 0.4-0.5 mm each)";
const PLASTIC_BOTTLE: &str =
    "blow-moulded bottle references (PET bottles 0.2-0.4 mm, HDPE jugs about 0.5 mm, reusable PP and PC bottles 1-2 mm)";
const CAN: &str = "beverage-can and EN 10202 tinplate references (aluminium can body 0.1 mm, ends 0.2-0.25 mm; tinplate 0.14-0.49 mm)";
const CARDBOARD: &str =
    "corrugated board grammages (single wall 400-700 g/m^2: 0.6-1 mm of solid board); folding cartons 0.3-0.6 mm; rigid boxes 1.5-2.5 mm";
const SOLID: &str = "solid by construction (cast, moulded or cut from one block)";
const RUG: &str = "a rug or mat is one solid slab (pile and backing, 0.5-3 cm)";
const FILLED: &str = "a pillow, cushion or foam mattress is filled through";
const ESTIMATE: &str = "typical dimensions of such products (an estimate, no standard)";

/// The kinds of object the knowledge base knows (docs/materials.md lists the rule and the
/// sources). Those above "Kinds added with the thickness entries" are the original twenty
/// categories, some split in two sharing the original's materials, so material proposals are
/// unchanged; where a kind's word appears in a caption, `materials_for` adds its materials, in
/// this order.
pub const CATEGORIES: &[Category] = &[
    Category {
        name: "chair",
        words: &["chair", "armchair"],
        materials: &["oak wood", "steel", "fabric", "foam", "polypropylene"],
        thickness: &[
            cm("oak wood", 1.8, 3.5, LUMBER),
            cm("pine wood", 1.8, 3.5, LUMBER),
            cm("plywood", 0.8, 1.5, ESTIMATE),
            cm("steel", 0.1, 0.2, TUBE),
            cm("aluminum", 0.15, 0.3, TUBE),
            cm("polypropylene", 0.3, 0.5, MOULDED),
            cm("fabric", 0.05, 0.15, UPHOLSTERY),
            cm("foam", 3.0, 10.0, UPHOLSTERY),
            cm("leather", 0.09, 0.14, UPHOLSTERY),
        ],
    },
    Category {
        name: "table",
        words: &["table", "desk"],
        materials: &["oak wood", "steel", "glass", "MDF", "aluminum"],
        thickness: &[
            cm("oak wood", 2.0, 4.0, LUMBER),
            cm("pine wood", 2.0, 4.0, LUMBER),
            cm("MDF", 1.8, 2.5, PANEL),
            cm("plywood", 1.5, 2.5, PANEL),
            cm("glass", 0.6, 1.2, FLAT_GLASS),
            cm("marble", 2.0, 3.0, STONE),
            cm("steel", 0.1, 0.2, TUBE),
            cm("aluminum", 0.15, 0.3, TUBE),
            cm("polyethylene", 0.2, 0.4, MOULDED),
            cm("polypropylene", 0.3, 0.5, MOULDED),
        ],
    },
    Category {
        name: "sofa",
        words: &["sofa", "couch", "ottoman", "pouf", "footstool", "loveseat", "sectional"],
        materials: &["fabric", "foam", "pine wood", "steel", "leather"],
        thickness: &[
            cm("fabric", 0.05, 0.15, UPHOLSTERY),
            cm("foam", 5.0, 15.0, UPHOLSTERY),
            cm("leather", 0.09, 0.14, UPHOLSTERY),
            cm("pine wood", 2.0, 4.0, LUMBER),
            cm("oak wood", 2.0, 4.0, LUMBER),
            cm("plywood", 1.5, 1.8, PANEL),
            cm("steel", 0.1, 0.2, TUBE),
        ],
    },
    Category {
        name: "bed",
        words: &["bed", "headboard", "bedframe", "bed frame"],
        materials: &["pine wood", "fabric", "foam", "steel", "MDF"],
        thickness: &[
            cm("pine wood", 1.8, 4.0, LUMBER),
            cm("oak wood", 1.8, 4.0, LUMBER),
            cm("MDF", 1.6, 2.5, PANEL),
            cm("steel", 0.1, 0.2, TUBE),
            cm("fabric", 0.05, 0.15, UPHOLSTERY),
            cm("foam", 3.0, 10.0, UPHOLSTERY),
        ],
    },
    Category {
        name: "mattress",
        words: &["mattress"],
        materials: &["pine wood", "fabric", "foam", "steel", "MDF"],
        thickness: &[solid("foam", FILLED), cm("fabric", 0.05, 0.2, UPHOLSTERY)],
    },
    Category {
        name: "stool",
        words: &["stool", "bench", "barstool"],
        materials: &["oak wood", "steel", "polypropylene", "leather", "foam"],
        thickness: &[
            cm("oak wood", 2.5, 4.5, LUMBER),
            cm("pine wood", 2.5, 4.5, LUMBER),
            cm("steel", 0.1, 0.2, TUBE),
            cm("polypropylene", 0.3, 0.5, MOULDED),
            cm("leather", 0.09, 0.14, UPHOLSTERY),
            cm("fabric", 0.05, 0.15, UPHOLSTERY),
            cm("foam", 3.0, 8.0, UPHOLSTERY),
        ],
    },
    Category {
        name: "shelf",
        words: &["shelf", "shelves", "rack", "bookcase", "bookshelf", "shelving"],
        materials: &["MDF", "steel", "oak wood", "aluminum", "polypropylene"],
        thickness: &[
            cm("MDF", 1.6, 2.5, PANEL),
            cm("plywood", 1.5, 2.5, PANEL),
            cm("oak wood", 1.8, 2.5, LUMBER),
            cm("pine wood", 1.8, 2.5, LUMBER),
            cm("bamboo", 1.2, 2.0, ESTIMATE),
            cm("steel", 0.06, 0.15, SHEET),
            cm("aluminum", 0.1, 0.2, TUBE),
            cm("glass", 0.5, 1.0, FLAT_GLASS),
            cm("polypropylene", 0.2, 0.4, MOULDED),
        ],
    },
    Category {
        name: "cabinet",
        words: &[
            "cabinet",
            "dresser",
            "drawer",
            "drawers",
            "nightstand",
            "wardrobe",
            "sideboard",
            "cupboard",
            "credenza",
            "armoire",
            "chest of drawers",
        ],
        materials: &["MDF", "oak wood", "steel", "glass", "polypropylene"],
        thickness: &[
            cm("MDF", 1.5, 1.9, PANEL),
            cm("plywood", 1.5, 1.9, PANEL),
            cm("oak wood", 1.8, 2.5, LUMBER),
            cm("pine wood", 1.8, 2.5, LUMBER),
            cm("steel", 0.06, 0.1, SHEET),
            cm("glass", 0.4, 0.6, FLAT_GLASS),
            cm("polypropylene", 0.2, 0.35, MOULDED),
        ],
    },
    Category {
        name: "mug",
        words: &["mug"],
        materials: &["ceramic", "glass", "stainless steel", "polypropylene", "silicone"],
        thickness: &[
            cm("ceramic", 0.4, 0.6, CERAMIC_WARE),
            cm("glass", 0.2, 0.5, CONTAINER_GLASS),
            cm("stainless steel", 0.04, 0.1, DRINK_METAL),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("silicone", 0.15, 0.3, ESTIMATE),
        ],
    },
    Category {
        name: "cup",
        words: &["cup", "teacup"],
        materials: &["ceramic", "glass", "stainless steel", "polypropylene", "silicone"],
        thickness: &[
            cm("ceramic", 0.25, 0.5, CERAMIC_WARE),
            cm("glass", 0.15, 0.4, CONTAINER_GLASS),
            cm("stainless steel", 0.04, 0.1, DRINK_METAL),
            cm("polypropylene", 0.05, 0.2, MOULDED),
            cm("silicone", 0.15, 0.3, ESTIMATE),
        ],
    },
    Category {
        name: "bowl",
        words: &["bowl", "plate", "dish", "platter", "saucer"],
        materials: &["ceramic", "glass", "polypropylene", "stainless steel", "marble"],
        thickness: &[
            cm("ceramic", 0.4, 0.7, CERAMIC_WARE),
            cm("glass", 0.3, 0.6, CONTAINER_GLASS),
            cm("polypropylene", 0.1, 0.3, MOULDED),
            cm("stainless steel", 0.05, 0.1, SHEET),
            cm("marble", 1.0, 2.0, ESTIMATE),
            cm("oak wood", 0.6, 1.2, ESTIMATE),
            cm("bamboo", 0.4, 0.8, ESTIMATE),
        ],
    },
    Category {
        name: "vase",
        words: &["vase"],
        materials: &["ceramic", "glass", "polypropylene", "stainless steel", "marble"],
        thickness: &[
            cm("ceramic", 0.5, 1.0, CERAMIC_WARE),
            cm("glass", 0.3, 0.8, CONTAINER_GLASS),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("stainless steel", 0.05, 0.12, SHEET),
            cm("brass", 0.05, 0.15, SHEET),
            cm("marble", 1.0, 2.0, ESTIMATE),
            cm("concrete", 1.0, 2.0, ESTIMATE),
        ],
    },
    Category {
        name: "jar",
        words: &["jar"],
        materials: &["ceramic", "glass", "polypropylene", "stainless steel", "marble"],
        thickness: &[
            cm("glass", 0.2, 0.4, CONTAINER_GLASS),
            cm("ceramic", 0.4, 0.8, CERAMIC_WARE),
            cm("polypropylene", 0.1, 0.25, MOULDED),
            cm("polyethylene", 0.1, 0.25, MOULDED),
            cm("stainless steel", 0.05, 0.1, SHEET),
            cm("marble", 0.8, 1.5, ESTIMATE),
        ],
    },
    // A pot may be for cooking or for plants: no entries, every material keeps its range.
    Category {
        name: "pot",
        words: &["pot"],
        materials: &["ceramic", "glass", "polypropylene", "stainless steel", "marble"],
        thickness: &[],
    },
    Category {
        name: "pan",
        words: &[
            "pan",
            "skillet",
            "saucepan",
            "wok",
            "frying pan",
            "frypan",
            "griddle",
            "dutch oven",
            "stockpot",
            "stock pot",
            "cooking pot",
        ],
        materials: &["stainless steel", "aluminum", "cast iron", "polypropylene", "copper"],
        thickness: &[
            cm("cast iron", 0.35, 0.6, COOKWARE),
            cm("aluminum", 0.2, 0.5, COOKWARE),
            cm("stainless steel", 0.06, 0.3, COOKWARE),
            cm("copper", 0.15, 0.3, COOKWARE),
            cm("steel", 0.15, 0.3, COOKWARE),
        ],
    },
    Category {
        name: "kettle",
        words: &["kettle", "teakettle"],
        materials: &["stainless steel", "aluminum", "cast iron", "polypropylene", "copper"],
        thickness: &[
            cm("stainless steel", 0.04, 0.1, SHEET),
            cm("aluminum", 0.08, 0.2, ESTIMATE),
            cm("cast iron", 0.3, 0.5, COOKWARE),
            cm("copper", 0.08, 0.15, ESTIMATE),
            cm("polypropylene", 0.2, 0.35, MOULDED),
            cm("glass", 0.2, 0.35, CONTAINER_GLASS),
        ],
    },
    Category {
        name: "bottle",
        words: &["bottle", "water bottle", "flask", "thermos", "canteen", "jug", "carafe"],
        materials: &["glass", "polyethylene", "aluminum", "stainless steel", "polypropylene"],
        thickness: &[
            cm("glass", 0.2, 0.4, CONTAINER_GLASS),
            cm("polyethylene", 0.03, 0.15, PLASTIC_BOTTLE),
            cm("polypropylene", 0.03, 0.2, PLASTIC_BOTTLE),
            cm("polycarbonate", 0.1, 0.2, PLASTIC_BOTTLE),
            cm("aluminum", 0.03, 0.1, DRINK_METAL),
            cm("stainless steel", 0.04, 0.1, DRINK_METAL),
            cm("ceramic", 0.3, 0.6, CERAMIC_WARE),
        ],
    },
    Category {
        name: "lamp",
        words: &["lamp", "light", "lantern", "chandelier", "sconce"],
        materials: &["steel", "glass", "polypropylene", "fabric", "ceramic"],
        thickness: &[
            cm("steel", 0.05, 0.15, SHEET),
            cm("aluminum", 0.05, 0.15, SHEET),
            cm("brass", 0.05, 0.15, SHEET),
            cm("glass", 0.2, 0.5, CONTAINER_GLASS),
            cm("polypropylene", 0.1, 0.3, MOULDED),
            cm("fabric", 0.03, 0.1, ESTIMATE),
            cm("ceramic", 0.5, 1.0, CERAMIC_WARE),
        ],
    },
    Category {
        name: "box",
        words: &["box", "container", "bin", "case", "storage", "tote", "toolbox", "chest"],
        materials: &["polypropylene", "cardboard", "pine wood", "steel", "ABS plastic"],
        thickness: &[
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("polyethylene", 0.15, 0.3, MOULDED),
            cm("ABS plastic", 0.2, 0.4, MOULDED),
            cm("cardboard", 0.05, 0.25, CARDBOARD),
            cm("pine wood", 0.8, 1.5, ESTIMATE),
            cm("plywood", 0.4, 1.2, ESTIMATE),
            cm("MDF", 0.6, 1.2, ESTIMATE),
            cm("steel", 0.06, 0.12, SHEET),
            cm("aluminum", 0.1, 0.2, SHEET),
            cm("fabric", 0.1, 0.3, ESTIMATE),
        ],
    },
    Category {
        name: "crate",
        words: &["crate"],
        materials: &["polypropylene", "cardboard", "pine wood", "steel", "ABS plastic"],
        thickness: &[
            cm("pine wood", 1.0, 2.0, ESTIMATE),
            cm("plywood", 0.9, 1.5, ESTIMATE),
            cm("polypropylene", 0.3, 0.5, MOULDED),
            cm("cardboard", 0.1, 0.3, CARDBOARD),
        ],
    },
    Category {
        name: "frame",
        words: &["frame", "picture frame", "photo frame"],
        materials: &["oak wood", "aluminum", "polypropylene", "glass", "MDF"],
        thickness: &[
            cm("oak wood", 1.0, 2.0, ESTIMATE),
            cm("pine wood", 1.0, 2.0, ESTIMATE),
            cm("MDF", 0.2, 1.2, ESTIMATE),
            cm("aluminum", 0.1, 0.15, TUBE),
            cm("polypropylene", 0.1, 0.3, MOULDED),
            cm("glass", 0.2, 0.3, FLAT_GLASS),
            cm("acrylic", 0.2, 0.3, ESTIMATE),
        ],
    },
    Category {
        name: "mirror",
        words: &["mirror"],
        materials: &["oak wood", "aluminum", "polypropylene", "glass", "MDF"],
        thickness: &[
            cm("glass", 0.3, 0.6, FLAT_GLASS),
            cm("oak wood", 1.5, 3.0, ESTIMATE),
            cm("pine wood", 1.5, 3.0, ESTIMATE),
            cm("aluminum", 0.1, 0.2, TUBE),
            cm("steel", 0.1, 0.2, TUBE),
            cm("polypropylene", 0.15, 0.3, MOULDED),
        ],
    },
    Category {
        name: "pillow",
        words: &["pillow", "cushion", "bolster"],
        materials: &["fabric", "foam", "polypropylene", "leather", "rubber"],
        thickness: &[solid("foam", FILLED), cm("fabric", 0.03, 0.1, UPHOLSTERY), cm("leather", 0.09, 0.14, UPHOLSTERY)],
    },
    Category {
        name: "rug",
        words: &["rug", "carpet", "mat", "doormat", "placemat"],
        materials: &["fabric", "rubber", "polypropylene", "foam", "leather"],
        thickness: &[
            solid("fabric", RUG),
            solid("rubber", RUG),
            solid("polypropylene", RUG),
            solid("foam", RUG),
            solid("leather", RUG),
            solid("cork", RUG),
        ],
    },
    Category {
        name: "basket",
        words: &["basket", "hamper"],
        materials: &["wicker", "polypropylene", "fabric", "steel", "bamboo"],
        thickness: &[
            cm("wicker", 0.3, 0.8, ESTIMATE),
            cm("bamboo", 0.2, 0.6, ESTIMATE),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("fabric", 0.1, 0.3, ESTIMATE),
        ],
    },
    Category {
        name: "appliance",
        words: &["fan", "speaker", "clock", "phone", "remote", "keyboard", "monitor"],
        materials: &["ABS plastic", "aluminum", "steel", "glass", "rubber"],
        thickness: &[
            cm("ABS plastic", 0.15, 0.3, MOULDED),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("polycarbonate", 0.15, 0.3, MOULDED),
            cm("aluminum", 0.1, 0.2, ESTIMATE),
            cm("steel", 0.05, 0.12, SHEET),
        ],
    },
    Category {
        name: "planter",
        words: &["planter", "flowerpot", "flower pot", "plant pot", "planter box"],
        materials: &["ceramic", "polypropylene", "concrete", "terracotta", "steel"],
        thickness: &[
            cm("ceramic", 0.6, 1.5, CERAMIC_WARE),
            cm("polypropylene", 0.1, 0.4, MOULDED),
            cm("polyethylene", 0.2, 0.5, MOULDED),
            cm("concrete", 1.5, 4.0, ESTIMATE),
            cm("steel", 0.06, 0.3, ESTIMATE),
            cm("pine wood", 1.5, 2.5, LUMBER),
            cm("oak wood", 1.5, 2.5, LUMBER),
        ],
    },
    Category {
        name: "candle",
        words: &["candle", "tealight"],
        materials: &["wax", "glass", "ceramic", "steel", "aluminum"],
        thickness: &[
            solid("wax", SOLID),
            cm("glass", 0.3, 0.6, CONTAINER_GLASS),
            cm("ceramic", 0.4, 0.8, CERAMIC_WARE),
            cm("steel", 0.015, 0.05, CAN),
            cm("aluminum", 0.01, 0.04, CAN),
        ],
    },
    // Kinds added with the thickness entries (issue 27).
    Category {
        name: "candle holder",
        words: &["candle holder", "candleholder", "candlestick"],
        materials: &["glass", "brass", "ceramic", "steel", "oak wood"],
        thickness: &[cm("glass", 0.3, 0.8, CONTAINER_GLASS), cm("ceramic", 0.4, 0.8, CERAMIC_WARE)],
    },
    Category {
        name: "teapot",
        words: &["teapot"],
        materials: &["ceramic", "glass", "cast iron", "stainless steel", "copper"],
        thickness: &[
            cm("ceramic", 0.4, 0.7, CERAMIC_WARE),
            cm("glass", 0.2, 0.35, CONTAINER_GLASS),
            cm("cast iron", 0.3, 0.5, COOKWARE),
            cm("stainless steel", 0.04, 0.1, SHEET),
        ],
    },
    Category {
        name: "drinking glass",
        words: &["tumbler", "wine glass", "drinking glass", "goblet", "beer glass", "pint glass"],
        materials: &["glass", "stainless steel", "polypropylene", "acrylic", "ceramic"],
        thickness: &[
            cm("glass", 0.1, 0.4, CONTAINER_GLASS),
            cm("stainless steel", 0.04, 0.1, DRINK_METAL),
            cm("polypropylene", 0.1, 0.2, MOULDED),
            cm("acrylic", 0.15, 0.3, MOULDED),
            cm("polycarbonate", 0.15, 0.3, MOULDED),
            cm("ceramic", 0.4, 0.6, CERAMIC_WARE),
        ],
    },
    Category {
        name: "kitchen container",
        words: &["canister", "food container", "lunch box", "lunchbox", "bento box", "bread box", "breadbox"],
        materials: &["polypropylene", "glass", "stainless steel", "ceramic", "bamboo"],
        thickness: &[
            cm("polypropylene", 0.08, 0.2, MOULDED),
            cm("glass", 0.3, 0.5, CONTAINER_GLASS),
            cm("stainless steel", 0.04, 0.08, SHEET),
            cm("steel", 0.03, 0.06, SHEET),
            cm("ceramic", 0.4, 0.7, CERAMIC_WARE),
            cm("bamboo", 0.5, 1.0, ESTIMATE),
            cm("oak wood", 0.8, 1.5, ESTIMATE),
        ],
    },
    Category {
        name: "can",
        words: &["soda can", "beverage can", "drink can", "beer can", "tin can", "food can"],
        materials: &["aluminum", "steel", "polypropylene", "cardboard", "glass"],
        thickness: &[cm("aluminum", 0.01, 0.03, CAN), cm("steel", 0.015, 0.03, CAN)],
    },
    Category {
        name: "bucket",
        words: &["bucket", "pail", "watering can"],
        materials: &["polyethylene", "polypropylene", "steel", "stainless steel", "pine wood"],
        thickness: &[
            cm("polyethylene", 0.15, 0.3, MOULDED),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("steel", 0.035, 0.08, SHEET),
            cm("stainless steel", 0.05, 0.1, SHEET),
            cm("pine wood", 1.0, 2.0, ESTIMATE),
        ],
    },
    Category {
        name: "waste bin",
        words: &["trash can", "garbage can", "waste bin", "trash bin", "recycling bin", "wastebasket", "waste basket", "dustbin"],
        materials: &["polypropylene", "stainless steel", "steel", "polyethylene", "wicker"],
        thickness: &[
            cm("polypropylene", 0.15, 0.35, MOULDED),
            cm("polyethylene", 0.15, 0.4, MOULDED),
            cm("stainless steel", 0.04, 0.08, SHEET),
            cm("steel", 0.04, 0.08, SHEET),
            cm("wicker", 0.3, 0.8, ESTIMATE),
        ],
    },
    Category {
        name: "tray",
        words: &["tray"],
        materials: &["oak wood", "bamboo", "polypropylene", "stainless steel", "MDF"],
        thickness: &[
            cm("oak wood", 0.6, 1.5, ESTIMATE),
            cm("pine wood", 0.6, 1.5, ESTIMATE),
            cm("bamboo", 0.5, 1.0, ESTIMATE),
            cm("plywood", 0.4, 1.0, ESTIMATE),
            cm("MDF", 0.6, 1.2, ESTIMATE),
            cm("polypropylene", 0.15, 0.3, MOULDED),
            cm("ABS plastic", 0.15, 0.3, MOULDED),
            cm("acrylic", 0.3, 0.5, ESTIMATE),
            cm("stainless steel", 0.05, 0.1, SHEET),
            cm("steel", 0.05, 0.1, SHEET),
            cm("aluminum", 0.05, 0.15, SHEET),
            cm("brass", 0.05, 0.15, SHEET),
            cm("glass", 0.4, 0.6, FLAT_GLASS),
            cm("marble", 1.0, 2.0, STONE),
            cm("wicker", 0.3, 0.8, ESTIMATE),
        ],
    },
    Category {
        name: "cutting board",
        words: &["cutting board", "chopping board", "butcher block", "serving board", "charcuterie board", "cheese board", "breadboard"],
        materials: &["oak wood", "bamboo", "polyethylene", "polypropylene", "marble"],
        thickness: &[
            solid("oak wood", SOLID),
            solid("pine wood", SOLID),
            solid("bamboo", SOLID),
            solid("polyethylene", SOLID),
            solid("polypropylene", SOLID),
            solid("marble", SOLID),
            solid("glass", SOLID),
            solid("acrylic", SOLID),
        ],
    },
    Category {
        name: "fitness weight",
        words: &["kettlebell", "dumbbell", "barbell", "weight plate", "hand weight"],
        materials: &["cast iron", "steel", "rubber", "polypropylene", "concrete"],
        thickness: &[
            solid("cast iron", SOLID),
            solid("steel", SOLID),
            solid("concrete", SOLID),
            cm("rubber", 0.3, 1.0, ESTIMATE),
            cm("polypropylene", 0.2, 0.4, MOULDED),
            cm("polyethylene", 0.2, 0.4, MOULDED),
        ],
    },
    Category {
        name: "bookend",
        words: &["bookend", "doorstop", "door stop", "paperweight"],
        materials: &["marble", "cast iron", "steel", "oak wood", "concrete"],
        thickness: &[
            solid("marble", SOLID),
            solid("cast iron", SOLID),
            solid("concrete", SOLID),
            solid("oak wood", SOLID),
            solid("brass", SOLID),
            solid("glass", SOLID),
            cm("steel", 0.1, 0.3, ESTIMATE),
        ],
    },
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kb::{MATERIALS, find};

    /// Every kind names materials of the table, each at most once, with a consistent thickness
    /// and a source.
    #[test]
    fn every_kind_names_known_materials_with_consistent_thicknesses() {
        for cat in CATEGORIES {
            for name in cat.materials {
                assert!(find(name).is_some(), "category material {name} is not in the table");
            }
            for (i, t) in cat.thickness.iter().enumerate() {
                assert!(
                    MATERIALS.iter().any(|m| m.name == t.material),
                    "{}: thickness material {} is not in the table",
                    cat.name,
                    t.material
                );
                assert!(cat.thickness[..i].iter().all(|o| o.material != t.material), "{}: {} twice", cat.name, t.material);
                let (lo, hi) = t.wall.cm();
                assert!(lo > 0.0 && lo <= hi && !t.source.is_empty(), "{}: {t:?}", cat.name);
            }
        }
    }
}
