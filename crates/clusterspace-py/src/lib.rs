//! `clusterspace._native`: the simulator as a Python extension (PyO3). A `Sim` is one
//! headless world played from a scene; its observations come back as numpy arrays and its
//! report as the JSON report's dict. The package `clusterspace` (python/) re-exports it.

mod vec_sim;
mod world;

use clusterspace::control::{
    Cluster, ClusterAvoidance, ClusterCommand, ClusterDesired, ClusterMap, ControlStatus,
    NominalCommand, SeenObstacles,
};
use clusterspace::math::ClusterVector;
use clusterspace::metrics::RunMetrics;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::Scene;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use vec_sim::VecSim;
use world::{
    RobotStates, is_pilot, measured_variables, name_of, scene_of, set_pilot_rates, true_variables,
    variable_names,
};

/// A cluster's occupancy map at `now_s` as `observe(maps=True)` gives it.
fn map_dict<'py>(
    py: Python<'py>,
    grid: &clusterspace::math::OccupancyGrid,
    now_s: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (columns, rows) = grid.size();
    let params = grid.params();
    let log_odds = grid.log_odds_rows(now_s);
    let threshold = params.occupied_log_odds as f32;
    let occupied: Vec<bool> = log_odds.iter().map(|l| *l > threshold).collect();
    let shaped = |e: numpy::ndarray::ShapeError| PyRuntimeError::new_err(e.to_string());
    let dict = PyDict::new(py);
    dict.set_item(
        "log_odds",
        Array2::from_shape_vec((rows, columns), log_odds)
            .map_err(shaped)?
            .into_pyarray(py),
    )?;
    dict.set_item(
        "occupied",
        Array2::from_shape_vec((rows, columns), occupied)
            .map_err(shaped)?
            .into_pyarray(py),
    )?;
    let origin = grid.origin_m();
    dict.set_item("origin_m", (origin.x, origin.y))?;
    dict.set_item("cell_m", params.cell_m)?;
    dict.set_item("occupied_log_odds", params.occupied_log_odds)?;
    Ok(dict)
}

create_exception!(
    _native,
    SceneError,
    PyValueError,
    "A scene that does not check: the message names the file, the line and column, and the fix."
);

/// One simulated world, played headless from a scene: stepped, run, observed and reported.
#[pyclass(unsendable)]
struct Sim {
    sim: HeadlessSim,
    scene: Scene,
}

#[pymethods]
impl Sim {
    /// A world spawned from `scene`: the path of a scene file (`.ron`) or a scene's text;
    /// `seed` (0 to 2^64 - 1) seeds the sensors' noise in place of the scene's `seed`.
    /// Raises `SceneError` with the checker's messages (file:line:column, and the fix).
    #[staticmethod]
    #[pyo3(signature = (scene, seed = None))]
    fn from_scene(scene: &str, seed: Option<u64>) -> PyResult<Self> {
        let mut scene =
            scene_of(scene).map_err(|errors| SceneError::new_err(errors.to_string()))?;
        if let Some(seed) = seed {
            scene.file.seed = seed;
        }
        Ok(Self {
            sim: HeadlessSim::from_scene(&scene),
            scene,
        })
    }

    /// Advances the world by `n` physics ticks (1 / `physics_rate_hz` s each).
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, n: u64) -> PyResult<()> {
        self.sim.step(n);
        self.halted()
    }

    /// Advances the world by `seconds` of simulated time (whole ticks).
    fn run_for(&mut self, seconds: f64) -> PyResult<()> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "run_for({seconds}): give a number of simulated seconds, 0 or more"
            )));
        }
        self.sim.run_for(seconds);
        self.halted()
    }

    /// Simulated time so far, s.
    #[getter]
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// The scene's name.
    #[getter]
    fn name(&self) -> String {
        self.scene.file.name.clone()
    }

    /// Physics ticks a simulated second, Hz.
    #[getter]
    fn physics_rate_hz(&self) -> f64 {
        self.scene.file.physics_rate_hz
    }

    /// The world's rectangle: ((x_min, y_min), (x_max, y_max)), m.
    #[getter]
    fn world_bounds(&self) -> ((f64, f64), (f64, f64)) {
        (self.scene.file.world.min, self.scene.file.world.max)
    }

    /// The world now, as numpy arrays:
    /// - `time_s`: simulated time, s;
    /// - `robot_names`: the robots, in scene order;
    /// - `robot_poses`: (robots, 3): x, y (m) and heading (rad, counter-clockwise from +x);
    /// - `robot_velocities`: (robots, 3): vx, vy (m/s) and the yaw rate (rad/s);
    /// - `clusters`: per cluster, a dict of
    ///   - `name`, `robots` (its robots' rows in `robot_poses`, robot 1 first) and
    ///     `variables` (the cluster variables' names, as the report names them);
    ///   - `pilot`: whether it follows a pilot's reference (`mission: Pilot`), which
    ///     `set_reference` drives;
    ///   - `true` (the variables from the true poses) and `measured` (from the sensed
    ///     poses, `None` while the sensors have nothing to give);
    ///   - as of the controller's last update: `desired` and `desired_rate` (the reference
    ///     C_des, C_dot_des), `nominal` (the nominal law's rates), `avoidance` (the cluster
    ///     repulsion as rates of the variables, zero without the cluster law), `command`
    ///     (the total, scaled: `command_scale * (nominal + avoidance)`), `command_scale`
    ///     (1: not scaled to the wheels' limits), `robot_commands` ((robots, 3): each
    ///     robot's commanded vx, vy in m/s and yaw rate in rad/s) and `status` (`Idle`,
    ///     `Tracking`, `NoEstimate`, `Singular`, `ObstaclesUnseen`);
    ///   - `obstacle_points`: per robot, the obstacle points it saw at that update as a
    ///     (points, 2) array of world x, y (m);
    ///   - `shape_error_m` (the largest distance from a robot to its place in the
    ///     reference's shape, now) and `collisions` (its robots' contact starts so far);
    ///   - with `maps=True`, `map`: a `Goal` mission's occupancy map (`None` for other
    ///     missions, or before its first update), a dict of `log_odds` ((rows, columns)
    ///     float32, row 0 at the world's lower edge; 0 is unknown, above
    ///     `occupied_log_odds` occupied), `occupied` ((rows, columns) bool), `origin_m` (the
    ///     lower-left corner), `cell_m` and `occupied_log_odds`;
    /// - `collisions`: the world's contact starts so far.
    #[pyo3(signature = (maps = false))]
    fn observe<'py>(&mut self, py: Python<'py>, maps: bool) -> PyResult<Bound<'py, PyDict>> {
        let entities = self
            .sim
            .scene_entities()
            .cloned()
            .ok_or_else(|| PyRuntimeError::new_err("the world has no scene"))?;
        let world = self.sim.world();
        let robots = RobotStates::of(world, &entities.robots);
        let rows = |flat: Vec<f64>| {
            Array2::from_shape_vec((flat.len() / 3, 3), flat).expect("three numbers a robot")
        };
        let clusters = PyList::empty(py);
        for entity in &entities.clusters {
            let Some(cluster) = world.get::<Cluster>(*entity) else {
                continue;
            };
            let true_values = true_variables(world, cluster).map(|c| c.0.to_vec());
            let measured = measured_variables(world, *entity).map(|c| c.0.to_vec());
            let variables = variable_names(cluster);
            let dimension = variables.len();
            let vector = |v: Option<&ClusterVector>| {
                let mut values = v.map_or_else(Vec::new, |v| v.0.to_vec());
                values.resize(dimension, 0.0);
                PyArray1::from_vec(py, values)
            };
            let desired = world.get::<ClusterDesired>(*entity);
            let command = world.get::<ClusterCommand>(*entity);
            let avoidance = world
                .get::<ClusterAvoidance>(*entity)
                .and_then(|a| a.repulsion.as_ref())
                .map(|r| r.to_cluster_vector(&cluster.kind));
            let robot_commands: Vec<f64> = command
                .map(|c| c.robot_velocity.as_slice())
                .unwrap_or_default()
                .iter()
                .flat_map(|r| [r.velocity_m_s[0], r.velocity_m_s[1], r.yaw_rate_rad_s])
                .collect();
            let seen = PyList::empty(py);
            if let Some(obstacles) = world.get::<SeenObstacles>(*entity) {
                for points in &obstacles.points {
                    let flat = points
                        .iter()
                        .flat_map(|p| [p.position.x, p.position.y])
                        .collect::<Vec<_>>();
                    let array = Array2::from_shape_vec((points.len(), 2), flat)
                        .expect("two numbers a point");
                    seen.append(array.into_pyarray(py))?;
                }
            }
            let metrics = world
                .resource::<RunMetrics>()
                .clusters
                .iter()
                .find(|m| m.cluster == *entity);
            let rows_of =
                |robot: &bevy::prelude::Entity| entities.robots.iter().position(|r| r == robot);
            let dict = PyDict::new(py);
            dict.set_item("name", name_of(world, *entity))?;
            dict.set_item(
                "robots",
                cluster
                    .robots
                    .iter()
                    .filter_map(rows_of)
                    .collect::<Vec<_>>(),
            )?;
            dict.set_item("variables", variables)?;
            dict.set_item("pilot", is_pilot(cluster))?;
            dict.set_item("true", true_values.map(|v| PyArray1::from_vec(py, v)))?;
            dict.set_item("measured", measured.map(|v| PyArray1::from_vec(py, v)))?;
            dict.set_item("desired", vector(desired.map(|d| &d.pose)))?;
            dict.set_item("desired_rate", vector(desired.map(|d| &d.rate)))?;
            dict.set_item(
                "nominal",
                vector(world.get::<NominalCommand>(*entity).map(|n| &n.0)),
            )?;
            dict.set_item("avoidance", vector(avoidance.as_ref()))?;
            dict.set_item("command", vector(command.map(|c| &c.total)))?;
            dict.set_item("command_scale", command.map_or(1.0, |c| c.scale))?;
            dict.set_item("robot_commands", rows(robot_commands).into_pyarray(py))?;
            dict.set_item(
                "status",
                format!(
                    "{:?}",
                    world
                        .get::<ControlStatus>(*entity)
                        .copied()
                        .unwrap_or_default()
                ),
            )?;
            dict.set_item("obstacle_points", seen)?;
            dict.set_item(
                "shape_error_m",
                metrics.map_or(0.0, |m| m.shape_error_m.last),
            )?;
            dict.set_item("collisions", metrics.map_or(0, |m| m.collisions))?;
            if maps {
                let grid = world
                    .get::<ClusterMap>(*entity)
                    .and_then(|m| m.grid.as_ref());
                dict.set_item(
                    "map",
                    grid.map(|g| map_dict(py, g, self.sim.time_s()))
                        .transpose()?,
                )?;
            }
            clusters.append(dict)?;
        }
        let observation = PyDict::new(py);
        observation.set_item("time_s", self.sim.time_s())?;
        observation.set_item("robot_names", robots.names)?;
        observation.set_item("robot_poses", rows(robots.poses).into_pyarray(py))?;
        observation.set_item("robot_velocities", rows(robots.velocities).into_pyarray(py))?;
        observation.set_item("clusters", clusters)?;
        observation.set_item("collisions", world.resource::<RunMetrics>().collisions)?;
        Ok(observation)
    }

    /// Sets the reference rates of cluster `cluster` (its index in the scene or its name),
    /// a pilot cluster (`mission: Pilot`): `rates` are the cluster variables' velocities,
    /// in `observe()`'s `variables` order (m/s, rad/s), held until set again. Raises
    /// `ValueError` for an unknown cluster, one that follows a mission, or rates of the
    /// wrong length or not finite.
    fn set_reference(&mut self, cluster: &Bound<'_, PyAny>, rates: Vec<f64>) -> PyResult<()> {
        let clusters = self
            .sim
            .scene_entities()
            .map(|e| e.clusters.clone())
            .unwrap_or_default();
        let world = self.sim.world();
        let entity = if let Ok(index) = cluster.extract::<usize>() {
            clusters.get(index).copied().ok_or_else(|| {
                PyValueError::new_err(format!(
                    "set_reference: cluster {index}: the scene has {} cluster(s), 0 to {}",
                    clusters.len(),
                    clusters.len().saturating_sub(1)
                ))
            })?
        } else {
            let name: String = cluster.extract()?;
            clusters
                .iter()
                .copied()
                .find(|e| name_of(world, *e) == name)
                .ok_or_else(|| {
                    let known: Vec<String> = clusters.iter().map(|e| name_of(world, *e)).collect();
                    PyValueError::new_err(format!(
                        "set_reference: no cluster {name:?}; the scene's are {}",
                        known.join(", ")
                    ))
                })?
        };
        let plan = world
            .get::<Cluster>(entity)
            .ok_or_else(|| PyRuntimeError::new_err("the cluster is gone from the world"))?;
        let label = name_of(world, entity);
        if !is_pilot(plan) {
            return Err(PyValueError::new_err(format!(
                "set_reference: cluster {label:?} follows a mission; give it `mission: Pilot` \
                 in the scene to drive its reference from Python"
            )));
        }
        let variables = variable_names(plan);
        if rates.len() != variables.len() || !rates.iter().all(|r| r.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "set_reference: cluster {label:?} takes {} finite rates, of {}; got {:?}",
                variables.len(),
                variables.join(", "),
                rates
            )));
        }
        set_pilot_rates(&mut self.sim, entity, &rates);
        Ok(())
    }

    /// The run so far as a dict with the JSON report's keys (`clusterspace run --report`;
    /// README.md), without expectations.
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let report = self.sim.report(&self.scene.file.name);
        let text = serde_json::to_string(&report)
            .map_err(|e| PyRuntimeError::new_err(format!("the report does not write: {e}")))?;
        py.import("json")?.call_method1("loads", (text,))
    }
}

impl Sim {
    /// A `RuntimeError` once the run has halted at a number that is not finite.
    fn halted(&self) -> PyResult<()> {
        match self.sim.halt() {
            Some(value) => Err(PyRuntimeError::new_err(format!(
                "the run halted at a number that is not finite: {value}"
            ))),
            None => Ok(()),
        }
    }
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_class::<VecSim>()?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    Ok(())
}
