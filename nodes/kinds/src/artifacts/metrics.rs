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
