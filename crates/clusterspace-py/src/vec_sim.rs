//! `VecSim`: a batch of independent worlds stepped in parallel, each world living on one
//! worker thread (a world is not `Send`: it is built where it runs), with numpy arrays in
//! and out and no Python while the worlds step.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use bevy::prelude::Entity;
use clusterspace::control::Cluster;
use clusterspace::metrics::RunMetrics;
use clusterspace::runner::HeadlessSim;
use clusterspace::scene::Scene;
use numpy::ndarray::{Array1, Array3};
use numpy::{IntoPyArray, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::SceneError;
use crate::world::{
    RobotStates, is_pilot, measured_variables, name_of, scene_of, set_pilot_rates, true_variables,
    variable_names,
};

/// One cluster of a world, as the batch lays its arrays out.
#[derive(Debug, Clone)]
struct ClusterLayout {
    name: String,
    variables: Vec<String>,
    pilot: bool,
}

/// One world's robots and clusters.
#[derive(Debug, Clone)]
struct WorldLayout {
    scene: String,
    seed: u64,
    robots: Vec<String>,
    clusters: Vec<ClusterLayout>,
}

/// One world's state after a step.
struct WorldState {
    time_s: f64,
    halted: bool,
    collisions: u32,
    robots: RobotStates,
    clusters: Vec<ClusterState>,
}

/// One cluster's variables after a step.
struct ClusterState {
    /// From the true poses.
    truth: Option<Vec<f64>>,
    /// From the sensed poses.
    measured: Option<Vec<f64>>,
}

/// A world on its worker thread.
struct WorkerWorld {
    index: usize,
    sim: HeadlessSim,
    robots: Vec<Entity>,
    clusters: Vec<Entity>,
    /// Each cluster's number of variables if it is a pilot cluster (`None`: a mission's).
    pilot_variables: Vec<Option<usize>>,
}

impl WorkerWorld {
    fn new(index: usize, scene: &Scene) -> (Self, WorldLayout) {
        let sim = HeadlessSim::from_scene(scene);
        let entities = sim
            .scene_entities()
            .cloned()
            .expect("a world made from a scene has its entities");
        let world = sim.world();
        let clusters: Vec<ClusterLayout> = entities
            .clusters
            .iter()
            .filter_map(|e| {
                world.get::<Cluster>(*e).map(|c| ClusterLayout {
                    name: name_of(world, *e),
                    variables: variable_names(c),
                    pilot: is_pilot(c),
                })
            })
            .collect();
        let layout = WorldLayout {
            scene: scene.file.name.clone(),
            seed: scene.file.seed,
            robots: RobotStates::of(world, &entities.robots).names,
            clusters,
        };
        let pilot_variables = layout
            .clusters
            .iter()
            .map(|c| c.pilot.then_some(c.variables.len()))
            .collect();
        (
            Self {
                index,
                sim,
                robots: entities.robots,
                clusters: entities.clusters,
                pilot_variables,
            },
            layout,
        )
    }

    fn state(&self) -> WorldState {
        let world = self.sim.world();
        WorldState {
            time_s: self.sim.time_s(),
            halted: self.sim.halted(),
            collisions: world.resource::<RunMetrics>().collisions,
            robots: RobotStates::of(world, &self.robots),
            clusters: self
                .clusters
                .iter()
                .map(|e| {
                    let truth = world
                        .get::<Cluster>(*e)
                        .and_then(|c| true_variables(world, c))
                        .map(|v| v.0.to_vec());
                    let measured = measured_variables(world, *e).map(|v| v.0.to_vec());
                    ClusterState { truth, measured }
                })
                .collect(),
        }
    }
}

/// What the batch asks of a worker.
enum Job {
    /// Set the pilot clusters' rates (when given), step every world `ticks` ticks, and
    /// answer with the states.
    Step {
        ticks: u64,
        rates: Option<Arc<Rates>>,
    },
    /// Build each world again from its scene, with the seeds given by world index.
    Reset { scenes: Arc<Vec<Scene>> },
    /// Answer with each world's report, as JSON text.
    Reports,
}

/// The rates of every world's clusters: a (worlds, clusters, variables) array, flat.
struct Rates {
    values: Vec<f64>,
    clusters: usize,
    variables: usize,
}

/// What a worker answers for one of its worlds.
enum WorldAnswer {
    State(WorldState),
    Layout(WorldLayout),
    /// The report, as JSON text.
    Report(String),
}

/// A worker's answer to a job: each of its worlds' answers, with the world's index.
type Answer = Vec<(usize, WorldAnswer)>;

/// A worker thread and its line to the batch.
struct Worker {
    jobs: Sender<Job>,
    answers: Receiver<Answer>,
    thread: Option<JoinHandle<()>>,
}

/// The worker's loop: builds its worlds, then does what it is asked until the batch goes.
fn work(
    indices: Vec<usize>,
    scenes: Arc<Vec<Scene>>,
    jobs: Receiver<Job>,
    answers: Sender<Answer>,
) {
    let build = |scenes: &[Scene]| -> (Vec<WorkerWorld>, Answer) {
        indices
            .iter()
            .map(|&k| {
                let (world, layout) = WorkerWorld::new(k, &scenes[k]);
                (world, (k, WorldAnswer::Layout(layout)))
            })
            .unzip()
    };
    let (mut worlds, layouts) = build(&scenes);
    if answers.send(layouts).is_err() {
        return;
    }
    for job in jobs {
        let answer = match job {
            Job::Step { ticks, rates } => {
                for world in &mut worlds {
                    if let Some(rates) = &rates {
                        let row = world.index * rates.clusters * rates.variables;
                        for c in 0..world.clusters.len() {
                            if let Some(dimension) = world.pilot_variables[c] {
                                let at = row + c * rates.variables;
                                set_pilot_rates(
                                    &mut world.sim,
                                    world.clusters[c],
                                    &rates.values[at..at + dimension],
                                );
                            }
                        }
                    }
                    world.sim.step(ticks);
                }
                worlds
                    .iter()
                    .map(|w| (w.index, WorldAnswer::State(w.state())))
                    .collect()
            }
            Job::Reset { scenes } => {
                let (rebuilt, layouts) = build(&scenes);
                worlds = rebuilt;
                layouts
            }
            Job::Reports => worlds
                .iter()
                .map(|w| {
                    let name = &scenes[w.index].file.name;
                    let text = serde_json::to_string(&w.sim.report(name))
                        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
                    (w.index, WorldAnswer::Report(text))
                })
                .collect(),
        };
        if answers.send(answer).is_err() {
            return;
        }
    }
}

/// A batch of independent worlds, stepped in parallel in Rust.
#[pyclass(unsendable)]
pub struct VecSim {
    /// Each world's scene, seed set.
    scenes: Vec<Scene>,
    /// Each world's robots and clusters.
    layouts: Vec<WorldLayout>,
    workers: Vec<Worker>,
    /// The most robots, clusters and variables of a cluster over the worlds: the arrays'
    /// shape.
    shape: (usize, usize, usize),
}

#[pymethods]
impl VecSim {
    /// A batch of worlds: `n` copies of one scene (a path or a scene's text), or one
    /// world per scene of a list (cycled to `n` worlds when `n` is given). World k's
    /// sensors are seeded `seed + k` (the scene's own seed without `seed`). The worlds
    /// are spread over `threads` worker threads (default: one per core, at most one per
    /// world), each world on one thread for its life.
    #[new]
    #[pyo3(signature = (scenes, n = None, seed = None, threads = None))]
    fn new(
        py: Python<'_>,
        scenes: &Bound<'_, PyAny>,
        n: Option<usize>,
        seed: Option<u64>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let sources: Vec<String> = match scenes.extract::<String>() {
            Ok(one) => vec![one],
            Err(_) => scenes.extract().map_err(|_| {
                PyValueError::new_err("VecSim: give a scene (a path or its text) or a list of them")
            })?,
        };
        if sources.is_empty() {
            return Err(PyValueError::new_err("VecSim: the list of scenes is empty"));
        }
        let count = n.unwrap_or(sources.len());
        if count == 0 {
            return Err(PyValueError::new_err(
                "VecSim: n = 0; give at least one world",
            ));
        }
        let mut parsed = Vec::with_capacity(sources.len());
        for (k, source) in sources.iter().enumerate() {
            let scene = scene_of(source).map_err(|errors| {
                let which = if sources.len() > 1 {
                    format!("scenes[{k}]:\n")
                } else {
                    String::new()
                };
                SceneError::new_err(format!("{which}{errors}"))
            })?;
            parsed.push(scene);
        }
        let scenes: Vec<Scene> = (0..count)
            .map(|k| {
                let mut scene = parsed[k % parsed.len()].clone();
                scene.file.seed = seed.unwrap_or(scene.file.seed).wrapping_add(k as u64);
                scene
            })
            .collect();
        let threads = threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .clamp(1, count);
        let shared = Arc::new(scenes.clone());
        let workers = py.detach(|| {
            (0..threads)
                .map(|t| {
                    let (jobs, their_jobs) = channel();
                    let (their_answers, answers) = channel();
                    let indices = (t..count).step_by(threads).collect();
                    let scenes = Arc::clone(&shared);
                    let thread = std::thread::Builder::new()
                        .name(format!("clusterspace-world-{t}"))
                        .spawn(move || work(indices, scenes, their_jobs, their_answers))
                        .expect("a worker thread starts");
                    Worker {
                        jobs,
                        answers,
                        thread: Some(thread),
                    }
                })
                .collect::<Vec<_>>()
        });
        let mut batch = Self {
            scenes,
            layouts: Vec::new(),
            workers,
            shape: (0, 0, 0),
        };
        batch.layouts = batch.collect_layouts(py)?;
        batch.shape = shape_of(&batch.layouts);
        Ok(batch)
    }

    /// The number of worlds.
    fn __len__(&self) -> usize {
        self.scenes.len()
    }

    /// Each world's layout: a dict of `scene` (its name), `seed`, `robots` (names, the
    /// rows of `robot_poses`) and `clusters` (each a dict of `name`, `variables` and
    /// `pilot`: whether `step`'s rates drive it).
    fn layout<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for world in &self.layouts {
            let dict = PyDict::new(py);
            dict.set_item("scene", &world.scene)?;
            dict.set_item("seed", world.seed)?;
            dict.set_item("robots", &world.robots)?;
            let clusters = PyList::empty(py);
            for cluster in &world.clusters {
                let c = PyDict::new(py);
                c.set_item("name", &cluster.name)?;
                c.set_item("variables", &cluster.variables)?;
                c.set_item("pilot", cluster.pilot)?;
                clusters.append(c)?;
            }
            dict.set_item("clusters", clusters)?;
            list.append(dict)?;
        }
        Ok(list)
    }

    /// Advances every world by `n` physics ticks, in parallel, and returns the states.
    /// `rates`, a (worlds, clusters, variables) array laid out as `cluster_true`, sets each
    /// pilot cluster's reference rates first (m/s, rad/s, in its `variables` order; held
    /// until set again); the entries of mission clusters and the padding are not read. A
    /// world that halts at a number that is not finite steps no further (`halted`).
    ///
    /// The states, a dict of numpy arrays (NaN where a world has fewer robots, clusters or
    /// variables than the widest): `time_s` (worlds), `halted` (worlds), `collisions`
    /// (worlds, contact starts so far), `robot_poses` and `robot_velocities` (worlds,
    /// robots, 3: x, y in m and heading in rad; vx, vy in m/s and yaw rate in rad/s),
    /// `cluster_true` and `cluster_measured` (worlds, clusters, variables; measured NaN
    /// while a cluster's sensors have nothing to give).
    #[pyo3(signature = (n = 1, rates = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        n: u64,
        rates: Option<PyReadonlyArray3<'py, f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rates = rates.map(|r| self.checked_rates(&r)).transpose()?;
        let states = self.ask_states(py, n, rates)?;
        self.states_dict(py, states)
    }

    /// The states now, as `step` returns them, without stepping.
    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let states = self.ask_states(py, 0, None)?;
        self.states_dict(py, states)
    }

    /// Builds every world again from its scene, at t = 0: with `seed`, world k's sensors
    /// are seeded `seed + k`; without, each keeps its seed. Returns the states.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
        if let Some(seed) = seed {
            for (k, scene) in self.scenes.iter_mut().enumerate() {
                scene.file.seed = seed.wrapping_add(k as u64);
            }
        }
        let scenes = Arc::new(self.scenes.clone());
        self.send_all(|| Job::Reset {
            scenes: Arc::clone(&scenes),
        })?;
        self.layouts = self.collect_layouts(py)?;
        self.shape = shape_of(&self.layouts);
        self.observe(py)
    }

    /// Each world's report so far, as dicts with the JSON report's keys.
    fn reports<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        self.send_all(|| Job::Reports)?;
        let texts = self.gather(py, |answer| match answer {
            WorldAnswer::Report(text) => Some(text),
            _ => None,
        })?;
        let json = py.import("json")?;
        let list = PyList::empty(py);
        for text in texts {
            list.append(json.call_method1("loads", (text,))?)?;
        }
        Ok(list)
    }
}

impl VecSim {
    /// Sends every worker the job `job` makes.
    fn send_all(&self, job: impl Fn() -> Job) -> PyResult<()> {
        for worker in &self.workers {
            worker.jobs.send(job()).map_err(|_| gone())?;
        }
        Ok(())
    }

    /// Every world's answer to the job just sent, by world index, as `take` takes it, the
    /// GIL released while the workers work: an error if a worker is gone or a world's
    /// answer is not of the kind asked.
    fn gather<T>(
        &mut self,
        py: Python<'_>,
        take: impl Fn(WorldAnswer) -> Option<T>,
    ) -> PyResult<Vec<T>> {
        let workers = &mut self.workers;
        let answers = py
            .detach(move || {
                workers
                    .iter_mut()
                    .map(|w| w.answers.recv().map_err(|_| ()))
                    .collect::<Result<Vec<_>, ()>>()
            })
            .map_err(|()| gone())?;
        let mut by_world: Vec<Option<T>> = (0..self.scenes.len()).map(|_| None).collect();
        for (k, answer) in answers.into_iter().flatten() {
            by_world[k] = take(answer);
        }
        by_world
            .into_iter()
            .collect::<Option<Vec<_>>>()
            .ok_or_else(gone)
    }

    /// The layouts the workers answer with after building their worlds, by world index.
    fn collect_layouts(&mut self, py: Python<'_>) -> PyResult<Vec<WorldLayout>> {
        self.gather(py, |answer| match answer {
            WorldAnswer::Layout(layout) => Some(layout),
            _ => None,
        })
    }

    /// Steps every world `ticks` ticks (none: the states now) and gathers the states.
    fn ask_states(
        &mut self,
        py: Python<'_>,
        ticks: u64,
        rates: Option<Arc<Rates>>,
    ) -> PyResult<Vec<WorldState>> {
        self.send_all(|| Job::Step {
            ticks,
            rates: rates.clone(),
        })?;
        self.gather(py, |answer| match answer {
            WorldAnswer::State(state) => Some(state),
            _ => None,
        })
    }

    /// `rates` checked against the batch's shape and its pilot clusters' entries finite.
    fn checked_rates(&self, rates: &PyReadonlyArray3<'_, f64>) -> PyResult<Arc<Rates>> {
        let (worlds, clusters, variables) = (self.scenes.len(), self.shape.1, self.shape.2);
        if rates.shape() != [worlds, clusters, variables] {
            return Err(PyValueError::new_err(format!(
                "VecSim.step: rates of shape {:?}; give (worlds, clusters, variables) = \
                 ({worlds}, {clusters}, {variables}), as cluster_true is",
                rates.shape()
            )));
        }
        let values: Vec<f64> = rates.as_array().iter().copied().collect();
        for (w, layout) in self.layouts.iter().enumerate() {
            for (c, cluster) in layout.clusters.iter().enumerate() {
                let at = (w * clusters + c) * variables;
                let row = &values[at..at + cluster.variables.len()];
                if cluster.pilot && !row.iter().all(|r| r.is_finite()) {
                    return Err(PyValueError::new_err(format!(
                        "VecSim.step: rates[{w}, {c}] (world {w}'s cluster {:?}, {}) are not \
                         all finite: {row:?}",
                        cluster.name,
                        cluster.variables.join(", ")
                    )));
                }
            }
        }
        Ok(Arc::new(Rates {
            values,
            clusters,
            variables,
        }))
    }

    /// The states as numpy arrays, padded with NaN to the widest world.
    fn states_dict<'py>(
        &self,
        py: Python<'py>,
        states: Vec<WorldState>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let worlds = states.len();
        let (robots, clusters, variables) = self.shape;
        let mut poses = Array3::from_elem((worlds, robots, 3), f64::NAN);
        let mut velocities = Array3::from_elem((worlds, robots, 3), f64::NAN);
        let mut truth = Array3::from_elem((worlds, clusters, variables), f64::NAN);
        let mut measured = Array3::from_elem((worlds, clusters, variables), f64::NAN);
        let mut time_s = Array1::zeros(worlds);
        let mut halted = Array1::from_elem(worlds, false);
        let mut collisions = Array1::<u32>::zeros(worlds);
        for (w, state) in states.iter().enumerate() {
            time_s[w] = state.time_s;
            halted[w] = state.halted;
            collisions[w] = state.collisions;
            for (r, (pose, velocity)) in state
                .robots
                .poses
                .chunks(3)
                .zip(state.robots.velocities.chunks(3))
                .enumerate()
            {
                for k in 0..3 {
                    poses[[w, r, k]] = pose[k];
                    velocities[[w, r, k]] = velocity[k];
                }
            }
            for (c, cluster) in state.clusters.iter().enumerate() {
                for (v, value) in cluster.truth.iter().flatten().enumerate() {
                    truth[[w, c, v]] = *value;
                }
                for (v, value) in cluster.measured.iter().flatten().enumerate() {
                    measured[[w, c, v]] = *value;
                }
            }
        }
        let dict = PyDict::new(py);
        dict.set_item("time_s", time_s.into_pyarray(py))?;
        dict.set_item("halted", halted.into_pyarray(py))?;
        dict.set_item("collisions", collisions.into_pyarray(py))?;
        dict.set_item("robot_poses", poses.into_pyarray(py))?;
        dict.set_item("robot_velocities", velocities.into_pyarray(py))?;
        dict.set_item("cluster_true", truth.into_pyarray(py))?;
        dict.set_item("cluster_measured", measured.into_pyarray(py))?;
        Ok(dict)
    }
}

impl Drop for VecSim {
    /// Closes every worker's line and waits for its thread.
    fn drop(&mut self) {
        for worker in &mut self.workers {
            let (closed, _) = channel();
            drop(std::mem::replace(&mut worker.jobs, closed));
            if let Some(thread) = worker.thread.take() {
                let _ = thread.join();
            }
        }
    }
}

/// The widest world's robots, clusters and variables.
fn shape_of(layouts: &[WorldLayout]) -> (usize, usize, usize) {
    let widest = |f: &dyn Fn(&WorldLayout) -> usize| layouts.iter().map(f).max().unwrap_or(0);
    (
        widest(&|l| l.robots.len()),
        widest(&|l| l.clusters.len()),
        widest(&|l| {
            l.clusters
                .iter()
                .map(|c| c.variables.len())
                .max()
                .unwrap_or(0)
        }),
    )
}

/// The error when a worker thread is gone: a world panicked.
fn gone() -> PyErr {
    PyRuntimeError::new_err(
        "VecSim: a world's thread has stopped (a panic; its message is on stderr); \
         make a new VecSim",
    )
}
