//! `metrics` (the paper's metrics over objects, and the objects skipped) and `point_metrics`
//! (a per-point field against per-point truth). Computed in `crate::metrics`.

use serde::{Deserialize, Serialize};

/// One object's errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMetrics {
    pub object: Option<String>,
    pub truth: f64,
    pub predicted: f64,
    pub low: f64,
    pub high: f64,
    pub ade: f64,
    pub alde: f64,
    pub ape: f64,
    pub mnre: f64,
    /// Whether the truth lies in [low, high] (both clamped as the prediction is).
    #[serde(default)]
    pub covered: bool,
    /// log10(high / low) of the clamped range.
    #[serde(default)]
    pub log10_width: f64,
    /// Winkler's interval score of the clamped range on log10 values (lower is better).
    #[serde(default)]
    pub interval_score: f64,
    /// The geometry errors, where the geometry was measured and its truth is known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<GeometryErrors>,
}

/// One object's geometry errors: measured over true, minus one, and the mass the measured
/// geometry gives with the true materials (shells scale with the area, solids with the
/// enclosed volume) over the true mass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeometryErrors {
    pub area_error: f64,
    pub enclosed_volume_error: f64,
    pub material_volume_error: f64,
    pub geometry_mass_ratio: f64,
}

/// Means over `count` objects; with none evaluated they are NaN, written as JSON `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub format: u32,
    pub property: String,
    pub unit: String,
    pub count: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub ade: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub alde: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub ape: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mnre: f64,
    /// The share of objects whose truth lies in the predicted range.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub coverage: f64,
    /// The mean log10 width of the ranges.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub log10_width: f64,
    /// The mean interval score (log10), for ranges meant to hold the truth with probability
    /// `1 - interval_alpha`.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub interval_score: f64,
    #[serde(default)]
    pub interval_alpha: f64,
    /// Geometry error means over the objects that have them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<GeometrySummary>,
    pub objects: Vec<ObjectMetrics>,
    /// Objects without a true value, and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<SkippedObject>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedObject {
    pub object: Option<String>,
    pub reason: String,
}

/// Means of the geometry errors: median absolute relative errors of area and volumes, and the
/// mean |ln| of the geometry mass ratio (the geometry's share of the ALDE).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeometrySummary {
    pub count: usize,
    pub median_abs_area_error: f64,
    pub median_abs_enclosed_volume_error: f64,
    pub median_abs_material_volume_error: f64,
    pub geometry_alde: f64,
}

fn nan() -> f64 {
    f64::NAN
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// `point_metrics` artifacts: how a per-point property field agrees with a scene's per-point
/// truth (synthetic scenes): PRA, the paper's metric for friction and hardness, and the mean
/// absolute error of the range centres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointMetrics {
    pub format: u32,
    pub property: String,
    pub unit: String,
    pub object: Option<String>,
    /// True points matched to a field point within the distance.
    pub count: usize,
    /// True points with no field point near enough.
    pub unmatched: usize,
    pub pra: Option<f64>,
    pub mean_abs_error: Option<f64>,
    /// Why nothing was evaluated (no per-point truth for this property).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absent: Option<String>,
}
