//! ABO-500-style datasets: `splits.json` (`train`/`val`/`test` scene lists),
//! `filtered_product_weights.json` (`{"<ASIN>": kg}`) and `scenes/<ASIN>_<marketplace>/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{SceneError, file_error as err};

#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub root: PathBuf,
    pub splits: BTreeMap<String, Vec<String>>,
    pub weights: BTreeMap<String, f64>,
}

impl Dataset {
    pub fn open(root: &Path) -> Result<Self, SceneError> {
        let splits_path = root.join("splits.json");
        let text = std::fs::read_to_string(&splits_path).map_err(|e| err(&splits_path, format!("cannot read: {e}")))?;
        let splits: BTreeMap<String, Vec<String>> =
            serde_json::from_str(&text).map_err(|e| err(&splits_path, format!("expected {{\"split\": [\"scene\", ..]}}: {e}")))?;
        let weights = read_weights(&root.join("filtered_product_weights.json"))?;
        Ok(Self { root: root.to_path_buf(), splits, weights })
    }

    pub fn scene_dir(&self, scene: &str) -> PathBuf {
        self.root.join("scenes").join(scene)
    }

    /// The scene's true mass, by its [`asin`].
    pub fn mass(&self, scene: &str) -> Option<f64> {
        self.weights.get(asin(scene)).copied()
    }

    pub fn split(&self, name: &str) -> Option<&[String]> {
        self.splits.get(name).map(Vec::as_slice)
    }
}

/// A scene's ASIN: its name (`<ASIN>_<marketplace>`) up to the first `_`.
pub fn asin(scene: &str) -> &str {
    scene.split('_').next().unwrap_or(scene)
}

pub fn read_weights(path: &Path) -> Result<BTreeMap<String, f64>, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let w: BTreeMap<String, f64> = serde_json::from_str(&text).map_err(|e| err(path, format!("expected {{\"ASIN\": kg}}: {e}")))?;
    if let Some((k, v)) = w.iter().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
        return Err(err(path, format!("the mass of `{k}` is {v}; masses must be positive")));
    }
    Ok(w)
}

/// For a scene at `<dataset>/scenes/<name>`, the dataset's weights, if it has any.
pub fn weights_for_scene(scene_dir: &Path) -> Result<Option<BTreeMap<String, f64>>, SceneError> {
    match weights_path_for_scene(scene_dir) {
        Some(path) if path.is_file() => read_weights(&path).map(Some),
        _ => Ok(None),
    }
}

/// Where a scene of an ABO-500 layout (`<root>/scenes/<id>/`) finds its dataset's weights,
/// `<root>/filtered_product_weights.json`, whether or not the file exists: the one file outside
/// the scene's folder that loading it reads.
pub fn weights_path_for_scene(scene_dir: &Path) -> Option<std::path::PathBuf> {
    let scenes = scene_dir.parent()?;
    if scenes.file_name().is_none_or(|n| n != "scenes") {
        return None;
    }
    Some(scenes.parent()?.join("filtered_product_weights.json"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opens_an_abo_layout_and_looks_masses_up_by_asin() {
        let d = tempfile::tempdir().expect("tmp");
        std::fs::write(d.path().join("splits.json"), r#"{"train": [], "val": [], "test": ["B07X_US", "B08Y_UK"]}"#).expect("w");
        std::fs::write(d.path().join("filtered_product_weights.json"), r#"{"B07X": 1.5, "B08Y": 20.0}"#).expect("w");
        std::fs::create_dir_all(d.path().join("scenes/B07X_US")).expect("mkdir");
        let ds = Dataset::open(d.path()).expect("opens");
        assert_eq!(ds.split("test").map(<[String]>::len), Some(2));
        assert_eq!(ds.mass("B07X_US"), Some(1.5));
        assert_eq!(ds.mass("B09Z_US"), None);
        let w = weights_for_scene(&ds.scene_dir("B07X_US")).expect("reads").expect("found");
        assert_eq!(w.get("B08Y"), Some(&20.0));
        std::fs::write(d.path().join("filtered_product_weights.json"), r#"{"B07X": -1}"#).expect("w");
        assert!(Dataset::open(d.path()).is_err());
    }
}
