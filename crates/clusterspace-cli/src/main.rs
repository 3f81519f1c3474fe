//! `clusterspace`: play cluster-space scenes headless and report what happened.
//!
//! ```text
//! clusterspace run [SCENE] [--seed N] [--duration S] [--report FILE.json] [--csv DIR]
//!                  [--plots DIR] [--record FILE.mcap [--record-rate HZ] [--keyframe-period S]]
//!                  [--live [ADDR] [--live-speed FACTOR]] [--check]
//! clusterspace check SCENE
//! clusterspace generate field [--seed N] [--posts N] [--boxes N] [--width W] [--height H]
//!                             [--min-gap M] [--keep-out R] [--formation pair|triangle|five]
//!                             [--mission goal|velocity] [--unmapped]
//!                             [--sensing overhead|ground-truth|vision|sonar] [--out FILE.ron]
//! clusterspace sweep SWEEP.ron [--out DIR] [--shard I/N] [--shards N] [--threads N]
//! clusterspace sweep merge DIR
//! clusterspace compare [SCENE...] [--methods M,...] [--escape RON] [--seeds N]
//!                      [--duration S] [--out DIR] [--threads N]
//! clusterspace view [SCENE] [--edit] [--live [ADDR]] [--screenshot FILE.png --frames N]
//!                   (feature `render`)
//! clusterspace view --replay FILE.mcap [--at S] [--live [ADDR]] [--screenshot FILE.png --frames N]
//! ```
//! With no scene, `run` and `view` play the embedded default: the paper's omniwheel run
//! with the angular avoidance term. With no command at all, `view` when this build has a
//! window and a display is available, `run` otherwise (saying why). Exit status: 0 on
//! success, 1 when `--check` finds a failed expectation, 2 for a bad scene or an
//! unwritable output, 3 when the run halted at a number that was not finite (its report,
//! CSV and plots cover the ticks before), 4 when a window is asked for but cannot be had.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use clusterspace::metrics::RunSeries;
use clusterspace::runner::{HeadlessSim, RunOutcome, play_scene, summary_table};
use clusterspace::scene::{
    DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN, MAX_DURATION_S, Scene, load_scene, parse_scene,
};
use clusterspace_cli::output::{write_csv, write_json_report, write_plots};
use clusterspace_cli::record::{
    DEFAULT_LIVE_ADDRESS, RealTimePace, Recording, exposed_address_warning, install_real_time_pace,
    install_recording,
};

#[derive(Parser)]
#[command(
    version,
    about = "Two-robot cluster space control with collision avoidance, simulated"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Play a scene headless and print a summary.
    Run(RunArgs),
    /// Check a scene file without running it.
    Check {
        /// The scene file.
        scene: PathBuf,
    },
    /// Open a scene in a window (needs a build with `--features render` and a display).
    View(ViewArgs),
    /// Write a new scene.
    #[command(subcommand)]
    Generate(Generate),
    /// Run a scene over a grid or random samples of its fields, in parallel (docs/sweeps.md).
    Sweep(SweepArgs),
    /// Run a scene under each avoidance method, the paper's cluster law and the robot-level
    /// baselines, and tabulate and plot what each did (docs/baselines.md).
    Compare(CompareArgs),
}

#[derive(clap::Args)]
struct CompareArgs {
    /// The scene files, one table over them all (default: the embedded paper IV.B
    /// rotational scene).
    scenes: Vec<PathBuf>,
    /// The methods, comma-separated: cluster, cluster-normalised, cluster-moment, escape,
    /// planner, robot-fields, orca, barrier (default: all but escape, and planner only
    /// when every scene has a Goal mission).
    #[arg(long, value_name = "M,...")]
    methods: Option<String>,
    /// The escape method's escape, as a scene writes it (default: each scene's own, else
    /// `(field: Vortex(gain: 1.0))`).
    #[arg(long, value_name = "RON")]
    escape: Option<String>,
    /// Runs per method, seeds `scene seed + k`.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Simulated time of every run, s, replacing the scene's.
    #[arg(long)]
    duration: Option<f64>,
    /// The folder for the table and plots (default: `compare_<scene name>` here).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Threads to run on (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

/// A thread pool of `threads` threads (at least one), or of every core.
fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(threads) = threads {
        pool = pool.num_threads(threads.max(1));
    }
    pool.build()
        .map_err(|e| format!("cannot start the threads: {e}"))
}

/// `compare SCENE`: every method's runs, the table printed and written with the plots.
fn compare(args: CompareArgs) -> ExitCode {
    use clusterspace_cli::compare::{
        Comparison, Method, summarise, summary_table, write_comparison_plots, write_runs_csv,
    };
    let fail = |message: String| {
        eprintln!("error: compare: {message}");
        ExitCode::from(2)
    };
    let paths: Vec<Option<&PathBuf>> = if args.scenes.is_empty() {
        vec![None]
    } else {
        args.scenes.iter().map(Some).collect()
    };
    let mut scenes = Vec::with_capacity(paths.len());
    for path in paths {
        match load(path) {
            Ok(scene) => scenes.push(scene),
            Err(code) => return code,
        }
    }
    if let Some(duration) = args.duration {
        if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION_S) {
            return fail(format!(
                "--duration {duration}: give a simulated time in (0, {MAX_DURATION_S:e}] s"
            ));
        }
        for scene in &mut scenes {
            scene.file.duration_s = duration;
        }
    }
    let escape = match args.escape.as_deref().map(parse_escape) {
        Some(Ok(escape)) => Some(escape),
        Some(Err(e)) => return fail(e),
        None => None,
    };
    if args.seeds == 0 {
        return fail("--seeds 0: give at least one run per method".into());
    }
    let methods = match args.methods.as_deref().map(Method::parse_list) {
        Some(Ok(methods)) => methods,
        Some(Err(e)) => return fail(e),
        None => Method::defaults(&scenes),
    };
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from(format!("compare_{}", scenes[0].file.name)));
    let pool = match thread_pool(args.threads) {
        Ok(pool) => pool,
        Err(e) => return fail(e),
    };
    let comparison = Comparison {
        scenes,
        methods: methods.clone(),
        seeds: args.seeds,
        escape,
    };
    let named = match comparison.scenes.as_slice() {
        [one] => one.origin.clone(),
        many => format!("{} scenes", many.len()),
    };
    println!(
        "clusterspace compare: {named} under {} methods x {} seeds on {} threads, into {}",
        methods.len(),
        args.seeds,
        pool.current_num_threads(),
        out.display()
    );
    let runs = match pool.install(|| comparison.run()) {
        Ok(runs) => runs,
        Err(e) => return fail(e),
    };
    let table = summary_table(&summarise(&methods, &runs));
    print!("{table}");
    if let Err(e) = std::fs::create_dir_all(&out) {
        return fail(format!("cannot create {}: {e}", out.display()));
    }
    let written = std::fs::write(out.join("compare.md"), &table)
        .map_err(|e| format!("cannot write {}: {e}", out.join("compare.md").display()))
        .and_then(|()| write_runs_csv(&out.join("runs.csv"), &runs))
        .and_then(|()| write_comparison_plots(&out, &runs).map_err(|e| e.to_string()));
    match written {
        Ok(plots) => {
            println!(
                "  table {}, runs {}",
                out.join("compare.md").display(),
                out.join("runs.csv").display()
            );
            for plot in plots {
                println!("  plot {}", plot.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

/// `--escape RON`: an escape as a scene's `escape` writes it, checked.
fn parse_escape(text: &str) -> Result<clusterspace::math::EscapeParams, String> {
    let escape: clusterspace::math::EscapeParams = clusterspace::scene::ron_options()
        .from_str(text)
        .map_err(|e| {
            format!(
                "--escape {text:?}: {e}; write it as a scene's escape, for example \
                 \"(field: Vortex(gain: 1.0), motion: Translate)\""
            )
        })?;
    escape
        .validate()
        .map_err(|e| format!("--escape {text:?}: {e}"))?;
    Ok(escape)
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// The sweep file.
    file: Option<PathBuf>,
    /// The folder for the table, the plots and each run's result (default:
    /// `sweep_<file name>` here).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Run only shard I of N (0-based): the runs k with k mod N = I. Without it, an array
    /// job's environment gives it (SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// The number of shards of a Kubernetes Indexed Job (its completions).
    #[arg(long, value_name = "N")]
    shards: Option<u64>,
    /// Threads to run on (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Join the shards' tables in a sweep's folder into sweep.csv, as one machine writes it.
    Merge {
        /// The sweep's folder.
        dir: PathBuf,
    },
}

/// `sweep FILE` and `sweep merge DIR`.
fn sweep(args: SweepArgs) -> ExitCode {
    let fail = |message: String| {
        eprintln!("error: {message}");
        ExitCode::from(2)
    };
    if let Some(SweepAction::Merge { dir }) = args.action {
        return match clusterspace_cli::sweep::merge_shards(&dir) {
            Ok((table, rows)) => {
                println!("merged {} runs into {}", rows.len(), table.display());
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        };
    }
    let Some(file) = args.file else {
        return fail(
            "give a sweep file (clusterspace sweep SWEEP.ron) or `sweep merge DIR`".into(),
        );
    };
    let sweep = match clusterspace_cli::sweep::load_sweep(&file) {
        Ok(sweep) => sweep,
        Err(e) => return fail(e),
    };
    let shard = match args
        .shard
        .as_deref()
        .map(clusterspace_cli::sweep::Shard::parse)
    {
        Some(Ok(shard)) => shard,
        Some(Err(e)) => return fail(e),
        None => {
            match clusterspace_cli::sweep::Shard::from_env(args.shards, |v| std::env::var(v).ok()) {
                Ok(shard) => shard.unwrap_or(clusterspace_cli::sweep::Shard::WHOLE),
                Err(e) => return fail(e),
            }
        }
    };
    let out = args.out.unwrap_or_else(|| {
        let stem = file
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from(format!("sweep_{stem}"))
    });
    let pool = match thread_pool(args.threads) {
        Ok(pool) => pool,
        Err(e) => return fail(e),
    };
    println!(
        "clusterspace sweep: {} ({} points x {} seeds = {} runs), shard {}/{}, {} threads, into {}",
        sweep.origin,
        sweep.points.len(),
        sweep.file.seeds_per_point,
        sweep.run_count(),
        shard.index,
        shard.count,
        pool.current_num_threads(),
        out.display()
    );
    let terminal = std::io::stderr().is_terminal();
    match pool.install(|| clusterspace_cli::sweep::run_sweep(&sweep, shard, &out, terminal)) {
        Ok(outcome) => {
            println!(
                "  {} runs ({} ran now, {} already done): {}",
                outcome.rows.len(),
                outcome.ran,
                outcome.skipped,
                outcome.table.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

#[derive(Subcommand)]
enum Generate {
    /// A random field of posts and boxes that an omnibot formation crosses.
    Field(FieldArgs),
}

#[derive(clap::Args)]
struct FieldArgs {
    /// Seed of the layout.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Posts to place.
    #[arg(long, default_value_t = 12)]
    posts: usize,
    /// Boxes to place.
    #[arg(long, default_value_t = 4)]
    boxes: usize,
    /// Room width (x), m.
    #[arg(long, default_value_t = 10.0)]
    width: f64,
    /// Room height (y), m.
    #[arg(long, default_value_t = 6.0)]
    height: f64,
    /// Smallest free distance between two obstacles' bounding circles, m.
    #[arg(long, default_value_t = 0.9)]
    min_gap: f64,
    /// Radius of the zones round the cluster's start and goal kept clear, m.
    #[arg(long, default_value_t = 1.5)]
    keep_out: f64,
    /// The cluster: pair, triangle or five (a five-robot chevron).
    #[arg(long, default_value = "pair", value_parser = parse_formation)]
    formation: clusterspace_cli::generate::FieldFormation,
    /// The mission: goal (a planned path to the far side) or velocity (east at the
    /// cruise speed, the avoidance law alone).
    #[arg(long, default_value = "goal", value_parser = parse_field_mission)]
    mission: clusterspace_cli::generate::FieldMission,
    /// Leave the obstacles off the planner's map: the cluster finds them by sensing.
    #[arg(long)]
    unmapped: bool,
    /// How the cluster sees the obstacles: overhead (every true outline), ground-truth or
    /// vision (within 3 m and in sight), or sonar (the pair as AmigoBots with their rings).
    #[arg(long, default_value = "overhead", value_parser = parse_field_sensing)]
    sensing: clusterspace_cli::generate::FieldSensing,
    /// Where to write the scene (default: standard output).
    #[arg(long, value_name = "FILE.ron")]
    out: Option<PathBuf>,
}

#[derive(clap::Args, Default)]
struct ViewArgs {
    /// The scene file (default: the embedded paper IV.B rotational scene).
    scene: Option<PathBuf>,
    /// Render `--frames` frames, save a screenshot to this PNG, and exit.
    #[arg(long, value_name = "FILE.png")]
    screenshot: Option<PathBuf>,
    /// Frames to render before the screenshot.
    #[arg(long, default_value_t = 300)]
    frames: u32,
    /// Open in editing mode (the run paused at its start; `M` toggles it).
    #[arg(long, conflicts_with = "replay")]
    edit: bool,
    /// Replay a run record (`run --record`) with a time slider, and branch from it.
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "scene")]
    replay: Option<PathBuf>,
    /// Open the replay paused at this simulated time, s.
    #[arg(long, value_name = "S", requires = "replay")]
    at: Option<f64>,
    /// Serve what the window shows live to Foxglove or Lichtblick over Foxglove's
    /// WebSocket protocol (read-only; the record's topics at 30 samples a simulated
    /// second); port 0 picks a free port.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_LIVE_ADDRESS)]
    live: Option<String>,
}

/// `--formation NAME`.
fn parse_formation(name: &str) -> Result<clusterspace_cli::generate::FieldFormation, String> {
    use clusterspace_cli::generate::FieldFormation;
    FieldFormation::ALL
        .into_iter()
        .find(|f| f.name() == name)
        .ok_or_else(|| {
            format!(
                "use one of {}",
                FieldFormation::ALL.map(|f| f.name()).join(", ")
            )
        })
}

/// `--mission NAME`.
fn parse_field_mission(name: &str) -> Result<clusterspace_cli::generate::FieldMission, String> {
    use clusterspace_cli::generate::FieldMission;
    match name {
        "goal" => Ok(FieldMission::Goal),
        "velocity" => Ok(FieldMission::Velocity),
        _ => Err("use goal or velocity".into()),
    }
}

/// `--sensing NAME`.
fn parse_field_sensing(name: &str) -> Result<clusterspace_cli::generate::FieldSensing, String> {
    use clusterspace_cli::generate::FieldSensing;
    FieldSensing::ALL
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| {
            format!(
                "use one of {}",
                FieldSensing::ALL.map(|s| s.name()).join(", ")
            )
        })
}

/// `generate field`: writes a checked scene with a random obstacle field.
fn generate_field(args: FieldArgs) -> ExitCode {
    let defaults = clusterspace_cli::generate::FieldParams::default();
    let params = clusterspace_cli::generate::FieldParams {
        seed: args.seed,
        size_m: (args.width, args.height),
        posts: args.posts,
        boxes: args.boxes,
        min_gap_m: args.min_gap,
        keep_out_m: args.keep_out,
        formation: args.formation,
        mission: args.mission,
        unmapped: args.unmapped,
        sensing: args.sensing,
        ..defaults
    };
    let file = match clusterspace_cli::generate::obstacle_field(&params) {
        Ok(file) => file,
        Err(message) => {
            eprintln!("error: generate field: {message}");
            return ExitCode::from(2);
        }
    };
    let text = clusterspace::scene::scene_to_ron(&file);
    if let Err(errors) = parse_scene(&text, "<generated>") {
        eprintln!("error: the generated scene does not check (a bug):\n{errors}");
        return ExitCode::from(2);
    }
    match args.out {
        Some(path) => match std::fs::write(&path, &text) {
            Ok(()) => {
                println!("wrote {}", path.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: cannot write {}: {e}", path.display());
                ExitCode::from(2)
            }
        },
        None => {
            print!("{text}");
            ExitCode::SUCCESS
        }
    }
}

/// Whether a display server is reachable for a window.
fn display_available() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

#[cfg(feature = "render")]
fn view(args: ViewArgs) -> ExitCode {
    if !display_available() {
        eprintln!(
            "clusterspace view: no display (neither DISPLAY nor WAYLAND_DISPLAY is set); \
             use `clusterspace run` for a headless run, or xvfb-run for a virtual display"
        );
        return ExitCode::from(4);
    }
    let live = match args
        .live
        .as_deref()
        .map(|address| {
            let address = live_address(address)?;
            Recording::live(address, clusterspace_cli::record::DEFAULT_RECORD_RATE_HZ)
                .map_err(|e| format!("--live: {e}"))
        })
        .transpose()
    {
        Ok(live) => live,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(live) = &live {
        announce_live(live, &mut Stdout::default());
    }
    let options = clusterspace_cli::render::ViewOptions {
        scene_path: args.scene.clone(),
        screenshot: args.screenshot,
        frames: args.frames,
        edit: args.edit,
    };
    let exit = match &args.replay {
        Some(path) => {
            let run = match clusterspace_cli::replay::RecordedRun::read(path) {
                Ok(run) => run,
                Err(e) => {
                    eprintln!("error: --replay: {e}");
                    return ExitCode::from(2);
                }
            };
            if let Some(cut) = &run.cut_short {
                eprintln!("warning: --replay: {}: {cut}", run.origin);
            }
            if let Some(at) = args.at
                && !(at.is_finite() && (0.0..=run.duration_s()).contains(&at))
            {
                eprintln!(
                    "error: --at {at}: the record {} runs from 0 to {:.3} s; give a time in it",
                    run.origin,
                    run.duration_s()
                );
                return ExitCode::from(2);
            }
            match clusterspace_cli::render::run_replay_viewer(run, options, args.at, live) {
                Ok(exit) => exit,
                Err(errors) => {
                    eprintln!("error: --replay: the recorded scene does not check:\n{errors}");
                    return ExitCode::from(2);
                }
            }
        }
        None => {
            let scene = match load(args.scene.as_ref()) {
                Ok(scene) => scene,
                Err(code) => return code,
            };
            clusterspace_cli::render::run_viewer(scene, options, live)
        }
    };
    match exit {
        bevy::app::AppExit::Success => ExitCode::SUCCESS,
        bevy::app::AppExit::Error(code) => ExitCode::from(code.get()),
    }
}

#[cfg(not(feature = "render"))]
fn view(_: ViewArgs) -> ExitCode {
    eprintln!(
        "clusterspace view: this build has no window; rebuild with \
         `cargo run --release --features render -- view`, or use `clusterspace run` headless"
    );
    ExitCode::from(4)
}

/// No command: the window when there can be one, else a headless run of the default.
fn default_command() -> ExitCode {
    if cfg!(feature = "render") && display_available() {
        return view(ViewArgs::default());
    }
    if cfg!(feature = "render") {
        println!(
            "clusterspace: no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so no \
             window; running the default scene headless (`clusterspace run --help` for more)"
        );
    } else if display_available() {
        println!(
            "clusterspace: this build has no window; `cargo run --release --features render` \
             opens the viewer. Running the default scene headless"
        );
    }
    run(RunArgs::default())
}

#[derive(clap::Args, Default)]
struct RunArgs {
    /// The scene file (default: the embedded paper IV.B rotational scene).
    scene: Option<PathBuf>,
    /// Seed for all sensor noise, replacing the scene's.
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated time to run, s, replacing the scene's.
    #[arg(long)]
    duration: Option<f64>,
    /// Write the JSON report here.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Write the time series as CSV into this folder.
    #[arg(long, value_name = "DIR")]
    csv: Option<PathBuf>,
    /// Write PNG plots into this folder.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Exit with status 1 if an expectation of the scene fails.
    #[arg(long)]
    check: bool,
    /// Record the run as an MCAP file (Foxglove's schemas; open it in Foxglove or
    /// Lichtblick).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Samples per second of the record.
    #[arg(long, value_name = "HZ", default_value_t = clusterspace_cli::record::DEFAULT_RECORD_RATE_HZ)]
    record_rate: f64,
    /// Simulated seconds between the record's state keyframes, which `view --replay`
    /// restores to scrub and branch.
    #[arg(long, value_name = "S", default_value_t = clusterspace_cli::replay::DEFAULT_KEYFRAME_PERIOD_S)]
    keyframe_period: f64,
    /// Serve the run live to Foxglove or Lichtblick over Foxglove's WebSocket protocol
    /// (read-only; the record's topics at `--record-rate`), paced at real time; port 0
    /// picks a free port.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_LIVE_ADDRESS)]
    live: Option<String>,
    /// Simulated seconds per wall-clock second of a live run, from 0.01 to 1000.
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0, requires = "live")]
    live_speed: f64,
}

/// `--live`'s address, refused when it is a scene file that the option took as its value.
fn live_address(address: &str) -> Result<&str, String> {
    if address.ends_with(".ron") {
        return Err(format!(
            "--live took {address:?} as its address: put the scene before --live (`SCENE \
             --live`), or give an address (`--live {DEFAULT_LIVE_ADDRESS}`)"
        ));
    }
    Ok(address)
}

/// Prints where `recording` is served, if it is, with a warning beyond loopback.
fn announce_live(recording: &Recording, out: &mut Stdout) {
    if let Some(address) = recording.live_address() {
        if let Some(warning) = exposed_address_warning(address) {
            eprintln!("{warning}");
        }
        out.print(format_args!(
            "  live: ws://{address} (in Foxglove or Lichtblick: Open connection, Foxglove \
             WebSocket)\n"
        ));
    }
}

/// Standard output that a reader going away does not stop: once a write finds the pipe
/// closed (`clusterspace run ... | head -1`), the rest is dropped and the run goes on to
/// write its record and files; [`Stdout::exit_code`] then ends it as SIGPIPE ends other
/// tools.
#[derive(Debug, Default)]
struct Stdout {
    /// Whether a write found the pipe closed.
    closed: bool,
}

/// The exit status of a run whose standard output was closed under it: 128 + SIGPIPE (13),
/// as a shell reports a tool that SIGPIPE ended.
const CLOSED_STDOUT_EXIT_STATUS: u8 = 141;

impl Stdout {
    /// Writes `text` unless the pipe has closed; any other error is reported on stderr.
    fn print(&mut self, text: std::fmt::Arguments) {
        use std::io::Write as _;
        if self.closed {
            return;
        }
        let mut stdout = std::io::stdout().lock();
        match stdout.write_fmt(text).and_then(|()| stdout.flush()) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => self.closed = true,
            Err(e) => eprintln!("warning: cannot write to standard output: {e}"),
        }
    }

    /// `status`, or [`CLOSED_STDOUT_EXIT_STATUS`] when the pipe closed.
    fn exit_code(&self, status: u8) -> ExitCode {
        ExitCode::from(if self.closed {
            CLOSED_STDOUT_EXIT_STATUS
        } else {
            status
        })
    }
}

/// The recording a run's `--record` and `--live` ask for, with `scene` saved in it, or
/// none; the error names the option.
fn recording_for(
    (record, live): (Option<&std::path::Path>, Option<&str>),
    rate_hz: f64,
    scene: &Scene,
    keyframe_period_s: f64,
    out: &mut Stdout,
) -> Result<Option<Recording>, String> {
    let live = live.map(live_address).transpose()?;
    let recording = match (record, live) {
        (None, None) => return Ok(None),
        (Some(path), _) => {
            Recording::create(path, rate_hz).map_err(|e| format!("--record: {e}"))?
        }
        (None, Some(address)) => {
            Recording::live(address, rate_hz).map_err(|e| format!("--live: {e}"))?
        }
    };
    let recording = match (record, live) {
        (Some(_), Some(address)) => recording
            .serve(address)
            .map_err(|e| format!("--live: {e}"))?,
        _ => recording,
    };
    announce_live(&recording, out);
    recording
        .with_scene(scene, keyframe_period_s)
        .map(Some)
        .map_err(|e| format!("--record: {e}"))
}

fn load(path: Option<&PathBuf>) -> Result<Scene, ExitCode> {
    let scene = match path {
        Some(path) => load_scene(path),
        None => parse_scene(DEFAULT_SCENE, DEFAULT_SCENE_ORIGIN),
    };
    scene.map_err(|errors| {
        eprintln!("{errors}");
        ExitCode::from(2)
    })
}

/// A progress bar on stderr (`indicatif`: drawn only on a terminal), with the time left.
fn progress_bar() -> impl FnMut(f64) {
    let bar = indicatif::ProgressBar::new(1000);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("  {bar:40} {percent:>3} %, {eta} left")
    {
        bar.set_style(style);
    }
    move |fraction: f64| {
        bar.set_position((fraction * 1000.0).round() as u64);
        if fraction >= 1.0 {
            bar.finish_and_clear();
        }
    }
}

/// The files `run` was asked for: the JSON report, the CSV series and the plots, each
/// path printed as it is written; the first that cannot be written is the error.
fn write_run_outputs(
    args: &RunArgs,
    scene: &Scene,
    outcome: &RunOutcome,
    out: &mut Stdout,
) -> Result<(), String> {
    if let Some(path) = &args.report {
        write_json_report(path, &outcome.report)
            .map_err(|e| format!("cannot write the report {}: {e}", path.display()))?;
        out.print(format_args!("  report: {}\n", path.display()));
    }
    if let Some(dir) = &args.csv {
        let paths = write_csv(dir, &outcome.series)
            .map_err(|e| format!("cannot write the CSV into {}: {e}", dir.display()))?;
        for path in paths {
            out.print(format_args!("  time series: {}\n", path.display()));
        }
    }
    if let Some(dir) = &args.plots {
        let paths = write_plots(dir, scene, &outcome.series)
            .map_err(|e| format!("cannot write the plots into {}: {e}", dir.display()))?;
        for path in paths {
            out.print(format_args!("  plot: {}\n", path.display()));
        }
    }
    Ok(())
}

fn run(args: RunArgs) -> ExitCode {
    let mut scene = match load(args.scene.as_ref()) {
        Ok(scene) => scene,
        Err(code) => return code,
    };
    if let Some(seed) = args.seed {
        scene.file.seed = seed;
    }
    if let Some(duration) = args.duration {
        if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION_S) {
            eprintln!(
                "error: --duration {duration} must be a number of seconds above 0 and at most \
                 {MAX_DURATION_S:e}"
            );
            return ExitCode::from(2);
        }
        scene.file.duration_s = duration;
    }
    // What the run prints goes on to its end if the reader of its output goes away.
    let mut out = Stdout::default();
    out.print(format_args!(
        "clusterspace: {} ({}), {:.0} s at {} Hz\n",
        scene.file.name, scene.origin, scene.file.duration_s, scene.file.physics_rate_hz
    ));
    // The series is kept only for the files made from it, so that a long run's memory
    // stays flat.
    let keep_series = args.csv.is_some() || args.plots.is_some();
    let pace = match args
        .live
        .as_ref()
        .map(|_| RealTimePace::new(args.live_speed))
        .transpose()
    {
        Ok(pace) => pace,
        Err(e) => {
            eprintln!("error: --live-speed: {e}");
            return ExitCode::from(2);
        }
    };
    let recording = match recording_for(
        (args.record.as_deref(), args.live.as_deref()),
        args.record_rate,
        &scene,
        args.keyframe_period,
        &mut out,
    ) {
        Ok(recording) => recording,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut sim = HeadlessSim::from_scene(&scene);
    sim.world_mut().resource_mut::<RunSeries>().recording = keep_series;
    if let Some(recording) = recording {
        install_recording(sim.app_mut(), recording);
    }
    if let Some(pace) = pace {
        install_real_time_pace(sim.app_mut(), pace);
    }
    let outcome = play_scene(&mut sim, &scene, progress_bar());
    let record = sim
        .world_mut()
        .remove_resource::<Recording>()
        .map(|recording| {
            let samples = recording.samples;
            recording.close().map(|()| samples)
        });
    match (&record, &args.record) {
        (Some(Ok(samples)), Some(path)) => {
            out.print(format_args!(
                "  record: {} ({samples} samples)\n",
                path.display()
            ));
        }
        (Some(Ok(samples)), None) => {
            out.print(format_args!("  live: {samples} samples served\n"));
        }
        (Some(Err(e)), Some(path)) => {
            eprintln!("error: cannot finish the record {}: {e}", path.display());
            return ExitCode::from(2);
        }
        _ => {}
    }
    out.print(format_args!("{}", summary_table(&outcome.report)));
    if let Err(e) = write_run_outputs(&args, &scene, &outcome, &mut out) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let status = outcome.report.exit_status(args.check);
    if let Some(halt) = &outcome.report.halt {
        eprintln!(
            "error: the run halted at a number that is not finite: {}\n  \
             the report, CSV and plots hold the ticks before it",
            halt.message
        );
    } else if status != 0 {
        eprintln!("clusterspace: expectations failed");
    }
    out.exit_code(status)
}

fn main() -> ExitCode {
    match Cli::parse().command {
        None => default_command(),
        Some(Command::Run(args)) => run(args),
        Some(Command::View(args)) => view(args),
        Some(Command::Generate(Generate::Field(args))) => generate_field(args),
        Some(Command::Sweep(args)) => sweep(args),
        Some(Command::Compare(args)) => compare(args),
        Some(Command::Check { scene }) => match load(Some(&scene)) {
            Ok(scene) => {
                let mut kinds: Vec<&str> = scene.clusters.iter().map(|c| c.kind.name()).collect();
                kinds.sort_unstable();
                kinds.dedup();
                let count = |n: usize, one: &str, many: &str| {
                    format!("{n} {}", if n == 1 { one } else { many })
                };
                let faults = match scene.faults.len() {
                    0 => String::new(),
                    n => format!(", {}", count(n, "fault", "faults")),
                };
                println!(
                    "{}: ok ({} ({}), {}, {}{faults}, {:.0} s)",
                    scene.origin,
                    count(scene.clusters.len(), "cluster", "clusters"),
                    kinds.join(", "),
                    count(scene.robots.len(), "robot", "robots"),
                    count(scene.obstacles.len(), "obstacle", "obstacles"),
                    scene.file.duration_s
                );
                ExitCode::SUCCESS
            }
            Err(code) => code,
        },
    }
}
