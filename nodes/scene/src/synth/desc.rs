//! Synthetic scene descriptions (RON): objects built from parts, each a shape, a pose, a
//! material and a texture. Parts must not overlap (inner parts sit in a hollow part's cavity),
//! so the object's volume and mass are exact sums over parts.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthScene {
    pub name: String,
    /// What the object is, in words (a caption source for the materials stage).
    pub description: String,
    pub materials: BTreeMap<String, Material>,
    pub parts: Vec<Part>,
    /// The world around the object, for captures as a phone makes them: a floor under it and a
    /// backdrop behind it, seen in the images (and the floor in the depth maps). Never part of
    /// the object's truth.
    #[serde(default)]
    pub surroundings: Option<Surroundings>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Surroundings {
    /// A square floor under the object's lowest point.
    #[serde(default)]
    pub floor: Option<Floor>,
    /// The colour of rays that hit nothing (beyond the depth sensor's range: depth 0 there).
    #[serde(default = "backdrop_grey")]
    pub backdrop: (f64, f64, f64),
}

fn backdrop_grey() -> (f64, f64, f64) {
    (0.55, 0.6, 0.65)
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Floor {
    /// Side length, metres, centred under the object.
    pub size: f64,
    #[serde(default)]
    pub texture: Texture,
}

/// A material's true properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Mass density, kg/m^3.
    pub density: f64,
    /// Kinetic friction coefficient against fabric.
    #[serde(default)]
    pub friction: Option<f64>,
    /// Shore hardness on the combined 0-200 scale (Shore A 0-100; Shore D + 100).
    #[serde(default)]
    pub shore: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    pub name: String,
    pub shape: Shape,
    /// Centre of the part, metres.
    #[serde(default)]
    pub position: (f64, f64, f64),
    /// Rotation about X, then Y, then Z, degrees.
    #[serde(default)]
    pub rotation_deg: (f64, f64, f64),
    pub material: String,
    #[serde(default)]
    pub texture: Texture,
    /// A closed hollow shell with walls this thick (boxes, cylinders, spheres).
    #[serde(default)]
    pub wall: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Full side lengths along local x, y, z.
    Box {
        size: (f64, f64, f64),
    },
    /// Axis along local z.
    Cylinder {
        radius: f64,
        height: f64,
    },
    Sphere {
        radius: f64,
    },
    /// An open-topped cup along local z: outer radius, wall thickness, bottom thickness.
    Cup {
        radius: f64,
        height: f64,
        wall: f64,
        bottom: f64,
    },
    /// A closed triangle mesh from an OBJ file (relative to the description), scaled.
    Mesh {
        obj: String,
        #[serde(default = "one")]
        scale: f64,
    },
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub enum Texture {
    #[default]
    Default,
    Solid {
        color: (f64, f64, f64),
    },
    /// Rings around local z with grain noise.
    Wood {
        light: (f64, f64, f64),
        dark: (f64, f64, f64),
        ring: f64,
    },
    /// Streaks along local x.
    BrushedMetal {
        color: (f64, f64, f64),
    },
    /// A plain weave of two thread colours with the given period (m).
    Fabric {
        warp: (f64, f64, f64),
        weft: (f64, f64, f64),
        period: f64,
    },
    /// Smooth and shiny.
    Plastic {
        color: (f64, f64, f64),
    },
    /// An image file (relative to the description), box-projected with `scale` metres per tile.
    Image {
        path: String,
        scale: f64,
    },
}
