//! Assembling an object: the kit of parts and materials a family builder fills, and the
//! words its caption is made of.

use std::collections::BTreeMap;

use super::catalogue::Drawn;
use crate::synth::desc::{Material, Part, Shape};

/// The parts and materials of the object being built.
#[derive(Default)]
pub(super) struct Kit {
    pub(super) materials: BTreeMap<String, Material>,
    pub(super) parts: Vec<Part>,
}

impl Kit {
    pub(super) fn part(&mut self, name: &str, shape: Shape, position: (f64, f64, f64), m: &Drawn, wall: Option<f64>) {
        self.rotated(name, shape, position, (0.0, 0.0, 0.0), m, wall);
    }

    pub(super) fn rotated(
        &mut self,
        name: &str,
        shape: Shape,
        position: (f64, f64, f64),
        rotation_deg: (f64, f64, f64),
        m: &Drawn,
        wall: Option<f64>,
    ) {
        self.materials.entry(m.spec.key.to_string()).or_insert_with(|| m.material.clone());
        self.parts.push(Part {
            name: name.to_string(),
            shape,
            position,
            rotation_deg,
            material: m.spec.key.to_string(),
            texture: m.texture.clone(),
            wall,
        });
    }

    /// A leg from the floor up to `top` at (x, y): a square leg of side `size`, or, given a
    /// tube wall, a closed round tube of radius `size`.
    pub(super) fn leg(&mut self, name: &str, (x, y): (f64, f64), top: f64, size: f64, m: &Drawn, tube_wall: Option<f64>) {
        match tube_wall {
            Some(w) => self.part(name, Shape::Cylinder { radius: size, height: top }, (x, y, top * 0.5), m, Some(w)),
            None => self.part(name, cuboid(size, size, top), (x, y, top * 0.5), m, None),
        }
    }
}

pub(super) fn cuboid(x: f64, y: f64, z: f64) -> Shape {
    Shape::Box { size: (x, y, z) }
}

/// The caption with its article: "a 40 x 30 cm box", "an oak chair", "an 80 cm ...".
pub(super) fn a(rest: &str) -> String {
    let first = rest.chars().next().unwrap_or('x');
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    let acronym = rest.chars().take(2).all(|c| c.is_ascii_uppercase());
    let an = if first.is_ascii_digit() {
        // "eight", "eighty", "eleven", "eighteen".
        digits.starts_with('8') || digits == "11" || digits == "18"
    } else if acronym {
        "AEFHILMNORSX".contains(first)
    } else {
        "aeiouAEIOU".contains(first)
    };
    format!("{} {rest}", if an { "an" } else { "a" })
}

pub(super) fn cm(m: f64) -> String {
    format!("{:.0}", (m * 100.0).round())
}

/// A capacity as a label gives it: "330 ml", "1 L", "1.5 L".
pub(super) fn capacity(litres: f64) -> String {
    if litres < 1.0 {
        format!("{:.0} ml", (litres * 100.0).round() * 10.0)
    } else {
        let v = (litres * 10.0).round() / 10.0;
        if v.fract() == 0.0 { format!("{v:.0} L") } else { format!("{v:.1} L") }
    }
}
