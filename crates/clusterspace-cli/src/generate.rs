//! Generated scenes: a random field of posts and boxes between a cluster's start and the
//! far side of a room, seeded, with a minimum gap between obstacles and a keep-out zone
//! round the start, that `check` accepts.

use clusterspace::math::NoiseStream;
use clusterspace::scene::{
    AvoidanceSpec, ClusterKindSpec, ClusterSpec, ControllerSpec, ExpectationsSpec, GainsSpec,
    MissionSpec, ObstacleSpec, RobotSpec, SceneFile, SensingSpec, ShapeSpec, VisionSpec, WorldSpec,
};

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
}

impl Default for FieldParams {
    /// A 10 m x 6 m room with 12 posts (5 to 12 cm) and 4 boxes (0.2 to 0.8 m), 0.8 m
    /// apart at least, 1.5 m clear round the start.
    fn default() -> Self {
        Self {
            seed: 0,
            size_m: (10.0, 6.0),
            posts: 12,
            boxes: 4,
            post_radius_m: (0.05, 0.12),
            box_side_m: (0.2, 0.8),
            min_gap_m: 0.8,
            keep_out_m: 1.5,
        }
    }
}

/// Placement tries per obstacle before the field is declared too crowded.
const TRIES_PER_OBSTACLE: usize = 2_000;

/// The half-separation of the generated cluster's pair, m.
const PAIR_D_M: f64 = 0.25;

/// A scene with a random obstacle field: an omnibot pair starts 1 m from the west wall
/// in the middle of the room and drives east at 0.1 m/s with the avoidance law; posts and
/// boxes are placed uniformly at random, rejecting any whose bounding circle comes closer
/// than `min_gap_m` to another's, reaches the keep-out zone round the start, or leaves
/// the room. Errors say which parameter to change.
pub fn obstacle_field(params: &FieldParams) -> Result<SceneFile, String> {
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
    let start = (1.0, 0.5 * height);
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
            let clear_of_start = dist(at, start) > params.keep_out_m + reach;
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
            ..ObstacleSpec::new(shape, at)
        });
    }
    Ok(SceneFile {
        faults: Vec::new(),
        name: format!("field_{}", params.seed),
        description: format!(
            "A generated field of {} posts and {} boxes (seed {}, gap {} m)",
            params.posts, params.boxes, params.seed, params.min_gap_m
        ),
        seed: params.seed,
        duration_s: (width - 2.0) / 0.1 + 20.0,
        physics_rate_hz: clusterspace::sim::DEFAULT_PHYSICS_RATE_HZ,
        world: WorldSpec {
            min: (0.0, 0.0),
            max: (width, height),
            floor_friction: clusterspace::chassis::DEFAULT_FLOOR_FRICTION,
        },
        obstacles,
        robots: vec![
            RobotSpec::new("pair1", "omnibot", (start.0, start.1 + PAIR_D_M), 0.0),
            RobotSpec::new("pair2", "omnibot", (start.0, start.1 - PAIR_D_M), 0.0),
        ],
        clusters: vec![ClusterSpec {
            name: "pair".into(),
            kind: ClusterKindSpec::Pair,
            robots: vec!["pair1".into(), "pair2".into()],
            mission: MissionSpec::pair_velocity((0.1, 0.0), PAIR_D_M),
            controller: ControllerSpec {
                rate_hz: 4.0,
                gains: GainsSpec {
                    xc: 0.0,
                    yc: 0.0,
                    d: 0.5,
                    theta_c: 0.3,
                    phi1: 0.5,
                    phi2: 0.5,
                    ..GainsSpec::default()
                },
                ..ControllerSpec::default()
            },
            avoidance: AvoidanceSpec::normalised_r2(0.03, 1.0),
            sensing: SensingSpec::default(),
            safety: None,
        }],
        tracker: VisionSpec::default(),
        gps_bias: Default::default(),
        expectations: ExpectationsSpec::default(),
        cluster: None,
        controller: None,
        avoidance: None,
        sensing: None,
    })
}

/// `v` to the millimetre.
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}
