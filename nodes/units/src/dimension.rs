//! Dimensions (exponents of the SI base units) and units as a factor and offset to SI.

/// The SI base units a [`Dimension`] counts, in its order.
pub const BASE: [&str; 6] = ["m", "kg", "s", "A", "K", "mol"];

/// Exponents of the SI base units ([`BASE`]): density is `[-3, 1, 0, 0, 0, 0]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Dimension(pub [i8; 6]);

impl Dimension {
    /// A pure number (a ratio, a percentage, a friction coefficient).
    pub const NONE: Dimension = Dimension([0; 6]);

    pub fn is_none(self) -> bool {
        self == Self::NONE
    }

    /// `self · other^power`; `None` past an exponent of ±24 (no physical unit goes there).
    pub(crate) fn times(self, other: Dimension, power: i8) -> Option<Dimension> {
        let mut out = [0i8; 6];
        for (i, e) in out.iter_mut().enumerate() {
            let sum = self.0[i].checked_add(other.0[i].checked_mul(power)?)?;
            if sum.abs() > 24 {
                return None;
            }
            *e = sum;
        }
        Some(Dimension(out))
    }

    /// The coherent SI unit of this dimension, written so that [`parse`] reads it back:
    /// `kg/m^3`, `m·kg/(s^3·K)`, `s^-1`; empty for a pure number.
    pub fn si_unit(self) -> String {
        let power = |i: usize, e: i8| if e == 1 { BASE[i].to_string() } else { format!("{}^{e}", BASE[i]) };
        let up: Vec<String> = (0..6).filter(|&i| self.0[i] > 0).map(|i| power(i, self.0[i])).collect();
        let down: Vec<String> = (0..6).filter(|&i| self.0[i] < 0).map(|i| power(i, -self.0[i])).collect();
        match (up.is_empty(), down.len()) {
            (_, 0) => up.join("·"),
            (true, _) => (0..6).filter(|&i| self.0[i] < 0).map(|i| power(i, self.0[i])).collect::<Vec<_>>().join("·"),
            (false, 1) => format!("{}/{}", up.join("·"), down[0]),
            (false, _) => format!("{}/({})", up.join("·"), down.join("·")),
        }
    }

    /// What the dimension measures, where it has a common name: `density`, `pressure`.
    pub fn quantity(self) -> Option<&'static str> {
        QUANTITIES.iter().find(|(d, _)| *d == self.0).map(|(_, name)| *name)
    }

    /// The quantity's name, or the dimension as an SI unit: for messages.
    pub fn describe(self) -> String {
        match self.quantity() {
            Some(q) => q.to_string(),
            None => format!("a quantity in {}", self.si_unit()),
        }
    }
}

pub(crate) const QUANTITIES: &[([i8; 6], &str)] = &[
    ([0, 0, 0, 0, 0, 0], "a pure number"),
    ([1, 0, 0, 0, 0, 0], "a length"),
    ([0, 1, 0, 0, 0, 0], "a mass"),
    ([0, 0, 1, 0, 0, 0], "a time"),
    ([0, 0, 0, 1, 0, 0], "an electric current"),
    ([0, 0, 0, 0, 1, 0], "a temperature"),
    ([0, 0, 0, 0, 0, 1], "an amount of substance"),
    ([2, 0, 0, 0, 0, 0], "an area"),
    ([3, 0, 0, 0, 0, 0], "a volume"),
    ([-3, 1, 0, 0, 0, 0], "a density"),
    ([-2, 1, 0, 0, 0, 0], "an areal density"),
    ([-1, 1, 0, 0, 0, 0], "a linear density"),
    ([-1, 1, -2, 0, 0, 0], "a pressure or stress"),
    ([1, 1, -2, 0, 0, 0], "a force"),
    ([0, 1, -2, 0, 0, 0], "a force per length"),
    ([2, 1, -2, 0, 0, 0], "an energy"),
    ([2, 1, -3, 0, 0, 0], "a power"),
    ([1, 1, -3, 0, -1, 0], "a thermal conductivity"),
    ([0, 1, -3, 0, -1, 0], "a heat transfer coefficient"),
    ([2, 0, -2, 0, -1, 0], "a specific heat capacity"),
    ([0, 0, 0, 0, -1, 0], "a thermal expansion coefficient"),
    ([1, 0, -1, 0, 0, 0], "a speed"),
    ([1, 0, -2, 0, 0, 0], "an acceleration"),
    ([0, 0, -1, 0, 0, 0], "a frequency"),
    ([-1, 1, -1, 0, 0, 0], "a dynamic viscosity"),
    ([2, 0, -1, 0, 0, 0], "a kinematic viscosity or diffusivity"),
    ([0, 1, 0, 0, 0, -1], "a molar mass"),
    ([2, 1, -3, -1, 0, 0], "a voltage"),
    ([2, 1, -3, -2, 0, 0], "an electrical resistance"),
    ([3, 1, -3, -2, 0, 0], "an electrical resistivity"),
    ([-3, -1, 3, 2, 0, 0], "an electrical conductivity"),
];

/// A unit read from text: `si = value · factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub dimension: Dimension,
    pub factor: f64,
    pub offset: f64,
}

impl Unit {
    /// A pure number in itself.
    pub const ONE: Unit = Unit { dimension: Dimension::NONE, factor: 1.0, offset: 0.0 };

    pub fn to_si(self, value: f64) -> f64 {
        value * self.factor + self.offset
    }

    pub fn from_si(self, si: f64) -> f64 {
        (si - self.offset) / self.factor
    }

    /// `(factor, offset)` taking a value in `self` to one in `target` (of the same dimension):
    /// `value · factor + offset`.
    pub fn conversion_to(self, target: Unit) -> (f64, f64) {
        (clean(self.factor / target.factor), clean((self.offset - target.offset) / target.factor))
    }
}

/// `x` to 15 significant digits: the last bits of a product of factors (`g/cm³` is
/// 1e-3 / 1e-6 = 999.9999999999999) are noise, and `1000` is what a reader checks against.
pub(crate) fn clean(x: f64) -> f64 {
    format!("{x:.14e}").parse().unwrap_or(x)
}
