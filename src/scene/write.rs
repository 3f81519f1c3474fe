//! Writing a scene: a [`SceneFile`] as RON text that [`parse_scene`] reads back to an
//! equal file, and saving it after the checks `run` applies.

use std::path::Path;

use super::schema::SceneFile;
use super::{Scene, SceneErrors, parse_scene};

/// The scene as RON text, in the format `scenes/README.md` documents and in its style:
/// fields at their defaults left out, one obstacle, robot and fault a line, each cluster's
/// sections a line each. [`parse_scene`] reads it back to an equal [`SceneFile`].
pub fn scene_to_ron(file: &SceneFile) -> String {
    // The scene without its clusters, at two levels: the scene's fields, then one line
    // for each obstacle, robot or fault.
    let outline = SceneFile {
        clusters: Vec::new(),
        ..file.clone()
    };
    let mut body = to_ron(&outline, 2);
    let clusters: String = file
        .clusters
        .iter()
        .map(|cluster| {
            // A cluster at one level: its fields a line each (the extensions are the
            // file's, written once at its top).
            let text = to_ron(cluster, 1);
            let indented: Vec<String> = text
                .lines()
                .filter(|line| !line.starts_with("#!["))
                .map(|line| format!("        {line}"))
                .collect();
            format!("{},\n", indented.join("\n"))
        })
        .collect();
    // The scene by its name, as the guide opens it.
    if let Some(fields) = body.strip_prefix("#![enable(implicit_some)]\n(\n") {
        body = format!("#![enable(implicit_some)]\nScene(\n{fields}");
    }
    body = body.replacen(
        "\n    clusters: [],\n",
        &format!("\n    clusters: [\n{clusters}    ],\n"),
        1,
    );
    format!("// Written by clusterspace; the format is documented in scenes/README.md.\n{body}\n")
}

/// `value` as pretty RON without struct names (as the guide writes it), optional fields
/// without `Some`, and everything below `depth` levels on one line.
fn to_ron<T: serde::Serialize>(value: &T, depth: usize) -> String {
    let config = ron::ser::PrettyConfig::new()
        .struct_names(false)
        .depth_limit(depth)
        .extensions(ron::extensions::Extensions::IMPLICIT_SOME);
    // The variants' parameters unwrapped as the reader expects ([`super::ron_options`]),
    // with no header of their own: the file's is `implicit_some`'s alone, as it has always
    // been, and the reader takes both.
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES)
        .to_string_pretty(value, config)
        .unwrap_or_else(|e| panic!("a scene always serialises: {e}"))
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
