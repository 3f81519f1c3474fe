//! Sweeps: one base scene run over a grid of values, or random samples, of any numeric
//! scene fields, with several seeds per point, in parallel and in shards; the runs' reports
//! in one table. The file format is in `docs/sweeps.md`.
//!
//! Run `k` is point `k / seeds_per_point` with seed `scene seed + k % seeds_per_point`:
//! every run's values and seed come from `k` alone, so any subset of runs (a shard, a
//! re-run) reproduces exactly what the whole sweep would have run.

mod run;
mod table;

pub use run::*;
pub use table::*;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use clusterspace::math::NoiseStream;
use clusterspace::scene::{Scene, SceneFile, check_scene_file, load_scene, ron_options};

fn default_seeds() -> u64 {
    1
}

/// A sweep file, written `Sweep( ... )`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Sweep", deny_unknown_fields)]
pub struct SweepFile {
    /// The base scene's file, relative to the sweep file.
    pub scene: String,
    /// A grid: every combination of the listed values, the first axis slowest.
    #[serde(default)]
    pub grid: Vec<GridAxis>,
    /// Random samples in ranges (instead of a grid).
    #[serde(default)]
    pub random: Option<RandomSamples>,
    /// Runs per point, each with its own seed.
    #[serde(default = "default_seeds")]
    pub seeds_per_point: u64,
    /// Simulated time of every run, s (default: the scene's).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// One axis of a grid: a scene field and its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Axis", deny_unknown_fields)]
pub struct GridAxis {
    /// The field's path, as errors name it: `clusters[0].avoidance.gain`.
    pub field: String,
    /// Its values.
    pub values: Vec<f64>,
}

/// Random samples of fields in ranges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Random", deny_unknown_fields)]
pub struct RandomSamples {
    /// How many points.
    pub samples: u64,
    /// The seed of the sampling (not of the runs' sensors).
    #[serde(default)]
    pub seed: u64,
    /// The fields and their ranges.
    pub ranges: Vec<SampleRange>,
}

/// A field sampled uniformly in `[min, max]` (in its logarithm with `log`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Range", deny_unknown_fields)]
pub struct SampleRange {
    /// The field's path.
    pub field: String,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Sample the logarithm uniformly (both ends > 0).
    #[serde(default)]
    pub log: bool,
}

/// A checked sweep: the base scene and every run's values.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file as parsed.
    pub file: SweepFile,
    /// Where it came from, for messages.
    pub origin: String,
    /// The base scene (its duration already the sweep's).
    pub base: Scene,
    /// The varied fields, in the table's order.
    pub fields: Vec<String>,
    /// Each point's values, in `fields`' order.
    pub points: Vec<Vec<f64>>,
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRun {
    /// Its index: point `k / seeds_per_point`, seed index `k % seeds_per_point`.
    pub k: u64,
    /// Its point's values, in the sweep's `fields` order.
    pub values: Vec<f64>,
    /// Its sensors' seed.
    pub seed: u64,
}

impl Sweep {
    /// Runs in all.
    pub fn run_count(&self) -> u64 {
        self.points.len() as u64 * self.file.seeds_per_point
    }

    /// Run `k`'s values and seed.
    pub fn run(&self, k: u64) -> SweepRun {
        let seeds = self.file.seeds_per_point;
        SweepRun {
            k,
            values: self.points[(k / seeds) as usize].clone(),
            seed: self.base.file.seed.wrapping_add(k % seeds),
        }
    }

    /// Run `k`'s scene, checked; an error names the run, its values and the field.
    pub fn scene(&self, k: u64) -> Result<Scene, String> {
        let run = self.run(k);
        let mut file = self.base.file.clone();
        file.seed = run.seed;
        file = with_values(&file, &self.fields, &run.values)?;
        check_scene_file(file, &format!("{} run {k}", self.origin)).map_err(|e| {
            format!(
                "{}: run {k} ({}) makes a bad scene:\n{e}",
                self.origin,
                describe(&self.fields, &run.values)
            )
        })
    }
}

/// `field = value, ...`.
fn describe(fields: &[String], values: &[f64]) -> String {
    fields
        .iter()
        .zip(values)
        .map(|(f, v)| format!("{f} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One step of a field path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Step {
    Key(String),
    Index(usize),
}

/// The steps of `path` (`clusters[0].avoidance.gain`), or why it is no path.
fn parse_path(path: &str) -> Result<Vec<Step>, String> {
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!("{path:?} is not a field path"));
        }
        steps.push(Step::Key(name.to_string()));
        while let Some(inner) = rest.strip_prefix('[') {
            let close = inner
                .find(']')
                .ok_or_else(|| format!("{path:?}: an index without its ]"))?;
            let index = inner[..close]
                .parse()
                .map_err(|_| format!("{path:?}: {:?} is not an index", &inner[..close]))?;
            steps.push(Step::Index(index));
            rest = &inner[close + 1..];
        }
        if !rest.is_empty() {
            return Err(format!("{path:?} is not a field path"));
        }
    }
    Ok(steps)
}

/// `file` with each of `fields` set to its value of `values`. A field names a number (or
/// an optional number) of the scene, through lists by index and through an enum's variant
/// (`clusters[0].mission.waypoints[1].speed_m_s` reaches into `Waypoints`).
pub fn with_values(
    file: &SceneFile,
    fields: &[String],
    values: &[f64],
) -> Result<SceneFile, String> {
    let mut json = serde_json::to_value(file).map_err(|e| e.to_string())?;
    for (field, value) in fields.iter().zip(values) {
        let slot = field_slot(&mut json, field)?;
        *slot = serde_json::Value::from(*value);
    }
    serde_json::from_value(json).map_err(|e| format!("the fields {fields:?}: {e}"))
}

/// The number `field` names in `json` (a serialised scene).
fn field_slot<'a>(
    json: &'a mut serde_json::Value,
    field: &str,
) -> Result<&'a mut serde_json::Value, String> {
    let mut at = json;
    let steps = parse_path(field)?;
    let last = steps.len().saturating_sub(1);
    for (k, step) in steps.into_iter().enumerate() {
        // An enum's variant wraps its fields: `{"Waypoints": {"waypoints": [...]}}`.
        if let (Step::Key(key), serde_json::Value::Object(map)) = (&step, &*at)
            && !map.contains_key(key)
            && map.len() == 1
            && map
                .keys()
                .all(|k| k.starts_with(|c: char| c.is_ascii_uppercase()))
        {
            at = at.as_object_mut().unwrap().values_mut().next().unwrap();
        }
        at = match (step, at) {
            // A field at its default is left out of the serialised scene: it is added
            // (a number to set, or a section to reach into), and reading the scene back
            // refuses a name the scene does not have.
            (Step::Key(key), serde_json::Value::Object(map)) => {
                map.entry(key).or_insert_with(|| {
                    if k == last {
                        serde_json::Value::Null
                    } else {
                        serde_json::Value::Object(serde_json::Map::new())
                    }
                })
            }
            (Step::Index(i), serde_json::Value::Array(list)) => {
                let len = list.len();
                list.get_mut(i)
                    .ok_or_else(|| format!("{field:?}: index {i} of a list of {len}"))?
            }
            (step, _) => return Err(format!("{field:?}: {step:?} does not fit the scene there")),
        };
    }
    match at {
        serde_json::Value::Number(_) | serde_json::Value::Null => Ok(at),
        other => Err(format!(
            "{field:?} is not a number in the scene (it is {other})"
        )),
    }
}

/// Reads, parses and checks the sweep file at `path` and its base scene, and every run's
/// scene: a bad field or value is refused before anything runs.
pub fn load_sweep(path: &Path) -> Result<Sweep, String> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{origin}: cannot read: {e}"))?;
    let file: SweepFile = ron_options().from_str(&text).map_err(|e| {
        format!(
            "{origin}:{}:{}: {} (docs/sweeps.md has the format)",
            e.span.start.line, e.span.start.col, e.code
        )
    })?;
    let scene_path: PathBuf = path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&file.scene);
    let mut base = load_scene(&scene_path).map_err(|e| e.to_string())?;
    if let Some(duration) = file.duration_s {
        if !(duration.is_finite()
            && duration > 0.0
            && duration <= clusterspace::scene::MAX_DURATION_S)
        {
            return Err(format!(
                "{origin}: duration_s {duration} must be above 0 and at most {:e} s",
                clusterspace::scene::MAX_DURATION_S
            ));
        }
        base.file.duration_s = duration;
    }
    plan(file, origin, base)
}

/// The sweep of `file` over `base`, every run's scene checked.
pub fn plan(file: SweepFile, origin: String, base: Scene) -> Result<Sweep, String> {
    if file.seeds_per_point == 0 {
        return Err(format!("{origin}: seeds_per_point must be at least 1"));
    }
    let (fields, points) = match (&file.grid, &file.random) {
        (grid, None) if !grid.is_empty() => grid_points(&origin, grid)?,
        (grid, Some(random)) if grid.is_empty() => random_points(&origin, random)?,
        (_, Some(_)) => {
            return Err(format!("{origin}: give a grid or random samples, not both"));
        }
        _ => {
            return Err(format!(
                "{origin}: nothing to vary: give grid: [(field: ..., values: [...])] or \
                 random: (samples: N, ranges: [(field: ..., min: ..., max: ...)])"
            ));
        }
    };
    let sweep = Sweep {
        file,
        origin,
        base,
        fields,
        points,
    };
    for k in 0..sweep.run_count() {
        sweep.scene(k)?;
    }
    Ok(sweep)
}

fn grid_points(origin: &str, grid: &[GridAxis]) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    let mut points: Vec<Vec<f64>> = vec![Vec::new()];
    for axis in grid {
        parse_path(&axis.field).map_err(|e| format!("{origin}: {e}"))?;
        if axis.values.is_empty() || axis.values.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "{origin}: {}: give one or more finite values",
                axis.field
            ));
        }
        points = points
            .iter()
            .flat_map(|p| {
                axis.values.iter().map(move |v| {
                    let mut p = p.clone();
                    p.push(*v);
                    p
                })
            })
            .collect();
    }
    Ok((grid.iter().map(|a| a.field.clone()).collect(), points))
}

fn random_points(
    origin: &str,
    random: &RandomSamples,
) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    if random.samples == 0 || random.ranges.is_empty() {
        return Err(format!("{origin}: random needs samples >= 1 and a range"));
    }
    for r in &random.ranges {
        parse_path(&r.field).map_err(|e| format!("{origin}: {e}"))?;
        let ok =
            r.min.is_finite() && r.max.is_finite() && r.min <= r.max && (!r.log || r.min > 0.0);
        if !ok {
            return Err(format!(
                "{origin}: {}: the range [{}, {}] must be finite with min <= max (and min > 0 \
                 with log)",
                r.field, r.min, r.max
            ));
        }
    }
    // Point p's values come from a stream of its own, so any subset of points reproduces.
    let points = (0..random.samples)
        .map(|p| {
            let mut stream = NoiseStream::new(random.seed, "sweep", p);
            random
                .ranges
                .iter()
                .map(|r| {
                    let u = stream.uniform();
                    if r.log {
                        (r.min.ln() + u * (r.max.ln() - r.min.ln())).exp()
                    } else {
                        r.min + u * (r.max - r.min)
                    }
                })
                .collect()
        })
        .collect();
    Ok((
        random.ranges.iter().map(|r| r.field.clone()).collect(),
        points,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_parse_into_keys_and_indices() {
        assert_eq!(
            parse_path("clusters[0].avoidance.gain").unwrap(),
            [
                Step::Key("clusters".into()),
                Step::Index(0),
                Step::Key("avoidance".into()),
                Step::Key("gain".into())
            ]
        );
        assert_eq!(
            parse_path("obstacles[2].position[1]").unwrap().last(),
            Some(&Step::Index(1))
        );
        for bad in ["", "a..b", "a[x]", "a[1", "a]b", "a b"] {
            assert!(parse_path(bad).is_err(), "{bad:?}");
        }
    }
}
