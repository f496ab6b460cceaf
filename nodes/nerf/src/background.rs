//! A learned background for views without masks: what a ray sees after leaving the field box,
//! as an environment map over field-space directions (latitude and longitude about the field's
//! up axis, +z), RGB through a sigmoid, bilinear between texels.
//!
//! A view with a mask teaches the field where the object ends (random backgrounds); a view
//! without one shows the room behind the object, and without a background model the field
//! fills the box with floaters to paint it. Far surroundings (walls, sky) are, to a camera
//! moving around an object, a function of direction alone, which this map represents; near
//! ones (the floor under the object) lie inside the box and become geometry, which the object
//! crop then removes (`n2p_scene::geometry::region`).

use serde::{Deserialize, Serialize};

use super::batch::AdamStep;

/// Texel rows from pole to pole; there are twice as many columns around.
pub const DEFAULT_ROWS: usize = 16;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvironmentMap {
    pub rows: usize,
    /// `rows * 2 * rows` texels, row by row from +z down, each an RGB logit.
    pub logits: Vec<[f32; 3]>,
}

/// A direction's four texels and their bilinear weights.
type Taps = [(usize, f32); 4];

fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// The inverse of the sigmoid, kept off its infinities.
fn logit(c: f32) -> f32 {
    let c = c.clamp(0.02, 0.98);
    (c / (1.0 - c)).ln()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl EnvironmentMap {
    /// A uniform mid-grey map (logit 0).
    pub fn new(rows: usize) -> Self {
        let rows = rows.max(2);
        Self { rows, logits: vec![[0.0; 3]; rows * 2 * rows] }
    }

    /// A map whose every texel is the median colour of the samples (direction, RGB) seen
    /// through it, and texels no sample reaches the median of all: what a photo shows in a
    /// direction is mostly the surroundings (the object fills a part of some views only), so
    /// training starts near the answer. Without this the untrained field, opaque everywhere,
    /// hides the map and paints the surroundings into the box itself.
    pub fn from_samples(rows: usize, samples: impl IntoIterator<Item = ([f32; 3], [f32; 3])>) -> Self {
        let mut map = Self::new(rows);
        let mut seen: Vec<[Vec<f32>; 3]> = (0..map.logits.len()).map(|_| [Vec::new(), Vec::new(), Vec::new()]).collect();
        let mut all: [Vec<f32>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for (d, rgb) in samples {
            let nearest = map.taps(d).into_iter().fold((0, -1.0f32), |best, t| if t.1 > best.1 { t } else { best }).0;
            for k in 0..3 {
                seen[nearest][k].push(rgb[k]);
                all[k].push(rgb[k]);
            }
        }
        let fallback = all.map(|mut v| median(&mut v).unwrap_or(0.5));
        for (t, s) in map.logits.iter_mut().zip(&mut seen) {
            for k in 0..3 {
                t[k] = logit(median(&mut s[k]).unwrap_or(fallback[k]));
            }
        }
        map
    }

    pub fn cols(&self) -> usize {
        2 * self.rows
    }

    /// Texel centres sit at ((c + 0.5) / cols) of the turn and ((r + 0.5) / rows) of the
    /// half-turn from +z; longitude wraps, latitude clamps at the poles.
    fn taps(&self, d: [f32; 3]) -> Taps {
        let (rows, cols) = (self.rows as f32, self.cols() as f32);
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let theta = (d[2] / len).clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
        let phi = d[1].atan2(d[0]) / std::f32::consts::TAU + 0.5;
        let y = (theta * rows - 0.5).clamp(0.0, rows - 1.0);
        let x = phi * cols - 0.5;
        let (y0, fy) = (y.floor(), y - y.floor());
        let (x0, fx) = (x.floor(), x - x.floor());
        let r0 = y0 as usize;
        let r1 = (r0 + 1).min(self.rows - 1);
        let wrap = |c: f32| (c.rem_euclid(cols) as usize) % self.cols();
        let (c0, c1) = (wrap(x0), wrap(x0 + 1.0));
        let at = |r: usize, c: usize| r * self.cols() + c;
        [(at(r0, c0), (1.0 - fx) * (1.0 - fy)), (at(r0, c1), fx * (1.0 - fy)), (at(r1, c0), (1.0 - fx) * fy), (at(r1, c1), fx * fy)]
    }

    /// The colour seen along direction `d` (need not be unit).
    pub fn color(&self, d: [f32; 3]) -> [f32; 3] {
        let mut out = [0.0f32; 3];
        for (i, w) in self.taps(d) {
            for (o, l) in out.iter_mut().zip(self.logits[i]) {
                *o += w * sigmoid(l);
            }
        }
        out
    }

    /// Adds dL/dlogit to `grads` (one per texel) from dL/dcolour along `d`.
    pub fn backward(&self, d: [f32; 3], d_color: [f32; 3], grads: &mut [[f32; 3]]) {
        for (i, w) in self.taps(d) {
            for k in 0..3 {
                let s = sigmoid(self.logits[i][k]);
                grads[i][k] += d_color[k] * w * s * (1.0 - s);
            }
        }
    }
}

/// The map with its Adam moments, for training.
pub struct TrainedBackground {
    pub map: EnvironmentMap,
    m: Vec<[f32; 3]>,
    v: Vec<[f32; 3]>,
}

impl TrainedBackground {
    pub fn new(map: EnvironmentMap) -> Self {
        let n = map.logits.len();
        Self { map, m: vec![[0.0; 3]; n], v: vec![[0.0; 3]; n] }
    }

    pub fn step(&mut self, adam: &AdamStep, grads: &[[f32; 3]]) {
        for (i, g) in grads.iter().enumerate() {
            for (k, &gk) in g.iter().enumerate() {
                if gk == 0.0 && self.m[i][k] == 0.0 {
                    continue;
                }
                adam.apply(&mut self.map.logits[i][k], &mut self.m[i][k], &mut self.v[i][k], gk);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` directions spread evenly over the sphere (a golden-angle spiral).
    fn spiral(n: usize) -> Vec<[f32; 3]> {
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let a = i as f32 * 2.399_963;
                [r * a.cos(), r * a.sin(), z]
            })
            .collect()
    }

    #[test]
    fn a_map_from_samples_starts_at_each_directions_median_colour() {
        let sky = |d: [f32; 3]| if d[2] > 0.0 { [0.2, 0.4, 0.9] } else { [0.5, 0.3, 0.1] };
        // A fifth of the samples see an object (white) instead.
        let samples = spiral(4000).into_iter().enumerate().map(|(i, d)| (d, if i % 5 == 0 { [1.0; 3] } else { sky(d) }));
        let map = EnvironmentMap::from_samples(8, samples);
        for d in [[0.5, 0.5, 0.7], [-0.4, 0.6, -0.7]] {
            let (c, t) = (map.color(d), sky(d));
            assert!((0..3).all(|k| (c[k] - t[k]).abs() < 0.03), "{c:?} against {t:?}");
        }
        // No samples at all: mid-grey.
        assert_eq!(EnvironmentMap::from_samples(4, []).color([0.0, 0.0, 1.0]), [0.5; 3]);
    }

    #[test]
    fn the_backward_pass_matches_finite_differences() {
        let mut map = EnvironmentMap::new(4);
        for (i, t) in map.logits.iter_mut().enumerate() {
            *t = [(i as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), i as f32 * 0.01 - 0.2];
        }
        let d_color = [0.3, -1.2, 0.8];
        let loss = |m: &EnvironmentMap, d: [f32; 3]| {
            let c = m.color(d);
            c[0] * d_color[0] + c[1] * d_color[1] + c[2] * d_color[2]
        };
        for d in [[0.3, -0.5, 0.8], [-1.0, 0.01, -0.2], [0.0, 0.0, 1.0], [0.2, 0.9, -0.99]] {
            let mut grads = vec![[0.0; 3]; map.logits.len()];
            map.backward(d, d_color, &mut grads);
            for (i, g) in grads.iter().enumerate() {
                for (k, &gk) in g.iter().enumerate() {
                    let h = 1e-2;
                    let mut up = map.clone();
                    up.logits[i][k] += h;
                    let mut down = map.clone();
                    down.logits[i][k] -= h;
                    let fd = (loss(&up, d) - loss(&down, d)) / (2.0 * h);
                    assert!((fd - gk).abs() < 1e-4, "texel {i}.{k} along {d:?}: {gk} vs {fd}");
                }
            }
        }
    }

    #[test]
    fn the_weights_of_a_direction_sum_to_one_and_longitude_wraps() {
        let map = EnvironmentMap::new(8);
        for d in [[1.0, 0.0, 0.0], [-1.0, -1e-6, 0.3], [-1.0, 1e-6, 0.3], [0.0, 0.0, -1.0]] {
            let taps = map.taps(d);
            let total: f32 = taps.iter().map(|t| t.1).sum();
            assert!((total - 1.0).abs() < 1e-6);
            assert!(taps.iter().all(|(i, _)| *i < map.logits.len()));
        }
        // Either side of the seam (longitude ±π) reads the same texels.
        let (a, b) = (map.taps([-1.0, -1e-6, 0.3]), map.taps([-1.0, 1e-6, 0.3]));
        let mut ia: Vec<usize> = a.iter().filter(|t| t.1 > 0.01).map(|t| t.0).collect();
        let mut ib: Vec<usize> = b.iter().filter(|t| t.1 > 0.01).map(|t| t.0).collect();
        ia.sort();
        ib.sort();
        assert_eq!(ia, ib);
    }

    #[test]
    fn training_learns_a_sky_above_and_a_ground_below() {
        let mut bg = TrainedBackground::new(EnvironmentMap::new(8));
        let dirs = spiral(400);
        let truth = |d: [f32; 3]| if d[2] > 0.0 { [0.2, 0.4, 0.9] } else { [0.5, 0.3, 0.1] };
        for step in 0..400 {
            let mut grads = vec![[0.0; 3]; bg.map.logits.len()];
            for d in &dirs {
                let (c, t) = (bg.map.color(*d), truth(*d));
                bg.map.backward(*d, [c[0] - t[0], c[1] - t[1], c[2] - t[2]], &mut grads);
            }
            bg.step(&AdamStep::new(step, 0.05), &grads);
        }
        for d in [[0.5, 0.5, 0.7], [-0.4, 0.6, -0.7]] {
            let (c, t) = (bg.map.color(d), truth(d));
            assert!((0..3).all(|k| (c[k] - t[k]).abs() < 0.05), "{c:?} against {t:?}");
        }
    }
}
