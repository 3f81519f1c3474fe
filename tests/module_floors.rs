//! Tests that the library's modules stand in floors and every `crate::` path in a module
//! (code or doc link) names a module on a lower floor: no import back up, none through
//! the crate root's re-exports (`crate::ClusterSpacePlugins` is the top of the crate, not
//! its `plugins` module), and so no circle; and that inside a folder the files that name
//! one another (`super::file::`) form no circle either. A concept's switches live with
//! the concept that obeys them (a sensor's blackout with the sensors, the lost-controller
//! flag with control), and a layer above (faults, the scene format) drives the layers
//! below through their own types.

use std::path::Path;

/// Each module of `src/` and its floor, lowest first.
const FLOORS: [(&str, u32); 11] = [
    ("math", 0),
    ("sim", 1),
    ("shapes", 1),
    ("chassis", 2),
    ("sensors", 2),
    ("control", 3),
    ("faults", 4),
    ("metrics", 4),
    ("scene", 5),
    ("plugins", 5),
    ("runner", 6),
];

fn floor(module: &str) -> Option<u32> {
    FLOORS.iter().find(|(m, _)| *m == module).map(|(_, f)| *f)
}

/// The text of every `.rs` file of `module` (a folder or a file under `src/`).
fn sources(module: &str) -> Vec<(String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let file = src.join(format!("{module}.rs"));
    if file.is_file() {
        return vec![(
            file.display().to_string(),
            std::fs::read_to_string(&file).unwrap(),
        )];
    }
    let mut out = Vec::new();
    let mut folders = vec![src.join(module)];
    while let Some(folder) = folders.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                folders.push(path);
            } else if path.extension().is_some_and(|x| x == "rs") {
                out.push((
                    path.display().to_string(),
                    std::fs::read_to_string(&path).unwrap(),
                ));
            }
        }
    }
    out
}

#[test]
fn every_module_imports_only_modules_on_lower_floors() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    // Every module of the library has a floor.
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if name != "lib" {
            assert!(floor(&name).is_some(), "src/{name} has no floor in FLOORS");
        }
    }
    let mut upward = Vec::new();
    for (module, own) in FLOORS {
        for (file, text) in sources(module) {
            for (line_number, line) in text.lines().enumerate() {
                for (at, _) in line.match_indices("crate::") {
                    let name: String = line[at + 7..]
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    if name.starts_with(|c: char| c.is_ascii_uppercase()) {
                        upward.push(format!(
                            "{file}:{}: {module} names crate::{name}, the crate root's \
                             re-export: name it from its own module",
                            line_number + 1
                        ));
                        continue;
                    }
                    if let Some(other) = floor(&name)
                        && name != module
                        && other >= own
                    {
                        upward.push(format!(
                            "{file}:{}: {module} (floor {own}) names crate::{name} (floor {other})",
                            line_number + 1
                        ));
                    }
                }
            }
        }
    }
    assert!(
        upward.is_empty(),
        "imports that do not run down:\n{}",
        upward.join("\n")
    );
}

/// The circles among the files of the folder module `module` that name one another as
/// `super::file::`, each as its files in order.
fn circles_within(module: &str) -> Vec<Vec<String>> {
    let sources = sources(module);
    let stem = |file: &str| {
        Path::new(file)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .to_string()
    };
    let files: Vec<String> = sources.iter().map(|(f, _)| stem(f)).collect();
    let mut names: Vec<(String, Vec<String>)> = Vec::new();
    for (file, text) in &sources {
        let mut named: Vec<String> = text
            .match_indices("super::")
            .map(|(at, _)| {
                text[at + 7..]
                    .chars()
                    .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                    .collect::<String>()
            })
            .filter(|name| text.contains(&format!("super::{name}::")))
            .filter(|name| files.contains(name) && *name != stem(file) && name != "mod")
            .collect();
        named.sort();
        named.dedup();
        names.push((stem(file), named));
    }
    let mut circles = Vec::new();
    // From every file, a depth-first walk that reports a path back to where it began.
    for (start, _) in &names {
        let mut stack = vec![vec![start.clone()]];
        while let Some(path) = stack.pop() {
            let last = path.last().unwrap();
            let next = names
                .iter()
                .find(|(f, _)| f == last)
                .map_or(&[][..], |(_, n)| n);
            for n in next {
                if n == start {
                    let mut circle = path.clone();
                    circle.push(n.clone());
                    circles.push(circle);
                } else if !path.contains(n) && n > start {
                    let mut longer = path.clone();
                    longer.push(n.clone());
                    stack.push(longer);
                }
            }
        }
    }
    circles
}

#[test]
fn no_files_of_a_folder_name_one_another_in_a_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = Vec::new();
    for (module, _) in FLOORS {
        if src.join(module).is_dir() {
            for circle in circles_within(module) {
                found.push(format!("src/{module}/: {}", circle.join(" -> ")));
            }
        }
    }
    assert!(found.is_empty(), "circles:\n{}", found.join("\n"));
}
