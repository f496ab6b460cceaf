//! `ground_truth`: a scene's true mass as a value to evaluate against.

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{Geometry, ScalarRange};

kind_params! {
    pub struct Params {
        /// skip: a scene without ground truth gives an absent value, which `evaluate` skips and lists; error: it fails the node
        when_missing: String = (ParamType::Choice { options: vec!["skip".into(), "error".into()] }, Some(Value::Str("skip".into()))),
    }
}

/// `ground_truth`: a scene's true mass (from its ground_truth.json, or the ABO dataset's weights
/// file) as a value to evaluate against.
pub struct GroundTruthKind {
    schema: NodeSchema,
}

impl GroundTruthKind {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "ground_truth",
            3,
            "A scene's true mass, from its ground_truth.json or the ABO dataset's filtered_product_weights.json, and its true geometry where known (synthetic scenes: enclosed volume, surface area, material volume); for a scene without a mass, an absent value that `evaluate` skips (or an error).",
        )
        .params::<Params>()
        .input("scene", types::SCENE, "a scene")
        .output("mass", types::SCALAR_RANGE, "the true mass in kg (absent when the scene has none)")
        .output("geometry", types::GEOMETRY, "the true geometry (absent when the scene has none: a real capture)");
        Self { schema }
    }
}

impl Default for GroundTruthKind {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for GroundTruthKind {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let scene = n2p_scene::Scene::from_artifact(ctx.input("scene")?)?;
        let geometry = match scene.header.ground_truth.as_ref().and_then(|g| g.geometry.map(|t| (t, g.source.clone()))) {
            Some((t, source)) => Geometry {
                format: Geometry::FORMAT,
                object: Some(scene.header.name.clone()),
                source: format!("ground truth ({source})"),
                enclosed_volume_m3: t.enclosed_volume_m3,
                surface_area_m2: t.surface_area_m2,
                material_volume_m3: t.material_volume_m3,
                materials: Vec::new(),
                shell_mass_kg: Some(t.shell_mass_kg),
                solid_mass_kg: Some(t.solid_mass_kg),
                absent: None,
            },
            None => Geometry::absent(Some(scene.header.name.clone()), format!("scene `{}` has no geometry truth", scene.header.name)),
        };
        let geometry = ("geometry".to_string(), geometry.to_bytes());
        let gt = scene.header.ground_truth.as_ref().and_then(|g| g.mass_kg.map(|m| (m, g.source.clone())));
        let Some((mass, source)) = gt else {
            let problem = format!("scene `{}` has no ground-truth mass", scene.header.name);
            if p.when_missing.as_str() == "error" {
                return Err(NodeError::failed_with_help(
                    problem,
                    "add a ground_truth.json with mass_kg beside transforms.json, or set when_missing to skip",
                ));
            }
            ctx.note(format!("{problem}: the evaluation skips it"));
            let out = ScalarRange::absent("mass", "kg", Some(scene.header.name.clone()), problem);
            return Ok(Outputs::from([("mass".to_string(), out.to_bytes()), geometry]));
        };
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: "mass".into(),
            unit: "kg".into(),
            low: mass,
            high: mass,
            object: Some(scene.header.name.clone()),
            method: Some(format!("ground truth ({source})")),
            absent: None,
        };
        Ok(Outputs::from([("mass".to_string(), out.to_bytes()), geometry]))
    }
}
