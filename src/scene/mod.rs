//! Scenes: RON files under `scenes/` that describe a world, its obstacles, the robots, the
//! cluster and its mission, the controller, avoidance, sensing and expectations. The
//! format is documented for authors in `scenes/README.md`.
//!
//! [`load_scene`] / [`parse_scene`] parse and check a scene completely before anything
//! runs: syntax and unknown fields (from the RON parser), then every semantic rule
//! (robots inside obstacles or each other, r < 1, non-positive rates, a cluster naming
//! missing robots, waypoints outside the world, ...). Every error names the file, line
//! and column, the field and what is allowed. [`spawn_scene`] builds the world;
//! [`scene_to_ron`] and [`save_scene`] write one back.

mod blueprint;
mod check;
mod locate;
mod plan;
mod schema;
mod spawn;
mod write;

pub use blueprint::*;
pub use check::{
    MAX_DURATION_S, MAX_PHYSICS_RATE_HZ, MAX_SHOVE_SPEED_CHANGE_M_S,
    MAX_SHOVE_YAW_RATE_CHANGE_RAD_S, SpecError, SpecErrors, obstacle_outline,
};
pub use locate::{FieldPath, PathStep, SourceLocator, line_column, locate};
pub use schema::*;
pub use spawn::*;
pub use write::*;

use std::fmt;
use std::path::Path;

use crate::chassis::{ChassisModel, Floor, WheelOdometry};
use crate::control::{
    AvoidanceLaw, AvoidanceMethod, ClusterReference, ControllerRate, Escape, ObstacleScan,
    ObstacleSensing, PlacedObstacle, PointOffset, PoseEstimator, PoseSensing, ProportionalLaw,
    RobotPath, SafetyLayer,
};
use crate::math::{ClusterKind, OccupancyParams};
use crate::sensors::{Compass, GpsCommonError, GpsReceiver, OverheadTracker, SonarRing};

/// One problem with a scene, located in its file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SceneError {
    /// The scene's file (or `<embedded ...>`).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// The field, like `robots[1].pose`; empty for syntax errors.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// What is allowed, or how to fix it.
    pub help: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: ", self.file, self.line, self.column)?;
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        write!(f, "{}", self.message)?;
        if !self.help.is_empty() {
            write!(f, "\n  help: {}", self.help)?;
        }
        Ok(())
    }
}

/// Every problem found in a scene; a scene with any never runs. Its `Debug` is its
/// `Display`, one located message a line, so that an `unwrap()` or a `main` that returns
/// it prints what to fix.
#[derive(Clone, PartialEq, Eq)]
pub struct SceneErrors(pub Vec<SceneError>);

impl fmt::Debug for SceneErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_error_list(f, &self.0)
    }
}

/// Writes `errors` one per line, each as `error: ...`.
pub(crate) fn write_error_list<E: fmt::Display>(
    f: &mut fmt::Formatter<'_>,
    errors: &[E],
) -> fmt::Result {
    for (i, error) in errors.iter().enumerate() {
        if i > 0 {
            writeln!(f)?;
        }
        write!(f, "error: {error}")?;
    }
    Ok(())
}

impl fmt::Display for SceneErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_error_list(f, &self.0)
    }
}

impl std::error::Error for SceneErrors {}

/// A robot of a checked scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneRobot {
    /// Its name.
    pub name: String,
    /// Its chassis, preset plus overrides.
    pub model: ChassisModel,
    /// Starting position (x, y), m.
    pub position_m: (f64, f64),
    /// Starting heading, rad.
    pub heading_rad: f64,
    /// The path it drives on its own, if it has one (robots in no cluster).
    pub path: Option<RobotPath>,
}

/// How a cluster measures its robots and the obstacles, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterSensing {
    /// How robot poses are measured.
    pub robots: PoseSensing,
    /// How obstacles are seen.
    pub obstacles: ObstacleSensing,
    /// The on-board reach of ground-truth or vision obstacle sensing, if it has one.
    pub scan: Option<ObstacleScan>,
    /// Each robot's sonar ring, when obstacles are sensed by sonar.
    pub sonar: Option<SonarRing>,
    /// How the robots' rings share their firing interval.
    pub sonar_schedule: SonarSchedule,
    /// Each robot's GPS receiver and compass, when poses come from them.
    pub gps_compass: Option<(GpsReceiver, Compass)>,
    /// How poses are estimated from the readings.
    pub estimator: PoseEstimator,
    /// Overrides of each robot's chassis encoders.
    pub odometry: OdometrySpec,
}

impl ClusterSensing {
    /// The sonar ring of the cluster's robot in `slot` of `slots` (robot 1 in slot 0),
    /// staggered when the schedule says so.
    pub fn sonar_ring(&self, slot: usize, slots: usize) -> Option<SonarRing> {
        let ring = self.sonar.as_ref()?;
        Some(match self.sonar_schedule {
            SonarSchedule::Synchronous => ring.clone(),
            SonarSchedule::Staggered => ring.staggered(slot, slots),
        })
    }

    /// The wheel odometry of a robot with the chassis preset called `chassis`.
    pub fn wheel_odometry(&self, chassis: &str) -> WheelOdometry {
        let mut odometry = WheelOdometry::for_chassis(chassis);
        if let Some(counts) = self.odometry.counts_per_rev {
            odometry.encoder.counts_per_rev = counts;
        }
        if let Some(rate_hz) = self.odometry.rate_hz {
            odometry.rate_hz = rate_hz;
        }
        odometry
    }
}

/// A cluster of a checked scene (or a checked blueprint), ready to spawn: its kind, robots,
/// reference, controller and sensing.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneCluster {
    /// Its name (the cluster entity's `Name`).
    pub name: String,
    /// Its definition.
    pub kind: ClusterKind,
    /// Its robots, robot 1 first.
    pub robots: Vec<SceneRobot>,
    /// The reference it tracks.
    pub reference: ClusterReference,
    /// The controller with avoidance.
    pub controller: ControllerSettings,
    /// How it senses.
    pub sensing: ClusterSensing,
    /// The settings of the map a `Goal` mission keeps (the scene world's `map`).
    pub map: OccupancyParams,
}

/// A cluster's controller as a checked scene gives it: the settings components its entity
/// gets ([`ControllerSettings::insert_into`]), each switch that is off absent.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControllerSettings {
    /// How often it runs.
    pub rate: ControllerRate,
    /// The P law.
    pub law: ProportionalLaw,
    /// The differential drives' look-ahead.
    pub point_offset: PointOffset,
    /// The avoidance law; `None`: off.
    pub avoidance: Option<AvoidanceLaw>,
    /// How it avoids, while the law is on.
    pub method: AvoidanceMethod,
    /// The escape, for the cluster-level law; `None`: none.
    pub escape: Option<Escape>,
    /// The robot-level safety layer; `None`: none.
    pub safety: Option<SafetyLayer>,
}

impl ControllerSettings {
    /// Gives the cluster `entity` these settings: inserts each one that is on and removes
    /// each one that is off.
    pub fn insert_into(&self, entity: &mut bevy::prelude::EntityWorldMut) {
        entity.insert((self.rate, self.law.clone(), self.point_offset, self.method));
        fn switch<C: bevy::prelude::Component>(
            entity: &mut bevy::prelude::EntityWorldMut,
            on: Option<C>,
        ) {
            match on {
                Some(component) => {
                    entity.insert(component);
                }
                None => {
                    entity.remove::<C>();
                }
            }
        }
        switch(entity, self.avoidance);
        switch(entity, self.escape);
        switch(entity, self.safety);
    }
}

/// A checked scene, in the simulator's own types.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The file as parsed.
    pub file: SceneFile,
    /// Where it came from, for messages.
    pub origin: String,
    /// The floor.
    pub floor: Floor,
    /// The robots, in file order.
    pub robots: Vec<SceneRobot>,
    /// The obstacles, in file order.
    pub obstacles: Vec<PlacedObstacle>,
    /// The clusters, in file order.
    pub clusters: Vec<SceneCluster>,
    /// Per cluster, the indices into `robots` of its robots, robot 1 first.
    pub cluster_robots: Vec<Vec<usize>>,
    /// The overhead tracker every cluster that senses by vision shares.
    pub tracker: OverheadTracker,
    /// The GPS error every receiver shares.
    pub gps_common: GpsCommonError,
    /// The faults, in file order, naming robots by their index into `robots` and
    /// clusters by theirs into `clusters`.
    pub faults: Vec<crate::faults::Fault<usize>>,
}

/// The RON options scene and sweep files are read and written with: optional values
/// written plainly (`gain: 0.01` for `Some(0.01)`), and a variant's parameters as its own
/// fields (`Orca(time_horizon_s: 2.0)` for `Orca(OrcaParams { .. })`, RON's
/// `unwrap_variant_newtypes`).
pub fn ron_options() -> ron::Options {
    use ron::extensions::Extensions;
    ron::Options::default()
        .with_default_extension(Extensions::IMPLICIT_SOME)
        .with_default_extension(Extensions::UNWRAP_VARIANT_NEWTYPES)
}

/// Parses and checks the scene in `source`; `origin` names it in messages.
pub fn parse_scene(source: &str, origin: &str) -> Result<Scene, SceneErrors> {
    let file: SceneFile = ron_options().from_str(source).map_err(|e| {
        SceneErrors(vec![SceneError {
            file: origin.to_string(),
            line: e.span.start.line,
            column: e.span.start.col,
            field: String::new(),
            message: e.code.to_string(),
            help: moved_avoidance_field(&e.code).unwrap_or_else(|| {
                "see scenes/README.md for every field and what it allows".into()
            }),
        }])
    })?;
    check::check_scene(file, origin).map_err(|errors| errors.located(source, origin))
}

/// How to move a field that earlier files wrote inside `avoidance`, when `code` refuses
/// one: the switch is the law's presence, and the method and the escape are the
/// cluster's own.
fn moved_avoidance_field(code: &ron::Error) -> Option<String> {
    let ron::Error::NoSuchStructField {
        expected, found, ..
    } = code
    else {
        return None;
    };
    if !expected.contains(&"exponent") {
        return None;
    }
    match found.as_str() {
        "enabled" => Some(
            "earlier files switched the law with `enabled`: now a cluster with an `avoidance` \
             law avoids; drop `enabled: true`, or the whole `avoidance` to switch it off \
             (scenes/README.md, \"Avoidance\")"
                .into(),
        ),
        "method" | "escape" => Some(format!(
            "earlier files put `{found}` inside `avoidance`: it is the cluster's own now; \
             move it out, beside `avoidance` (scenes/README.md, \"Avoidance\")"
        )),
        _ => None,
    }
}

/// Checks a scene built or changed in code (a sweep's run, say) completely, as
/// [`parse_scene`] checks a file's; `origin` names it in messages. The errors name the
/// field at fault (there is no text to locate them in).
pub fn check_scene_file(file: SceneFile, origin: &str) -> Result<Scene, SpecErrors> {
    check::check_scene(file, origin)
}

/// Reads, parses and checks the scene file at `path` (a `&str`, a `String`, a `Path` or
/// a `PathBuf`).
///
/// ```no_run
/// let scene = clusterspace::scene::load_scene("scenes/paper_iv_b_rotational.ron")?;
/// # Ok::<(), clusterspace::scene::SceneErrors>(())
/// ```
pub fn load_scene(path: impl AsRef<Path>) -> Result<Scene, SceneErrors> {
    let path = path.as_ref();
    let origin = path.display().to_string();
    let source = std::fs::read_to_string(path).map_err(|e| {
        SceneErrors(vec![SceneError {
            file: origin.clone(),
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("cannot read the scene file: {e}"),
            help: "check the path; scenes live under scenes/".into(),
        }])
    })?;
    parse_scene(&source, &origin)
}

/// The scene `clusterspace run` plays with no scene named: the paper's omniwheel run with
/// the angular avoidance term (section IV.B, Fig. 7).
pub const DEFAULT_SCENE: &str = include_str!("../../scenes/paper_iv_b_rotational.ron");

/// The file name [`DEFAULT_SCENE`] is shown under in messages.
pub const DEFAULT_SCENE_ORIGIN: &str = "<embedded scenes/paper_iv_b_rotational.ron>";
