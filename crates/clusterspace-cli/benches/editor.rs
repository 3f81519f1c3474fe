//! Cost of one editor drag step: the draft is rebuilt from the gesture's start, written as
//! RON and checked as `run` would check it (parse, semantic checks, parry overlap tests).
//! The viewer does this once per frame while a drag moves, so it must stay well under a
//! frame.

use std::path::Path;

use clusterspace::scene::load_scene;
use clusterspace_cli::editor::{EditTool, ObstacleKind, SceneEditor};
use divan::Bencher;
use nalgebra::Point2;

fn main() {
    divan::main();
}

/// A drag step on a paper scene with `extra` more obstacles placed in a row.
#[divan::bench(args = [0, 20, 100])]
fn drag_step(bencher: Bencher, extra: usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/paper_iv_b_rotational.ron");
    let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut editor = SceneEditor::new(scene, "bench.ron");
    editor.set_pick_radius(0.01);
    for k in 0..extra {
        let x = 2.6 + 0.18 * (k % 10) as f64;
        let y = 0.3 + 0.35 * (k / 10) as f64;
        editor
            .press(Point2::new(x, y), EditTool::Place(ObstacleKind::Circle))
            .unwrap();
        editor.release();
        editor.resize_selected(0.4);
    }
    assert!(editor.errors().is_none(), "{:?}", editor.errors());
    editor
        .press(Point2::new(2.0, 2.766), EditTool::Select)
        .unwrap();
    let mut step = 0u32;
    bencher.bench_local(|| {
        step += 1;
        let dx = 0.001 * f64::from(step % 100);
        editor.drag_to(Point2::new(2.0 + dx, 2.766));
    });
}
