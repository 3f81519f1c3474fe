//! Generated scenes: a random field of posts and boxes between a cluster's start and the
//! far side of a room, seeded, with a minimum gap between obstacles and a keep-out zone
//! round the start, that `check` accepts; for a `Goal` mission, one the planner finds a
//! path through for the cluster's whole footprint.

use clusterspace::control::{
    AvoidanceLaw, AvoidanceMethod, ObstacleScan, ObstacleSensing, PoseSensing,
};
use clusterspace::math::{NoiseStream, PlannerParams};
use clusterspace::scene::{
    ClusterKindSpec, ClusterSpec, ControllerSpec, ExpectationsSpec, GainsSpec, LimitsSpec,
    MissionSpec, ObstacleSpec, RobotSpec, SceneFile, SensingSpec, ShapeSpec, VisionSpec,
    WaypointSpec, WorldSpec, check_scene_file,
};

/// The cluster that crosses a generated field: omnibots (0.15 m radius), facing +x.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FieldFormation {
    /// Two robots abreast, 0.5 m apart (d = 0.25 m): 0.8 m wide, 0.3 m in a column.
    #[default]
    Pair,
    /// Three robots in an equilateral triangle of 0.6 m sides, one leading: 0.9 m wide.
    Triangle,
    /// Five robots in a rigid chevron, 0.36 m between neighbours across and 0.24 m along:
    /// 1.74 m wide and 0.78 m deep.
    Five,
}

impl FieldFormation {
    /// Every formation, by name.
    pub const ALL: [FieldFormation; 3] = [Self::Pair, Self::Triangle, Self::Five];

    /// Its name on the command line and in the scene's name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Pair => "pair",
            Self::Triangle => "triangle",
            Self::Five => "five",
        }
    }

    /// What it is, in words.
    pub fn describe(&self) -> &'static str {
        match self {
            Self::Pair => "an omnibot pair",
            Self::Triangle => "an omnibot triangle",
            Self::Five => "a five-omnibot chevron",
        }
    }
}

/// What a generated field's cluster is asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FieldMission {
    /// Reach the far side along a planned path (`Goal`), at the cruise speed.
    #[default]
    Goal,
    /// Drive east at the cruise speed for the whole run (`Velocity`), the avoidance law
    /// alone finding the way.
    Velocity,
}

/// How a generated field's cluster sees its obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FieldSensing {
    /// Every obstacle's true outline wherever it is, as an overhead camera sees it (no
    /// range, no line of sight).
    #[default]
    Overhead,
    /// True outlines within [`FIELD_SCAN_RANGE_M`] and in sight of each robot.
    GroundTruth,
    /// The overhead tracker's noisy outlines (and robot poses), within the range and in
    /// sight.
    Vision,
    /// Each robot's own sonar ring: the pair becomes AmigoBots, whose preset carries it.
    Sonar,
}

impl FieldSensing {
    /// The chassis of the generated robots: AmigoBots for sonar (they carry its ring),
    /// else omnibots.
    fn chassis(self) -> &'static str {
        if self == Self::Sonar {
            "amigobot"
        } else {
            "omnibot"
        }
    }

    /// Every sensing, by name.
    pub const ALL: [FieldSensing; 4] =
        [Self::Overhead, Self::GroundTruth, Self::Vision, Self::Sonar];

    /// Its name on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Overhead => "overhead",
            Self::GroundTruth => "ground-truth",
            Self::Vision => "vision",
            Self::Sonar => "sonar",
        }
    }

    /// The cluster's sensing section.
    fn spec(&self) -> SensingSpec {
        let scan = Some(ObstacleScan {
            range_m: FIELD_SCAN_RANGE_M,
            ..ObstacleScan::default()
        });
        match self {
            Self::Overhead => SensingSpec::default(),
            Self::GroundTruth => SensingSpec {
                scan,
                ..SensingSpec::default()
            },
            Self::Vision => SensingSpec {
                robots: PoseSensing::Vision,
                obstacles: ObstacleSensing::Vision,
                scan,
                ..SensingSpec::default()
            },
            Self::Sonar => SensingSpec {
                obstacles: ObstacleSensing::Sonar,
                ..SensingSpec::default()
            },
        }
    }
}

/// The range of a generated field's range-limited sensing, m: two and a half pair widths
/// ahead, short of the room's 8 m crossing.
pub const FIELD_SCAN_RANGE_M: f64 = 3.0;

/// The cruise speed of a generated field's cluster, m/s.
pub const FIELD_CRUISE_M_S: f64 = 0.1;

/// The margin a generated field's planner keeps between a robot's body and an obstacle,
/// m: wide enough that the avoidance law on top of the planned path pushes little.
pub const FIELD_PLANNER_MARGIN_M: f64 = 0.12;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldParams {
    /// Seed of the layout.
    pub seed: u64,
    /// Width (x) and height (y) of the room, m.
    pub size_m: (f64, f64),
    /// Posts (discs) to place.
    pub posts: usize,
    /// Boxes to place.
    pub boxes: usize,
    /// Smallest radius and largest radius of a post, m.
    pub post_radius_m: (f64, f64),
    /// Shortest and longest side of a box, m.
    pub box_side_m: (f64, f64),
    /// Smallest free distance between two obstacles' bounding circles, m.
    pub min_gap_m: f64,
    /// Radius of the zone round the cluster's start kept free of obstacles, m.
    pub keep_out_m: f64,
    /// The cluster.
    pub formation: FieldFormation,
    /// Its mission.
    pub mission: FieldMission,
    /// Whether the obstacles are left off the planner's map, to be found by sensing.
    pub unmapped: bool,
    /// How the cluster sees the obstacles.
    pub sensing: FieldSensing,
}

impl Default for FieldParams {
    /// A 10 m x 6 m room with 12 posts (5 to 12 cm) and 4 boxes (0.2 to 0.8 m), 0.9 m
    /// apart at least, 1.5 m clear round the start and the goal; a pair with a `Goal`
    /// mission. At this density the planner finds a path for every formation through
    /// the fields of seeds 1 to 100 (at 0.8 m apart, the triangle has none in seed 43).
    fn default() -> Self {
        Self {
            seed: 0,
            size_m: (10.0, 6.0),
            posts: 12,
            boxes: 4,
            post_radius_m: (0.05, 0.12),
            box_side_m: (0.2, 0.8),
            min_gap_m: 0.9,
            keep_out_m: 1.5,
            formation: FieldFormation::Pair,
            mission: FieldMission::Goal,
            unmapped: false,
            sensing: FieldSensing::Overhead,
        }
    }
}

/// Placement tries per obstacle before the field is declared too crowded.
const TRIES_PER_OBSTACLE: usize = 2_000;

/// The half-separation of the generated cluster's pair, m.
const PAIR_D_M: f64 = 0.25;

/// The side of the generated triangle, m.
const TRIANGLE_SIDE_M: f64 = 0.6;

/// The generated chevron's offsets in the cluster frame (x right, y ahead), m: a leader,
/// two wings and two tails.
const CHEVRON_M: [(f64, f64); 5] = [
    (0.0, 0.36),
    (0.36, 0.12),
    (-0.36, 0.12),
    (0.72, -0.12),
    (-0.72, -0.12),
];

/// The generated cluster's avoidance gain K with r = 2, m²/s: one point balances the
/// largest centroid command, [`FIELD_CENTROID_LIMIT_M_S`], 0.25 m from a robot's centre,
/// 10 cm off its body.
const FIELD_AVOIDANCE_GAIN_M2_S: f64 = 0.03;

/// The saturation of a `Goal` field's centroid command (xc_dot and yc_dot), m/s: a fifth
/// over the cruise speed, so that a cluster fallen behind its reference does not press
/// into what repels it.
const FIELD_CENTROID_LIMIT_M_S: f64 = 0.12;

/// A scene with a random obstacle field: the formation's centroid starts 1 m from the
/// west wall in the middle of the room and either goes to the same pose 1 m from the east
/// wall along a planned path (`Goal`) or drives east (`Velocity`), at 0.1 m/s with the
/// avoidance law; posts and boxes are placed uniformly at random, rejecting any whose
/// bounding circle comes closer than `min_gap_m` to another's, reaches the keep-out zone
/// round the start or the goal, or leaves the room. A `Goal` field is one the planner
/// finds a path through from the start. Errors say which parameter to change.
pub fn obstacle_field(params: &FieldParams) -> Result<SceneFile, String> {
    check_field_params(params)?;
    let (width, height) = params.size_m;
    let start = (1.0, 0.5 * height);
    let goal = (width - 1.0, 0.5 * height);
    let obstacles = place_obstacles(params, start, goal)?;
    let (robots, cluster) = field_cluster(params, start, goal);
    let nominal_s = (goal.0 - start.0) / FIELD_CRUISE_M_S;
    let file = SceneFile {
        faults: Vec::new(),
        name: format!("field_{}_{}", params.formation.name(), params.seed),
        description: format!(
            "A generated field of {} {}posts and {} boxes (seed {}, gap {} m) for {}{}",
            params.posts,
            if params.unmapped { "unmapped " } else { "" },
            params.boxes,
            params.seed,
            params.min_gap_m,
            if params.sensing == FieldSensing::Sonar {
                "an AmigoBot pair"
            } else {
                params.formation.describe()
            },
            match params.sensing {
                FieldSensing::Overhead => String::new(),
                s => format!(", sensing by {}", s.name()),
            }
        ),
        seed: params.seed,
        duration_s: match params.mission {
            FieldMission::Goal => 2.0 * nominal_s + 20.0,
            FieldMission::Velocity => nominal_s + 20.0,
        },
        physics_rate_hz: clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ,
        world: WorldSpec {
            min: (0.0, 0.0),
            max: (width, height),
            floor_friction: clusterspace::chassis::DEFAULT_FLOOR_FRICTION,
            map: Default::default(),
        },
        obstacles,
        robots,
        clusters: vec![cluster],
        tracker: VisionSpec::default(),
        gps_bias: Default::default(),
        expectations: ExpectationsSpec::default(),
        cluster: None,
        controller: None,
        avoidance: None,
        sensing: None,
    };
    if params.mission == FieldMission::Goal {
        let scene = check_scene_file(file.clone(), "<generated>")
            .map_err(|e| format!("the generated scene does not check (a bug): {}", e.0[0]))?;
        if let Some(Some(Err(e))) = scene.plans_at_start().into_iter().next() {
            return Err(format!(
                "seed {}: the planner finds no path for the {} through this field ({e}): use \
                 fewer obstacles, a larger --min-gap or another seed",
                params.seed,
                params.formation.name()
            ));
        }
    }
    Ok(file)
}

/// Refuses a room too small, a gap, keep-out or size that is not above zero, a size
/// range upside down, and sonar for a formation without rings.
fn check_field_params(params: &FieldParams) -> Result<(), String> {
    let (width, height) = params.size_m;
    if !(width.is_finite() && height.is_finite() && width > 3.0 && height > 2.0) {
        return Err(format!(
            "a room of {width} m x {height} m is too small: use at least 3 m x 2 m"
        ));
    }
    let positive = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(format!("{name} = {v} must be a number above zero"))
        }
    };
    positive("the minimum gap", params.min_gap_m)?;
    positive("the keep-out radius", params.keep_out_m)?;
    for (name, (lo, hi)) in [
        ("post radii", params.post_radius_m),
        ("box sides", params.box_side_m),
    ] {
        positive(name, lo)?;
        if hi.is_nan() || hi < lo {
            return Err(format!(
                "{name}: the largest, {hi}, is below the smallest, {lo}"
            ));
        }
    }
    if params.sensing == FieldSensing::Sonar && params.formation != FieldFormation::Pair {
        return Err(format!(
            "sonar is for the pair, whose AmigoBots carry the rings, not the {}: use \
             --formation pair, or another --sensing",
            params.formation.name()
        ));
    }
    Ok(())
}

/// The field's obstacles, placed at random from the seed's stream: each at least the gap
/// from the others and the keep-out from `start` and `goal`.
fn place_obstacles(
    params: &FieldParams,
    start: (f64, f64),
    goal: (f64, f64),
) -> Result<Vec<ObstacleSpec>, String> {
    let (width, height) = params.size_m;
    let mut stream = NoiseStream::new(params.seed, "generated-field", 0);
    let mut placed: Vec<((f64, f64), f64)> = Vec::new();
    let mut obstacles = Vec::new();
    let kinds =
        std::iter::repeat_n(true, params.posts).chain(std::iter::repeat_n(false, params.boxes));
    for (k, is_post) in kinds.enumerate() {
        let mut found = None;
        for _ in 0..TRIES_PER_OBSTACLE {
            let (shape, reach) = if is_post {
                let r = mm(stream.uniform_in(params.post_radius_m.0, params.post_radius_m.1));
                (ShapeSpec::Circle { radius_m: r }, r)
            } else {
                let (l, w) = (
                    mm(stream.uniform_in(params.box_side_m.0, params.box_side_m.1)),
                    mm(stream.uniform_in(params.box_side_m.0, params.box_side_m.1)),
                );
                (
                    ShapeSpec::Box {
                        length_m: l,
                        width_m: w,
                    },
                    0.5 * l.hypot(w),
                )
            };
            let at = (
                mm(stream.uniform_in(reach, width - reach)),
                mm(stream.uniform_in(reach, height - reach)),
            );
            let rotation = (stream.uniform_in(0.0, 180.0) * 10.0).round() / 10.0;
            let dist = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
            let clear_of_start = dist(at, start) > params.keep_out_m + reach
                && dist(at, goal) > params.keep_out_m + reach;
            let clear_of_others = placed
                .iter()
                .all(|&(p, r)| dist(at, p) > r + reach + params.min_gap_m);
            if clear_of_start && clear_of_others {
                found = Some((shape, at, reach, rotation));
                break;
            }
        }
        let Some((shape, at, reach, rotation)) = found else {
            return Err(format!(
                "no room for obstacle {} of {} after {TRIES_PER_OBSTACLE} tries: use fewer \
                 obstacles, a smaller --min-gap or a larger room",
                k + 1,
                params.posts + params.boxes
            ));
        };
        placed.push((at, reach));
        obstacles.push(ObstacleSpec {
            name: Some(if is_post {
                format!("post{}", k + 1)
            } else {
                format!("box{}", k + 1 - params.posts)
            }),
            rotation_deg: if is_post { 0.0 } else { rotation },
            mapped: !params.unmapped,
            ..ObstacleSpec::new(shape, at)
        });
    }
    Ok(obstacles)
}

/// The robots and the cluster of a generated field: the formation at `start` facing +x,
/// its mission to `goal` (or east) at [`FIELD_CRUISE_M_S`].
fn field_cluster(
    params: &FieldParams,
    start: (f64, f64),
    goal: (f64, f64),
) -> (Vec<RobotSpec>, ClusterSpec) {
    let v = FIELD_CRUISE_M_S;
    let goal_mission = |goal: WaypointSpec| MissionSpec::Goal {
        goal,
        planner: PlannerParams {
            margin_m: FIELD_PLANNER_MARGIN_M,
            ..PlannerParams::default()
        },
    };
    let velocity = params.mission == FieldMission::Velocity;
    // Position feedback only with a goal: a velocity mission's reference runs on whatever
    // the cluster does.
    let centroid_gain = if velocity { 0.0 } else { 0.5 };
    let chassis = params.sensing.chassis();
    let at = |name: &str, offset: (f64, f64)| {
        RobotSpec::new(name, chassis, (start.0 + offset.0, start.1 + offset.1), 0.0)
    };
    let (kind, robots, mission, gains) = match params.formation {
        FieldFormation::Pair => (
            ClusterKindSpec::Pair,
            vec![at("pair1", (0.0, PAIR_D_M)), at("pair2", (0.0, -PAIR_D_M))],
            if velocity {
                MissionSpec::pair_velocity((v, 0.0), PAIR_D_M)
            } else {
                goal_mission(WaypointSpec::pair(goal.0, goal.1, PAIR_D_M, 0.0, v))
            },
            GainsSpec {
                xc: centroid_gain,
                yc: centroid_gain,
                d: 0.5,
                theta_c: if velocity { 0.3 } else { 0.5 },
                phi1: 0.5,
                phi2: 0.5,
                ..GainsSpec::default()
            },
        ),
        FieldFormation::Triangle => {
            let side = TRIANGLE_SIDE_M;
            let (ahead, behind) = (side / 3f64.sqrt(), side / (2.0 * 3f64.sqrt()));
            (
                ClusterKindSpec::Triangle {
                    p_m: side,
                    q_m: side,
                    beta_deg: 60.0,
                },
                vec![
                    at("lead", (ahead, 0.0)),
                    at("right", (-behind, -0.5 * side)),
                    at("left", (-behind, 0.5 * side)),
                ],
                facing_east(velocity, goal, v, None, goal_mission),
                GainsSpec {
                    xc: centroid_gain,
                    yc: centroid_gain,
                    theta_c: 0.5,
                    phi: 0.5,
                    p: 0.8,
                    q: 0.8,
                    beta: 0.8,
                    ..GainsSpec::default()
                },
            )
        }
        FieldFormation::Five => {
            let n = CHEVRON_M.len() as f64;
            let mean_y = CHEVRON_M.iter().map(|o| o.1).sum::<f64>() / n;
            // theta_c = 90 deg: a cluster-frame offset (x, y) lies at (y, -x) in the world.
            let robots = CHEVRON_M
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| at(&format!("robot{}", i + 1), (y - mean_y, -x)))
                .collect();
            (
                ClusterKindSpec::Rigid {
                    offsets_m: CHEVRON_M.to_vec(),
                },
                robots,
                facing_east(velocity, goal, v, Some(1.0), goal_mission),
                GainsSpec {
                    xc: centroid_gain,
                    yc: centroid_gain,
                    theta_c: 0.5,
                    phi: 0.5,
                    scale: 0.5,
                    formation: 1.0,
                    ..GainsSpec::default()
                },
            )
        }
    };
    let cluster = ClusterSpec {
        name: params.formation.name().into(),
        robots: robots.iter().map(|r| r.name.clone()).collect(),
        kind,
        mission,
        controller: ControllerSpec {
            rate_hz: 4.0,
            gains,
            limits: LimitsSpec {
                xc_m_s: (!velocity).then_some(FIELD_CENTROID_LIMIT_M_S),
                yc_m_s: (!velocity).then_some(FIELD_CENTROID_LIMIT_M_S),
                ..LimitsSpec::default()
            },
            ..ControllerSpec::default()
        },
        avoidance: Some(AvoidanceLaw::normalised_r2(FIELD_AVOIDANCE_GAIN_M2_S, 0.6)),
        method: AvoidanceMethod::ClusterLaw,
        escape: None,
        sensing: params.sensing.spec(),
        safety: None,
    };
    (robots, cluster)
}

/// A triangle's or a formation's mission, heading +x (theta_c = 90 deg) with every robot
/// facing +x (phi = -90 deg): east at `v` m/s, or to `goal`.
fn facing_east(
    velocity: bool,
    goal: (f64, f64),
    v: f64,
    scale: Option<f64>,
    goal_mission: impl Fn(WaypointSpec) -> MissionSpec,
) -> MissionSpec {
    if velocity {
        MissionSpec::Velocity {
            centroid_velocity_m_s: (v, 0.0),
            d_m: None,
            scale,
            theta_c_deg: 90.0,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            phi_deg: Some(-90.0),
        }
    } else {
        goal_mission(WaypointSpec {
            xc: goal.0,
            yc: goal.1,
            d_m: None,
            scale,
            theta_c_deg: 90.0,
            phi1_deg: 0.0,
            phi2_deg: 0.0,
            phi_deg: Some(-90.0),
            speed_m_s: v,
        })
    }
}

/// `v` to the millimetre.
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}
