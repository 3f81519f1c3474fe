//! Finding a field of a scene file in its source text, so that errors found after parsing
//! (a robot inside an obstacle, r < 1) can name a line and column too.

use std::collections::HashMap;

/// One step of a path into the scene: a field name or a list index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathStep {
    /// A struct field.
    Field(&'static str),
    /// A list element.
    Index(usize),
}

/// A path into the scene, written like `robots[1].pose.x`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FieldPath(pub Vec<PathStep>);

impl FieldPath {
    /// The path with `field` appended.
    pub fn field(&self, field: &'static str) -> Self {
        let mut steps = self.0.clone();
        steps.push(PathStep::Field(field));
        Self(steps)
    }

    /// The path without its last step (the root stays the root).
    pub fn parent(&self) -> Self {
        let mut steps = self.0.clone();
        steps.pop();
        Self(steps)
    }

    /// The path with list index `index` appended.
    pub fn index(&self, index: usize) -> Self {
        let mut steps = self.0.clone();
        steps.push(PathStep::Index(index));
        Self(steps)
    }
}

impl std::fmt::Display for FieldPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, step) in self.0.iter().enumerate() {
            match step {
                PathStep::Field(name) if i == 0 => write!(f, "{name}")?,
                PathStep::Field(name) => write!(f, ".{name}")?,
                PathStep::Index(index) => write!(f, "[{index}]")?,
            }
        }
        Ok(())
    }
}

/// A source's bytes classified: `None` inside comments and strings, else the byte, so
/// that scanning for keys and brackets skips both.
fn code_bytes(source: &str) -> Vec<Option<u8>> {
    let bytes = source.as_bytes();
    let mut out = vec![None; bytes.len()];
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i + 1 < bytes.len() && !(bytes[i] == b'*' && bytes[i + 1] == b'/') {
                    i += 1;
                }
                i += 2;
            }
            b'"' => {
                // Keep the quotes, so that a string value has a visible start.
                out[i] = Some(b'"');
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    if bytes[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
                if i < bytes.len() {
                    out[i] = Some(b'"');
                }
                i += 1;
            }
            b => {
                out[i] = Some(b);
                i += 1;
            }
        }
    }
    out
}

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// The end (exclusive) of the value starting at `start`: the first comma or closing
/// bracket at its own depth.
fn value_end(code: &[Option<u8>], start: usize, end: usize) -> usize {
    let mut depth = 0i32;
    for (i, c) in code.iter().enumerate().take(end).skip(start) {
        match c {
            Some(b'(' | b'[' | b'{') => depth += 1,
            Some(b')' | b']' | b'}') => {
                if depth == 0 {
                    return i;
                }
                depth -= 1;
            }
            Some(b',') if depth == 0 => return i,
            _ => {}
        }
    }
    end
}

fn skip_space(code: &[Option<u8>], mut i: usize, end: usize) -> usize {
    while i < end && code[i].is_none_or(|b| b.is_ascii_whitespace()) {
        i += 1;
    }
    i
}

/// Inside the value at [start, end), the position just after its opening bracket (after a
/// leading type name such as `Circle` or `Some`, if any).
fn inside(code: &[Option<u8>], start: usize, end: usize, open: u8) -> Option<usize> {
    let mut i = skip_space(code, start, end);
    while i < end && code[i].is_some_and(is_ident) {
        i += 1;
    }
    i = skip_space(code, i, end);
    (i < end && code[i] == Some(open)).then_some(i + 1)
}

/// The span of field `name` of the struct value at [start, end).
fn find_field(code: &[Option<u8>], start: usize, end: usize, name: &str) -> Option<(usize, usize)> {
    let body = inside(code, start, end, b'(')?;
    let mut depth = 0i32;
    let mut i = body;
    while i < end {
        match code[i] {
            Some(b'(' | b'[' | b'{') => depth += 1,
            Some(b')' | b']' | b'}') => {
                if depth == 0 {
                    return None;
                }
                depth -= 1;
            }
            Some(b)
                if depth == 0 && is_ident(b) && (i == 0 || !code[i - 1].is_some_and(is_ident)) =>
            {
                let word_end = (i..end)
                    .find(|&j| !code[j].is_some_and(is_ident))
                    .unwrap_or(end);
                let after = skip_space(code, word_end, end);
                let word: Vec<u8> = code[i..word_end].iter().flatten().copied().collect();
                if word == name.as_bytes() && after < end && code[after] == Some(b':') {
                    let value = skip_space(code, after + 1, end);
                    return Some((value, value_end(code, value, end)));
                }
                i = word_end;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// The spans of the elements of the list (or tuple) value at [start, end), in order
/// (empty when the value is not a list).
fn element_spans(code: &[Option<u8>], start: usize, end: usize) -> Vec<(usize, usize)> {
    let Some(body) = inside(code, start, end, b'[').or_else(|| inside(code, start, end, b'('))
    else {
        return Vec::new();
    };
    let mut spans = Vec::new();
    let mut element_start = skip_space(code, body, end);
    loop {
        let element_end = value_end(code, element_start, end);
        spans.push((element_start, element_end));
        if element_end >= end || code[element_end] != Some(b',') {
            return spans;
        }
        element_start = skip_space(code, element_end + 1, end);
    }
}

/// A byte span [start, end) of the source.
type Span = (usize, usize);

/// A scene source indexed for many lookups: its code bytes and line starts, and each
/// struct's fields and list's elements as they are first found, so that locating every
/// error of a long list costs time linear in the source, not quadratic.
pub struct SourceLocator<'a> {
    source: &'a str,
    code: Vec<Option<u8>>,
    line_starts: Vec<usize>,
    /// Field `name` of the struct at a span: its value's span, if it has one.
    fields: HashMap<(Span, &'static str), Option<Span>>,
    /// The element spans of the list at a span.
    elements: HashMap<Span, Vec<Span>>,
}

impl<'a> SourceLocator<'a> {
    /// `source`, indexed.
    pub fn new(source: &'a str) -> Self {
        let line_starts = std::iter::once(0)
            .chain(source.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        Self {
            source,
            code: code_bytes(source),
            line_starts,
            fields: HashMap::new(),
            elements: HashMap::new(),
        }
    }

    /// The 1-based line and column where `path` starts, as near as it can be found (the
    /// deepest step of the path that exists).
    pub fn locate(&mut self, path: &FieldPath) -> (usize, usize) {
        let (mut start, mut end) = (0, self.code.len());
        for step in &path.0 {
            let found = match step {
                PathStep::Field(name) => *self
                    .fields
                    .entry(((start, end), name))
                    .or_insert_with(|| find_field(&self.code, start, end, name)),
                PathStep::Index(index) => self
                    .elements
                    .entry((start, end))
                    .or_insert_with(|| element_spans(&self.code, start, end))
                    .get(*index)
                    .copied()
                    .filter(|(s, e)| e > s),
            };
            match found {
                Some(span) => (start, end) = span,
                None => break,
            }
        }
        self.line_column(skip_space(&self.code, start, end))
    }

    /// 1-based line and column of byte `offset`.
    fn line_column(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.source.len());
        let line = self.line_starts.partition_point(|&s| s <= offset);
        (line, offset - self.line_starts[line - 1] + 1)
    }
}

/// The 1-based line and column where `path` starts in `source`, as near as it can be
/// found (the deepest step of the path that exists). For many paths into one source, use
/// a [`SourceLocator`].
pub fn locate(source: &str, path: &FieldPath) -> (usize, usize) {
    SourceLocator::new(source).locate(path)
}

/// 1-based line and column of byte `offset`.
pub fn line_column(source: &str, offset: usize) -> (usize, usize) {
    let before = &source[..offset.min(source.len())];
    let line = before.matches('\n').count() + 1;
    let column = before
        .rfind('\n')
        .map_or(before.len(), |n| before.len() - n - 1)
        + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOURCE: &str = r#"// a comment with robots: in it
Scene(
    name: "demo",   // name: "not this"
    robots: [
        (name: "a", pose: (x: 1.0, y: 2.0)),
        (
            name: "b",
            pose: (x: 3.0, y: 4.0),
        ),
    ],
    avoidance: (exponent: 0.5),
)
"#;

    fn path(steps: Vec<PathStep>) -> FieldPath {
        FieldPath(steps)
    }

    /// Positions point at a field's value.
    #[test]
    fn finds_fields_and_list_elements() {
        use PathStep::*;
        assert_eq!(locate(SOURCE, &path(vec![Field("name")])), (3, 11));
        assert_eq!(
            locate(SOURCE, &path(vec![Field("robots"), Index(0)])),
            (5, 9)
        );
        assert_eq!(
            locate(
                SOURCE,
                &path(vec![Field("robots"), Index(1), Field("pose"), Field("y")])
            ),
            (8, 31)
        );
        assert_eq!(
            locate(SOURCE, &path(vec![Field("avoidance"), Field("exponent")])),
            (11, 27)
        );
    }

    #[test]
    fn a_missing_step_stops_at_the_deepest_found() {
        use PathStep::*;
        assert_eq!(
            locate(SOURCE, &path(vec![Field("robots"), Index(7)])),
            (4, 13)
        );
        assert_eq!(
            FieldPath(vec![Field("robots"), Index(1), Field("pose")]).to_string(),
            "robots[1].pose"
        );
    }
}
