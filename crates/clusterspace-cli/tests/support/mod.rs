//! Helpers of the tools' tests, beside the library's (`tests/common` at the root).
#![allow(
    dead_code,
    reason = "each test binary uses its own subset of the helpers"
)]

#[cfg(feature = "render")]
use bevy::prelude::Color;

/// Runs `scene` recording it to `path` at `rate_hz` with its scene and a state keyframe
/// every `keyframe_period_s`, and reads the record back.
pub fn record_with_state(
    scene: &clusterspace::scene::Scene,
    path: &std::path::Path,
    rate_hz: f64,
    keyframe_period_s: f64,
) -> clusterspace_cli::replay::RecordedRun {
    let recording = clusterspace_cli::record::Recording::create(path, rate_hz)
        .unwrap()
        .with_scene(scene, keyframe_period_s)
        .unwrap();
    let (_, record) = clusterspace_cli::record::run_scene_recorded(scene, recording, |_| {});
    record.expect("finished");
    clusterspace_cli::replay::RecordedRun::read(path).unwrap()
}

/// A PNG decoded to RGBA: pixels, width and height.
#[cfg(feature = "render")]
pub fn read_rgba(path: &std::path::Path) -> (Vec<u8>, usize, usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buffer = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buffer).unwrap();
    let pixels = match info.color_type {
        png::ColorType::Rgba => buffer[..info.buffer_size()].to_vec(),
        png::ColorType::Rgb => buffer[..info.buffer_size()]
            .chunks(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        other => panic!("unexpected PNG colour type {other:?}"),
    };
    (pixels, info.width as usize, info.height as usize)
}

/// The (x, y) of the pixels of an RGBA image within `tolerance` per channel of `color`
/// and left of `max_x`.
#[cfg(feature = "render")]
pub fn pixels_matching(
    image: &[u8],
    width: usize,
    color: Color,
    tolerance: u8,
    max_x: usize,
) -> impl Iterator<Item = (usize, usize)> {
    let c = color.to_srgba();
    let target = [c.red, c.green, c.blue].map(|v| (v * 255.0).round() as u8);
    image
        .chunks(4)
        .enumerate()
        .map(move |(i, px)| (i % width, i / width, px))
        .filter(move |&(x, _, px)| {
            x < max_x
                && px
                    .iter()
                    .zip(target)
                    .all(|(a, b)| a.abs_diff(b) <= tolerance)
        })
        .map(|(x, y, _)| (x, y))
}

/// Pixels of an RGBA image within `tolerance` per channel of `color` and left of `max_x`:
/// their count and mean position (x, y), px.
#[cfg(feature = "render")]
pub fn pixels_of(
    image: &[u8],
    width: usize,
    color: Color,
    tolerance: u8,
    max_x: usize,
) -> (usize, f64, f64) {
    let (n, sx, sy) = pixels_matching(image, width, color, tolerance, max_x)
        .fold((0usize, 0.0, 0.0), |(n, sx, sy), (x, y)| {
            (n + 1, sx + x as f64, sy + y as f64)
        });
    (n, sx / n.max(1) as f64, sy / n.max(1) as f64)
}
