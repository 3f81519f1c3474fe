//! Progress along a mission, deadlock detection and local-minimum escape.
//!
//! Progress is the centroid's displacement along the direction the nominal law commands
//! it (`C_dot_des + Kp (C_des - C)`, the centroid's part), against the distance that
//! command asks for: a cluster that moves as commanded makes progress at the commanded
//! speed, one held by a potential field's local minimum makes none while it is told to
//! move. Only a command that asks for a meaningful share of the mission's own speed counts
//! ([`meaningful_command_m_s`]: a tenth of it, and never less than 5 mm/s): a cluster
//! holding its goal, or regulating a residual error, is not told to move. A cluster is
//! deadlocked when, over the last `window_s`, such a command asked for at least half a
//! window's travel at that speed and its progress stayed below `stall_fraction` of the
//! commanded distance. Progress, commanded distance and so efficacy count the same
//! samples. A stall is found `(1 - stall_fraction) window_s` after it starts when the
//! cluster stops dead, so the time deadlocked counts that much when one is found.
//!
//! An escape starts when the controller finds its own cluster deadlocked (from its
//! estimate) and acts until the field lets the cluster go: until the cluster law's own
//! command, repulsion included, moves the centroid along the nominal command at half the
//! nominal speed or more (the controller's test, in `control`, from the sensed obstacles
//! rather than the noisy estimate) and, for a rotation, not before a window has passed.
//! The controller's monitor then starts a fresh window, so the next stall is found a
//! whole window later:
//!
//! | field | escape velocity of robot i |
//! |---|---|
//! | [`EscapeField::Vortex`] | `e_i = s k perp(V_i)`: its repulsion turned a quarter turn, a circulatory field around what repels it; the sense s is fixed when the escape starts, towards the side the repulsion already leans (counter-clockwise on a tie) |
//! | [`EscapeField::Dither`] | `e = k |v_cmd| u`, one random unit vector u for the whole cluster, drawn again every `period_s` |
//!
//! and the cluster uses them by [`EscapeMotion`]: translating adds `sum_i e_i` (a
//! dither's `e` once) to the centroid's rate; rotating turns theta_c at the rate that
//! moves the farthest robot at `sum_i |e_i|` (`|e|`), in the sense the repulsion's moment
//! turns it (clockwise on a tie; a dither's own random sign): the paper's note that a pair
//! may avoid an obstacle by translating or by rotating.

use std::collections::VecDeque;

use nalgebra::{Point2, Vector2};

use super::error::{MathResult, ParamCheck, ParamError, first_error, positive, probability};

/// One stored point of a [`ProgressMonitor`]: time, s; progress and commanded distance so
/// far, m.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
struct ProgressSample {
    time_s: f64,
    progress_m: f64,
    commanded_m: f64,
}

/// The deadlock window of the run metrics and of an escape by default, s.
pub const DEFAULT_DEADLOCK_WINDOW_S: f64 = 5.0;

/// The stall fraction of the run metrics and of an escape by default.
pub const DEFAULT_STALL_FRACTION: f64 = 0.2;

/// Commanded distances below this, m, mean no command at all (efficacy is `None`).
const STILL_COMMAND_M: f64 = 1e-6;

/// The share of the mission's own speed a command must ask for to count as a command to
/// move ([`meaningful_command_m_s`]).
pub const MEANINGFUL_COMMAND_SHARE: f64 = 0.1;

/// The slowest command that ever counts as a command to move, m/s, whatever the mission's
/// speed (a mission that holds still, a pilot's).
pub const MIN_MEANINGFUL_COMMAND_M_S: f64 = 0.005;

/// The slowest centroid command, m/s, that counts as asking a cluster to move, for a
/// mission whose own speed is `cruise_speed_m_s` (`None`: unknown, as a pilot's):
/// [`MEANINGFUL_COMMAND_SHARE`] of it, and at least [`MIN_MEANINGFUL_COMMAND_M_S`].
pub fn meaningful_command_m_s(cruise_speed_m_s: Option<f64>) -> f64 {
    (MEANINGFUL_COMMAND_SHARE * cruise_speed_m_s.unwrap_or(0.0)).max(MIN_MEANINGFUL_COMMAND_M_S)
}

/// Samples a window keeps, at most (older ones are thinned to this spacing).
const WINDOW_SAMPLES: f64 = 64.0;

/// Progress along a mission over time, and whether it has stalled.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(default)
)]
pub struct ProgressMonitor {
    /// The window progress is judged over, s.
    pub window_s: f64,
    /// The share of the commanded distance below which the window is a stall.
    pub stall_fraction: f64,
    /// The slowest centroid command that counts, m/s ([`meaningful_command_m_s`]).
    pub min_command_m_s: f64,
    /// Progress so far: the centroid's displacement along the commanded direction while
    /// the command counted, m.
    pub progress_m: f64,
    /// Distance commanded so far by commands that counted, m.
    pub commanded_m: f64,
    /// Time deadlocked so far, s: from `(1 - stall_fraction) window_s` before each stall
    /// was found (no earlier than the last one's end) to its end.
    pub deadlock_s: f64,
    last: Option<(f64, Point2<f64>)>,
    /// When the monitor last found the cluster deadlocked, and whether it did at the last
    /// sample.
    last_deadlocked: Option<(f64, bool)>,
    samples: VecDeque<ProgressSample>,
}

impl Default for ProgressMonitor {
    /// A [`DEFAULT_DEADLOCK_WINDOW_S`] window and a [`DEFAULT_STALL_FRACTION`] stall.
    fn default() -> Self {
        Self {
            window_s: DEFAULT_DEADLOCK_WINDOW_S,
            stall_fraction: DEFAULT_STALL_FRACTION,
            min_command_m_s: MIN_MEANINGFUL_COMMAND_M_S,
            progress_m: 0.0,
            commanded_m: 0.0,
            deadlock_s: 0.0,
            last: None,
            last_deadlocked: None,
            // A full window's samples and the one before it, so that a run's monitor
            // never grows once made.
            samples: VecDeque::with_capacity(WINDOW_SAMPLES as usize + 4),
        }
    }
}

impl ProgressMonitor {
    /// A monitor that judges progress over `window_s` against `stall_fraction` of the
    /// commanded distance.
    pub fn new(window_s: f64, stall_fraction: f64) -> MathResult<Self> {
        positive("deadlock window (s)", window_s, false)?;
        probability("deadlock stall fraction", stall_fraction)?;
        Ok(Self {
            window_s,
            stall_fraction,
            ..Self::default()
        })
    }

    /// The same monitor for a mission whose own speed is `cruise_speed_m_s` (`None`:
    /// unknown): commands slower than [`meaningful_command_m_s`] of it do not count.
    pub fn for_mission(self, cruise_speed_m_s: Option<f64>) -> Self {
        Self {
            min_command_m_s: meaningful_command_m_s(cruise_speed_m_s),
            ..self
        }
    }

    /// Adds the centroid at `time_s` and the centroid velocity the nominal law commands,
    /// m/s (held since the last call); returns whether the cluster is deadlocked now.
    pub fn add(&mut self, time_s: f64, centroid: Point2<f64>, commanded: Vector2<f64>) -> bool {
        let mut dt = 0.0;
        if let Some((t, p)) = self.last {
            dt = time_s - t;
            let speed = commanded.norm();
            if speed >= self.min_command_m_s && speed > 0.0 && dt > 0.0 {
                self.progress_m += (centroid - p).dot(&(commanded / speed));
                self.commanded_m += speed * dt;
            }
        }
        self.last = Some((time_s, centroid));
        let spacing = self.window_s / WINDOW_SAMPLES;
        if self
            .samples
            .back()
            .is_none_or(|s| time_s - s.time_s >= spacing)
        {
            self.samples.push_back(ProgressSample {
                time_s,
                progress_m: self.progress_m,
                commanded_m: self.commanded_m,
            });
        }
        // Keep the newest sample at least a window old, and nothing older.
        while self
            .samples
            .get(1)
            .is_some_and(|s| time_s - s.time_s >= self.window_s)
        {
            self.samples.pop_front();
        }
        let deadlocked = self.deadlocked(time_s);
        if deadlocked {
            self.deadlock_s += match self.last_deadlocked {
                Some((_, true)) => dt,
                // Found now: the stall began about this long ago, not before the last one
                // ended.
                Some((ended_s, false)) => self.detection_delay_s().min(time_s - ended_s),
                None => self.detection_delay_s(),
            };
        }
        self.last_deadlocked = match (deadlocked, self.last_deadlocked) {
            (true, _) => Some((time_s, true)),
            (false, Some((ended_s, _))) => Some((ended_s, false)),
            (false, None) => None,
        };
        deadlocked
    }

    /// How long after a cluster stops dead its stall is found, s.
    fn detection_delay_s(&self) -> f64 {
        (1.0 - self.stall_fraction) * self.window_s
    }

    /// Whether, over the window ending at `time_s`, commands that count asked for at least
    /// half a window's travel at [`ProgressMonitor::min_command_m_s`] and progress stayed
    /// below its stall fraction of it.
    fn deadlocked(&self, time_s: f64) -> bool {
        let Some(oldest) = self.samples.front() else {
            return false;
        };
        if time_s - oldest.time_s < self.window_s - 1e-9 {
            return false;
        }
        let commanded = self.commanded_m - oldest.commanded_m;
        let progress = self.progress_m - oldest.progress_m;
        commanded > STILL_COMMAND_M
            && commanded >= 0.5 * self.min_command_m_s * self.window_s
            && progress < self.stall_fraction * commanded
    }

    /// Forgets the window (not the totals): a stall is judged again only once a whole
    /// window has passed.
    pub fn restart(&mut self) {
        self.samples.clear();
        if let Some((time_s, _)) = self.last {
            self.samples.push_back(ProgressSample {
                time_s,
                progress_m: self.progress_m,
                commanded_m: self.commanded_m,
            });
        }
    }

    /// Progress over the distance commanded so far (`None` before any command).
    pub fn efficacy(&self) -> Option<f64> {
        (self.commanded_m > STILL_COMMAND_M).then(|| self.progress_m / self.commanded_m)
    }
}

/// How an escape moves the robots ([`EscapeParams::field`]); a scene file writes
/// `Vortex(gain: 1.0)` or `Dither(gain: 1.0, period_s: 2.0)`, each field optional.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub enum EscapeField {
    /// Each robot's repulsion turned a quarter turn, times `gain` (dimensionless).
    Vortex {
        /// k: the circulatory speed over the repulsive speed.
        #[cfg_attr(
            feature = "sim",
            serde(default = "default_one", skip_serializing_if = "is_default_one")
        )]
        gain: f64,
    },
    /// A random push at `gain` times the commanded speed, redrawn every `period_s`.
    Dither {
        /// k: the push's speed over the commanded centroid speed.
        #[cfg_attr(
            feature = "sim",
            serde(default = "default_one", skip_serializing_if = "is_default_one")
        )]
        gain: f64,
        /// How long each random direction is held, s.
        #[cfg_attr(
            feature = "sim",
            serde(
                default = "default_dither_period_s",
                skip_serializing_if = "is_default_dither_period_s"
            )
        )]
        period_s: f64,
    },
}

#[cfg(feature = "sim")]
serde_f64_default!(default_one, is_default_one, 1.0);
#[cfg(feature = "sim")]
serde_f64_default!(default_dither_period_s, is_default_dither_period_s, 2.0);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_escape_window_s,
    is_default_escape_window_s,
    DEFAULT_DEADLOCK_WINDOW_S
);
#[cfg(feature = "sim")]
serde_f64_default!(
    default_stall_fraction,
    is_default_stall_fraction,
    DEFAULT_STALL_FRACTION
);

/// Whether an escape translates or rotates the cluster ([`EscapeParams::motion`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub enum EscapeMotion {
    /// The escape adds to the centroid's rate.
    #[default]
    Translate,
    /// The escape turns theta_c.
    Rotate,
}

impl EscapeMotion {
    /// Whether this is the default, [`EscapeMotion::Translate`].
    pub fn is_translate(&self) -> bool {
        *self == Self::Translate
    }
}

/// Local-minimum escape: what the cluster does once it finds itself deadlocked. A scene
/// file writes `escape: (field: Vortex(gain: 1.0), motion: Rotate)`; all but the field
/// are optional.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Escape", deny_unknown_fields)
)]
pub struct EscapeParams {
    /// The escape's field.
    pub field: EscapeField,
    /// Translate or rotate.
    #[cfg_attr(
        feature = "sim",
        serde(default, skip_serializing_if = "EscapeMotion::is_translate")
    )]
    pub motion: EscapeMotion,
    /// The window a stall is judged over, s (the escape also lasts this long after one).
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_escape_window_s",
            skip_serializing_if = "is_default_escape_window_s"
        )
    )]
    pub window_s: f64,
    /// The share of the commanded distance below which a window is a stall.
    #[cfg_attr(
        feature = "sim",
        serde(
            default = "default_stall_fraction",
            skip_serializing_if = "is_default_stall_fraction"
        )
    )]
    pub stall_fraction: f64,
}

impl EscapeParams {
    /// Every parameter out of range, at its field (named as a scene's `escape` names it).
    pub fn check(&self) -> Vec<ParamError> {
        let mut field = ParamCheck::default();
        match self.field {
            EscapeField::Vortex { gain } => {
                field.positive("gain", "vortex escape gain", gain, false);
            }
            EscapeField::Dither { gain, period_s } => {
                field.positive("gain", "dither escape gain", gain, false);
                field.positive("period_s", "dither period (s)", period_s, false);
            }
        }
        let mut c = ParamCheck::default();
        c.nested("field", field.done());
        c.positive("window_s", "escape window (s)", self.window_s, false);
        c.probability(
            "stall_fraction",
            "escape stall fraction",
            self.stall_fraction,
            "use a share of the commanded progress, such as 0.2",
        );
        c.done()
    }

    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> MathResult<()> {
        first_error(self.check())
    }

    /// The cluster velocity of the escape, (centroid rate m/s, theta_c rate rad/s
    /// clockwise), for robots at `arms` from the centroid with repulsions `repulsion`
    /// (m/s), a commanded centroid speed `commanded_m_s`, the sense `sense` (+1 or -1,
    /// [`EscapeParams::sense`]) and, for a dither, the unit direction `dither`.
    pub fn cluster_velocity(
        &self,
        arms: &[Vector2<f64>],
        repulsion: &[Vector2<f64>],
        commanded_m_s: f64,
        sense: f64,
        dither: Vector2<f64>,
    ) -> (Vector2<f64>, f64) {
        let arm = arms.iter().map(|a| a.norm()).fold(0.0, f64::max);
        let (translation, speed) = match self.field {
            EscapeField::Vortex { gain } => {
                let pushes = repulsion
                    .iter()
                    .map(|v| sense * gain * Vector2::new(-v.y, v.x));
                pushes.fold((Vector2::zeros(), 0.0), |(sum, speed), e| {
                    (sum + e, speed + e.norm())
                })
            }
            EscapeField::Dither { gain, .. } => {
                let e = dither * gain * commanded_m_s;
                (e, e.norm())
            }
        };
        match self.motion {
            EscapeMotion::Translate => (translation, 0.0),
            EscapeMotion::Rotate if arm > super::COINCIDENT_POINT_M => {
                (Vector2::zeros(), sense * speed / arm)
            }
            EscapeMotion::Rotate => (Vector2::zeros(), 0.0),
        }
    }

    /// The escape's sense when it starts, +1 or -1: for translation, counter-clockwise
    /// (+1) when the repulsion leans left of the commanded direction `commanded` (or
    /// straight back); for rotation, +1 (clockwise) when the repulsion's moment about the
    /// centroid turns the cluster clockwise (or none). A dither's rotation takes the sign
    /// of its direction's component across the commanded direction instead.
    pub fn sense(
        &self,
        arms: &[Vector2<f64>],
        repulsion: &[Vector2<f64>],
        commanded: Vector2<f64>,
        dither: Vector2<f64>,
    ) -> f64 {
        let sign = |x: f64| if x < 0.0 { -1.0 } else { 1.0 };
        let along = commanded.try_normalize(1e-12).unwrap_or_else(Vector2::x);
        match (self.motion, self.field) {
            (EscapeMotion::Translate, _) => {
                // A quarter turn counter-clockwise of V points left of `along` when V
                // points back: the sense that goes round on the side V leans to.
                let lateral: f64 = repulsion.iter().map(|v| along.perp(v)).sum();
                let back: f64 = repulsion.iter().map(|v| -along.dot(v)).sum();
                sign(-lateral * sign(back))
            }
            (EscapeMotion::Rotate, EscapeField::Vortex { .. }) => {
                let ccw: f64 = arms
                    .iter()
                    .zip(repulsion)
                    .filter(|(a, _)| a.norm_squared() > 0.0)
                    .map(|(a, v)| a.perp(v) / a.norm_squared())
                    .sum();
                sign(-ccw)
            }
            (EscapeMotion::Rotate, EscapeField::Dither { .. }) => sign(along.perp(&dither)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cluster_that_moves_as_commanded_is_never_deadlocked() {
        let mut monitor = ProgressMonitor::new(5.0, 0.2).unwrap();
        for k in 0..400 {
            let t = k as f64 * 0.05;
            assert!(!monitor.add(t, Point2::new(0.1 * t, 0.0), Vector2::new(0.1, 0.0)));
        }
        assert!((monitor.efficacy().unwrap() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_stall_is_found_one_window_after_it_starts_and_ends_when_progress_resumes() {
        let mut monitor = ProgressMonitor::new(5.0, 0.2).unwrap();
        let v = Vector2::new(0.1, 0.0);
        let mut x = 0.0;
        let mut first_stall = None;
        let mut last_stall = None;
        for k in 0..=600 {
            let t = k as f64 * 0.05;
            // Moving for 5 s, stuck from 5 to 15 s, moving again after.
            if !(5.0..15.0).contains(&t) && k > 0 {
                x += 0.1 * 0.05;
            }
            if monitor.add(t, Point2::new(x, 0.0), v) {
                first_stall.get_or_insert(t);
                last_stall = Some(t);
            }
        }
        let first = first_stall.expect("a 10 s stall is found");
        assert!((9.0..=10.2).contains(&first), "found at {first}");
        // Once moving again, the window's progress passes 20 % within about 1 s.
        let last = last_stall.unwrap();
        assert!((15.0..=16.2).contains(&last), "ended at {last}");
    }

    #[test]
    fn a_residual_command_below_the_missions_meaningful_share_is_no_deadlock() {
        // At rest at its goal, the P law still commands 2e-4 m/s on a 0.2 m/s mission.
        let mut monitor = ProgressMonitor::default().for_mission(Some(0.2));
        assert!((monitor.min_command_m_s - 0.02).abs() < 1e-12);
        for k in 0..2400 {
            let t = k as f64 / 240.0;
            assert!(!monitor.add(t, Point2::origin(), Vector2::new(2e-4, 0.0)));
        }
        assert_eq!((monitor.deadlock_s, monitor.efficacy()), (0.0, None));
        // A slow mission still ignores what is below 5 mm/s.
        assert_eq!(
            meaningful_command_m_s(Some(0.01)),
            MIN_MEANINGFUL_COMMAND_M_S
        );
        assert_eq!(meaningful_command_m_s(None), MIN_MEANINGFUL_COMMAND_M_S);
    }

    #[test]
    fn the_time_deadlocked_counts_from_when_the_stall_began() {
        let mut monitor = ProgressMonitor::new(5.0, 0.2)
            .unwrap()
            .for_mission(Some(0.1));
        let v = Vector2::new(0.1, 0.0);
        let mut x = 0.0;
        for k in 1..=1200 {
            let t = k as f64 * 0.05;
            // Moving for 10 s, stuck from 10 to 40 s, moving again after.
            if !(10.0..40.0).contains(&t) {
                x += 0.1 * 0.05;
            }
            monitor.add(t, Point2::new(x, 0.0), v);
        }
        // 30 s stuck; found 4 s in, counted from then back, and it ends about 1 s after
        // the cluster moves again.
        assert!(
            (29.5..=31.5).contains(&monitor.deadlock_s),
            "{}",
            monitor.deadlock_s
        );
        // Efficacy over the same samples: 30 of the 60 s commanded were travelled.
        assert!((monitor.efficacy().unwrap() - 0.5).abs() < 0.01);
    }

    #[test]
    fn a_stall_found_again_soon_after_one_ends_is_not_counted_twice() {
        let mut monitor = ProgressMonitor::new(5.0, 0.2).unwrap();
        let v = Vector2::new(0.1, 0.0);
        let mut x = 0.0;
        let mut found = 0;
        let mut was = false;
        for k in 1..=1200 {
            let t = k as f64 * 0.05;
            // Stuck from 5 s to 55 s but for a 1.5 s lurch forward at 20 s.
            if !(5.0..55.0).contains(&t) || (20.0..21.5).contains(&t) {
                x += 0.1 * 0.05;
            }
            let now = monitor.add(t, Point2::new(x, 0.0), v);
            found += usize::from(now && !was);
            was = now;
        }
        assert!(found >= 1);
        // Never more than the 60 s run, and about the 48.5 s stuck.
        assert!(
            (47.0..=51.5).contains(&monitor.deadlock_s),
            "{}",
            monitor.deadlock_s
        );
    }

    #[test]
    fn no_command_is_no_deadlock() {
        let mut monitor = ProgressMonitor::new(1.0, 0.5).unwrap();
        for k in 0..100 {
            assert!(!monitor.add(k as f64 * 0.1, Point2::origin(), Vector2::zeros()));
        }
        assert_eq!(monitor.efficacy(), None);
        assert!(ProgressMonitor::new(0.0, 0.5).is_err());
        assert!(ProgressMonitor::new(1.0, 1.5).is_err());
    }

    #[test]
    fn a_vortex_goes_round_on_the_side_the_repulsion_leans_to() {
        let escape = EscapeParams {
            field: EscapeField::Vortex { gain: 1.0 },
            motion: EscapeMotion::Translate,
            window_s: 5.0,
            stall_fraction: 0.2,
        };
        let arms = [Vector2::new(0.0, 1.0), Vector2::new(0.0, -1.0)];
        // Robot 1 pushed back and a little down (the obstacle is ahead and above it).
        let repulsion = [Vector2::new(-0.1, -0.02), Vector2::zeros()];
        let forward = Vector2::new(0.1, 0.0);
        let s = escape.sense(&arms, &repulsion, forward, Vector2::zeros());
        let (v, rate) = escape.cluster_velocity(&arms, &repulsion, 0.1, s, Vector2::zeros());
        assert!(v.y < -0.09 && rate == 0.0, "goes down: {v:?}");
        // Straight back: counter-clockwise, whose quarter turn of a backward push points
        // right of the +x travel; either way the escape is sideways.
        let straight = [Vector2::new(-0.1, 0.0), Vector2::zeros()];
        let s = escape.sense(&arms, &straight, forward, Vector2::zeros());
        let (v, _) = escape.cluster_velocity(&arms, &straight, 0.1, s, Vector2::zeros());
        assert!(v.x.abs() < 1e-12 && v.y.abs() > 0.09, "{v:?}");
    }

    #[test]
    fn a_rotating_escape_turns_the_way_the_repulsion_moment_does() {
        let escape = EscapeParams {
            field: EscapeField::Vortex { gain: 1.0 },
            motion: EscapeMotion::Rotate,
            window_s: 5.0,
            stall_fraction: 0.2,
        };
        // theta_c = 0 pair travelling +x, robot 1 at +y pushed straight back: the push's
        // moment about the centroid is counter-clockwise, so theta_c falls.
        let arms = [Vector2::new(0.0, 2.0), Vector2::new(0.0, -2.0)];
        let repulsion = [Vector2::new(-0.1, 0.0), Vector2::zeros()];
        let s = escape.sense(&arms, &repulsion, Vector2::x(), Vector2::zeros());
        assert_eq!(s, -1.0);
        let (v, rate) = escape.cluster_velocity(&arms, &repulsion, 0.1, s, Vector2::zeros());
        assert_eq!(v, Vector2::zeros());
        assert!((rate + 0.1 / 2.0).abs() < 1e-12, "{rate}");
    }

    #[test]
    fn a_dither_pushes_at_its_share_of_the_commanded_speed() {
        let escape = EscapeParams {
            field: EscapeField::Dither {
                gain: 0.5,
                period_s: 2.0,
            },
            motion: EscapeMotion::Translate,
            window_s: 5.0,
            stall_fraction: 0.2,
        };
        let u = Vector2::new(0.6, 0.8);
        let (v, _) = escape.cluster_velocity(&[], &[], 0.2, 1.0, u);
        assert!((v - u * 0.1).norm() < 1e-12);
        assert!(
            EscapeParams {
                field: EscapeField::Dither {
                    gain: 0.5,
                    period_s: 0.0
                },
                ..escape
            }
            .validate()
            .is_err()
        );
    }
}
