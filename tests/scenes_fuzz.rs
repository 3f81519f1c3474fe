//! Fuzzed scene input: arbitrary bytes, arbitrary RON values built from the scene format's
//! own field names, and structured mutations of every shipped scene (deleted spans, bad
//! numbers, duplicated and swapped lines, truncation, huge lists, deep nesting). The parser
//! and checker must never panic or overflow the stack: every input is a scene or a list of
//! errors, each naming the file and a line and column inside it.
//!
//! CI runs a short budget (256 cases a property). A long run:
//! `PROPTEST_CASES=1000000 cargo test --release --test scenes_fuzz`.
#![cfg(feature = "sim")]

use std::path::Path;

use clusterspace::scene::parse_scene;
use proptest::prelude::*;

/// The file name the fuzzed text is parsed under.
const ORIGIN: &str = "fuzzed.ron";

/// Cases a property runs: `PROPTEST_CASES`, or 256.
fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(256);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Every shipped scene's text.
fn shipped_texts() -> Vec<String> {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut paths: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect()
}

/// Every identifier the shipped scenes use (field names, enum variants), for RON values
/// that look like scenes.
fn vocabulary() -> Vec<String> {
    let mut words: Vec<String> = shipped_texts()
        .iter()
        .flat_map(|text| {
            text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .filter(|w| w.chars().next().is_some_and(|c| c.is_ascii_alphabetic()))
                .map(str::to_string)
                .collect::<Vec<_>>()
        })
        .collect();
    words.sort();
    words.dedup();
    words
}

/// Parses `text` and asserts the outcome is a scene or well-formed, located errors.
fn assert_scene_or_located_errors(text: &str) -> Result<(), TestCaseError> {
    if let Err(errors) = parse_scene(text, ORIGIN) {
        prop_assert!(!errors.0.is_empty(), "an Err without errors");
        let lines = text.lines().count().max(1) + 1;
        for e in &errors.0 {
            prop_assert_eq!(&e.file, ORIGIN);
            prop_assert!(
                e.line >= 1 && e.line <= lines && e.column >= 1,
                "error outside the text ({} lines): {}",
                lines,
                e
            );
            prop_assert!(!e.message.is_empty(), "an error without a message: {}", e);
        }
    }
    Ok(())
}

/// Numbers a field should refuse or survive.
const BAD_NUMBERS: &[&str] = &[
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "-1",
    "0",
    "-0.0",
    "0.0",
    "99999999999999999999999",
    "18446744073709551616",
    "1.0.0",
    "-",
    ".",
    "1e",
    "0x7f",
];

/// One edit of a scene's text.
#[derive(Debug, Clone)]
enum Mutation {
    /// Removes `len` bytes from the fraction `at` of the text.
    DeleteSpan { at: f64, len: usize },
    /// Replaces the `index`-th number (modulo their count) with a bad one.
    BadNumber { index: usize, number: usize },
    /// Repeats a line.
    DuplicateLine { line: usize },
    /// Swaps two lines.
    SwapLines { a: usize, b: usize },
    /// Cuts the text at the fraction `at`.
    Truncate { at: f64 },
    /// Repeats the element after the `index`-th `[` `times` times.
    HugeList { index: usize, times: usize },
    /// Opens `depth` brackets at the fraction `at`.
    DeepNesting { at: f64, depth: usize, square: bool },
    /// Inserts a short arbitrary string at the fraction `at`.
    Insert { at: f64, text: String },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0.0..1.0, 1usize..200).prop_map(|(at, len)| Mutation::DeleteSpan { at, len }),
        (any::<usize>(), 0..BAD_NUMBERS.len())
            .prop_map(|(index, number)| Mutation::BadNumber { index, number }),
        any::<usize>().prop_map(|line| Mutation::DuplicateLine { line }),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines { a, b }),
        (0.0..1.0).prop_map(|at| Mutation::Truncate { at }),
        (any::<usize>(), 1usize..5_000)
            .prop_map(|(index, times)| Mutation::HugeList { index, times }),
        (0.0..1.0, 1usize..5_000, any::<bool>())
            .prop_map(|(at, depth, square)| Mutation::DeepNesting { at, depth, square }),
        (0.0..1.0, "[ -~]{0,12}").prop_map(|(at, text)| Mutation::Insert { at, text }),
    ]
}

/// The nearest char boundary of `text` at or below the fraction `at`.
fn position(text: &str, at: f64) -> usize {
    let mut i = ((text.len() as f64) * at) as usize;
    while i > 0 && !text.is_char_boundary(i) {
        i -= 1;
    }
    i.min(text.len())
}

/// `text` with `mutation` applied.
fn apply(text: &str, mutation: &Mutation) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match mutation {
        Mutation::DeleteSpan { at, len } => {
            let start = position(text, *at);
            let mut end = (start + len).min(text.len());
            while !text.is_char_boundary(end) {
                end += 1;
            }
            format!("{}{}", &text[..start], &text[end..])
        }
        Mutation::BadNumber { index, number } => {
            let spans: Vec<(usize, usize)> = number_spans(text);
            if spans.is_empty() {
                return text.to_string();
            }
            let (start, end) = spans[index % spans.len()];
            format!("{}{}{}", &text[..start], BAD_NUMBERS[*number], &text[end..])
        }
        Mutation::DuplicateLine { line } => {
            let i = line % lines.len().max(1);
            let mut out = lines.clone();
            if let Some(l) = lines.get(i) {
                out.insert(i, l);
            }
            out.join("\n")
        }
        Mutation::SwapLines { a, b } => {
            let mut out = lines.clone();
            if !out.is_empty() {
                let n = out.len();
                out.swap(a % n, b % n);
            }
            out.join("\n")
        }
        Mutation::Truncate { at } => text[..position(text, *at)].to_string(),
        Mutation::HugeList { index, times } => {
            let opens: Vec<usize> = text.match_indices('[').map(|(i, _)| i).collect();
            if opens.is_empty() {
                return text.to_string();
            }
            let start = opens[index % opens.len()] + 1;
            let element_end = text[start..]
                .find([',', ']'])
                .map_or(text.len(), |i| start + i);
            let element = text[start..element_end].trim();
            let element = if element.is_empty() { "0" } else { element };
            let repeated = format!("{element}, ").repeat(*times);
            format!("{}{repeated}{}", &text[..start], &text[start..])
        }
        Mutation::DeepNesting { at, depth, square } => {
            let i = position(text, *at);
            let open = if *square { "[" } else { "(" };
            format!("{}{}{}", &text[..i], open.repeat(*depth), &text[i..])
        }
        Mutation::Insert { at, text: inserted } => {
            let i = position(text, *at);
            format!("{}{inserted}{}", &text[..i], &text[i..])
        }
    }
}

/// Byte spans of the numbers in `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if starts {
            let start = if i > 0 && bytes[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            let mut end = i;
            while end < bytes.len()
                && (bytes[end].is_ascii_digit() || matches!(bytes[end], b'.' | b'e' | b'E' | b'-'))
            {
                end += 1;
            }
            spans.push((start, end));
            i = end;
        } else {
            i += 1;
        }
    }
    spans
}

/// A RON value of at most `depth` levels, with identifiers from `words`.
fn ron_value(words: Vec<String>) -> impl Strategy<Value = String> {
    let word = proptest::sample::select(words);
    let leaf = prop_oneof![
        any::<f64>().prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        proptest::sample::select(BAD_NUMBERS).prop_map(str::to_string),
        "[a-z ]{0,8}".prop_map(|s| format!("{s:?}")),
        any::<bool>().prop_map(|b| b.to_string()),
        word.clone(),
    ];
    leaf.prop_recursive(6, 64, 8, move |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6)
                .prop_map(|v| format!("[{}]", v.join(", "))),
            proptest::collection::vec(inner.clone(), 0..6)
                .prop_map(|v| format!("({})", v.join(", "))),
            (
                proptest::option::of(word.clone()),
                proptest::collection::vec((word.clone(), inner.clone()), 0..8)
            )
                .prop_map(|(name, fields)| {
                    let body: Vec<String> =
                        fields.iter().map(|(k, v)| format!("{k}: {v}")).collect();
                    format!("{}({})", name.unwrap_or_default(), body.join(", "))
                }),
            (word.clone(), inner.clone()).prop_map(|(variant, v)| format!("{variant}({v})")),
        ]
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_bytes_are_a_scene_or_located_errors(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        assert_scene_or_located_errors(&String::from_utf8_lossy(&bytes))?;
    }

    #[test]
    fn arbitrary_ron_values_are_a_scene_or_located_errors(value in ron_value(vocabulary())) {
        assert_scene_or_located_errors(&value)?;
    }

    #[test]
    fn mutated_shipped_scenes_are_a_scene_or_located_errors(
        scene in 0usize..64,
        mutations in proptest::collection::vec(mutation(), 1..4),
    ) {
        let texts = shipped_texts();
        let mut text = texts[scene % texts.len()].clone();
        for m in &mutations {
            text = apply(&text, m);
        }
        assert_scene_or_located_errors(&text)?;
    }
}

#[test]
fn a_scene_nested_a_million_deep_is_refused_without_overflowing_the_stack() {
    let text = format!("{}{}", "[".repeat(1_000_000), "]".repeat(1_000_000));
    let errors = parse_scene(&text, ORIGIN).expect_err("not a scene");
    assert_eq!(errors.0[0].line, 1);
}

/// Regression: each error of a long list was located by scanning the source from its
/// start, so 16,000 bad obstacles took 91 s to report (release build).
#[test]
fn sixteen_thousand_bad_obstacles_are_each_reported_at_their_own_line() {
    let text = shipped_texts()
        .into_iter()
        .find(|t| t.contains("name: \"paper_iv_b_rotational\""))
        .unwrap();
    let head = text.find("    obstacles: [\n").unwrap() + "    obstacles: [\n".len();
    let first_line = text[..head].lines().count() + 1;
    let bad = "(name: \"p\", shape: Circle(radius_m: -1.0), position: (2.0, 0.0)),\n";
    let text = format!("{}{}{}", &text[..head], bad.repeat(16_000), &text[head..]);
    let errors = parse_scene(&text, ORIGIN).expect_err("negative radii").0;
    let radius_errors: Vec<_> = errors
        .iter()
        .filter(|e| e.field.ends_with("shape.radius_m"))
        .collect();
    assert_eq!(radius_errors.len(), 16_000);
    for (k, e) in radius_errors.iter().enumerate() {
        assert_eq!(e.field, format!("obstacles[{k}].shape.radius_m"));
        assert_eq!(e.line, first_line + k, "{e}");
    }
}
