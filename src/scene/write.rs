//! Writing a scene: a [`SceneFile`] as RON text that [`parse_scene`] reads back to an
//! equal file, and saving it after the checks `run` applies.

use std::path::Path;

use super::schema::SceneFile;
use super::{Scene, SceneErrors, parse_scene};

/// The scene as RON text, in the format `scenes/README.md` documents; [`parse_scene`]
/// reads it back to an equal [`SceneFile`].
pub fn scene_to_ron(file: &SceneFile) -> String {
    let config = ron::ser::PrettyConfig::new()
        .struct_names(true)
        .extensions(ron::extensions::Extensions::IMPLICIT_SOME);
    let body = ron::ser::to_string_pretty(file, config)
        .unwrap_or_else(|e| panic!("a scene always serialises: {e}"));
    format!("// Written by clusterspace; the format is documented in scenes/README.md.\n{body}\n")
}

/// Checks `file` as `run` would, then writes it to `path`; nothing is written if the
/// scene has errors.
pub fn save_scene(file: &SceneFile, path: &Path) -> Result<Scene, SceneErrors> {
    let text = scene_to_ron(file);
    let scene = parse_scene(&text, &path.display().to_string())?;
    std::fs::write(path, text).map_err(|e| {
        SceneErrors(vec![super::SceneError {
            file: path.display().to_string(),
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("cannot write the scene: {e}"),
            help: "check that the folder exists and is writable".into(),
        }])
    })?;
    Ok(scene)
}
