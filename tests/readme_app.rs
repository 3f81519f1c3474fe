//! Tests that the smallest app in README.md is the one `ClusterSpacePlugins`' doctest
//! compiles, so the README's code cannot drift from code that builds.

const README: &str = include_str!("../README.md");
const PLUGINS: &str = include_str!("../src/plugins.rs");

#[test]
fn the_readmes_smallest_app_is_the_doctested_one() {
    let start = README.find("```rust\n").expect("a rust block in README.md") + 8;
    let end = start + README[start..].find("```").unwrap();
    let readme_code: Vec<&str> = README[start..end].lines().collect();
    let doc_start = PLUGINS.find("/// ```\n").expect("the doctest") + 8;
    let doc_end = doc_start + PLUGINS[doc_start..].find("/// ```").unwrap();
    let doc_code: Vec<String> = PLUGINS[doc_start..doc_end]
        .lines()
        .map(|l| {
            l.trim_start_matches("///")
                .strip_prefix(' ')
                .unwrap_or("")
                .to_string()
        })
        .collect();
    assert_eq!(readme_code, doc_code, "README.md and src/plugins.rs differ");
}
