//! A cluster's own map of what its robots have sensed: an occupancy grid in world
//! coordinates, one log-odds number per cell (Moravec and Elfes' sonar grids; Thrun,
//! Burgard and Fox, *Probabilistic Robotics*, ch. 9), that fades towards "unknown" with a
//! time constant so that an obstacle that moved away is forgotten.
//!
//! | update | cells marked |
//! |---|---|
//! | [`OccupancyGrid::mark_rays`]: a scan (ground truth or vision within a range) | every cell a ray crosses before its end free, the cell where a ray met an obstacle occupied (occupied wins within one scan) |
//! | [`OccupancyGrid::mark_cone`]: a sonar echo | the cells inside the cone nearer than the range free, the arc at the range occupied, its evidence spread over the arc's width |
//!
//! A cell's log-odds l decays as `l(t) = l(t0) exp(-(t - t0) / decay_s)`; it is occupied
//! while `l > occupied_log_odds`, so each cell keeps the time until which it stays occupied
//! and a planner's look-up is one comparison.

use std::f64::consts::PI;

use nalgebra::{Point2, Vector2};

use super::angle::wrap_angle;
use super::error::{MathError, ParamCheck, ParamError};

/// The most cells one grid may hold (12 bytes each: 192 MiB).
pub const MAX_GRID_CELLS: usize = 16 << 20;

/// How a cluster's occupancy grid is laid and updated; a scene writes
/// `map: (cell_m: 0.05, decay_s: 60.0)` in its world, each field optional.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(
    feature = "sim",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename = "Map", default, deny_unknown_fields)
)]
pub struct OccupancyParams {
    /// A cell's side, m.
    pub cell_m: f64,
    /// The time constant with which a cell's evidence fades towards unknown, s.
    pub decay_s: f64,
    /// Log-odds a cell gains from one hit (0.85: probability 0.7).
    pub hit_log_odds: f64,
    /// Log-odds a cell gains from one ray passing through it (-0.4: probability 0.4).
    pub miss_log_odds: f64,
    /// A cell is occupied above this log-odds (0.4: probability 0.6).
    pub occupied_log_odds: f64,
    /// A cell's log-odds is held within plus or minus this (3.5: probability 0.97).
    pub max_log_odds: f64,
}

impl Default for OccupancyParams {
    /// 5 cm cells (a cell grows an obstacle on the planner's map by up to its side: at
    /// 10 cm, gaps a formation fits through close as it comes near), fading with a 60 s
    /// time constant; one hit marks a cell occupied and two rays through it clear it.
    fn default() -> Self {
        Self {
            cell_m: 0.05,
            decay_s: 60.0,
            hit_log_odds: 0.85,
            miss_log_odds: -0.4,
            occupied_log_odds: 0.4,
            max_log_odds: 3.5,
        }
    }
}

impl OccupancyParams {
    /// Every parameter out of range, at its field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut c = ParamCheck::default();
        c.positive("cell_m", "map cell (m)", self.cell_m, false);
        c.positive(
            "decay_s",
            "map decay time constant (s)",
            self.decay_s,
            false,
        );
        c.positive("hit_log_odds", "map hit log-odds", self.hit_log_odds, false);
        c.positive(
            "occupied_log_odds",
            "map occupied log-odds",
            self.occupied_log_odds,
            false,
        );
        if !(self.miss_log_odds.is_finite() && self.miss_log_odds < 0.0) {
            c.fail(
                "miss_log_odds",
                MathError::OutOfRange {
                    quantity: "map miss log-odds",
                    value: self.miss_log_odds,
                    allowed: "< 0",
                },
                "use a negative number, or leave it out for -0.4",
            );
        }
        if !(self.max_log_odds.is_finite() && self.max_log_odds > self.occupied_log_odds) {
            c.fail(
                "max_log_odds",
                MathError::OutOfRange {
                    quantity: "map max log-odds",
                    value: self.max_log_odds,
                    allowed: "> occupied_log_odds",
                },
                "use a number above occupied_log_odds, or leave it out for 3.5",
            );
        }
        c.done()
    }

    /// Cells of a grid over the rectangle from `min_m` to `max_m`: (columns, rows).
    pub fn grid_size(&self, min_m: Point2<f64>, max_m: Point2<f64>) -> (usize, usize) {
        let cells = |lo: f64, hi: f64| ((hi - lo) / self.cell_m).ceil().max(1.0) as usize;
        (cells(min_m.x, max_m.x), cells(min_m.y, max_m.y))
    }
}

/// Why a grid cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The rectangle at the cell size needs more cells than a grid may hold.
    #[error(
        "a map of {columns} x {rows} cells of {cell_m} m ({cells} cells, {mib} MiB) is larger \
         than the {max} cells a map may hold: use a larger cell_m or a smaller world"
    )]
    TooLarge {
        /// Columns asked for.
        columns: usize,
        /// Rows asked for.
        rows: usize,
        /// Their product.
        cells: usize,
        /// The memory they would take, MiB.
        mib: usize,
        /// The cell size, m.
        cell_m: f64,
        /// [`MAX_GRID_CELLS`].
        max: usize,
    },
    /// The parameters or the rectangle are not valid.
    #[error("{0}")]
    Invalid(String),
}

/// One cell: its log-odds when last updated, that time, and until when it stays occupied.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    log_odds: f32,
    updated_s: f32,
    occupied_until_s: f32,
}

const UNKNOWN: Cell = Cell {
    log_odds: 0.0,
    updated_s: 0.0,
    occupied_until_s: f32::NEG_INFINITY,
};

/// A log-odds occupancy grid over a rectangle of the world ([`OccupancyParams`]).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    params: OccupancyParams,
    origin_m: Point2<f64>,
    columns: usize,
    rows: usize,
    cells: Vec<Cell>,
    /// Cells that became occupied since [`OccupancyGrid::take_newly_occupied`] last ran.
    newly_occupied: Vec<(usize, usize)>,
    /// Cells marked in the current scan: (index, hit).
    scratch: Vec<(usize, bool)>,
}

/// A ray of a scan: from a robot to where it met an obstacle (`hit`), or to the end of the
/// sensing's range, or to a robot, which is no wall (`hit: false`), world frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanRay {
    /// Where the ray starts.
    pub from_m: Point2<f64>,
    /// Where it ends.
    pub to_m: Point2<f64>,
    /// Whether it ended on an obstacle.
    pub hit: bool,
}

impl OccupancyGrid {
    /// An unknown grid over the rectangle from `min_m` to `max_m`, or why it cannot be made
    /// (bad parameters, an empty rectangle, more than [`MAX_GRID_CELLS`] cells).
    pub fn new(
        params: OccupancyParams,
        min_m: Point2<f64>,
        max_m: Point2<f64>,
    ) -> Result<Self, GridError> {
        if let Some(e) = params.check().into_iter().next() {
            return Err(GridError::Invalid(format!(
                "{}: {}",
                e.field.join("."),
                e.error
            )));
        }
        if !(min_m.x < max_m.x && min_m.y < max_m.y && (max_m - min_m).norm().is_finite()) {
            return Err(GridError::Invalid(format!(
                "the map's rectangle from ({}, {}) to ({}, {}) m is empty",
                min_m.x, min_m.y, max_m.x, max_m.y
            )));
        }
        let (columns, rows) = params.grid_size(min_m, max_m);
        let cells = columns.saturating_mul(rows);
        if cells > MAX_GRID_CELLS {
            return Err(GridError::TooLarge {
                columns,
                rows,
                cells,
                mib: cells.saturating_mul(std::mem::size_of::<Cell>()) >> 20,
                cell_m: params.cell_m,
                max: MAX_GRID_CELLS,
            });
        }
        Ok(Self {
            params,
            origin_m: min_m,
            columns,
            rows,
            cells: vec![UNKNOWN; cells],
            newly_occupied: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The grid's settings.
    pub fn params(&self) -> &OccupancyParams {
        &self.params
    }

    /// The lower-left corner of cell (0, 0), m.
    pub fn origin_m(&self) -> Point2<f64> {
        self.origin_m
    }

    /// (columns, rows).
    pub fn size(&self) -> (usize, usize) {
        (self.columns, self.rows)
    }

    /// The cell holding world point `p`, if it is on the grid.
    pub fn cell_at(&self, p: Point2<f64>) -> Option<(usize, usize)> {
        let (fx, fy) = (
            (p.x - self.origin_m.x) / self.params.cell_m,
            (p.y - self.origin_m.y) / self.params.cell_m,
        );
        (fx >= 0.0 && fy >= 0.0 && fx < self.columns as f64 && fy < self.rows as f64)
            .then_some((fx as usize, fy as usize))
    }

    /// The centre of cell (i, j), m.
    pub fn cell_centre_m(&self, (i, j): (usize, usize)) -> Point2<f64> {
        self.origin_m + Vector2::new(i as f64 + 0.5, j as f64 + 0.5) * self.params.cell_m
    }

    /// Cell (i, j)'s log-odds at `now_s`, decayed since its last update.
    pub fn log_odds(&self, (i, j): (usize, usize), now_s: f64) -> f64 {
        self.decayed(&self.cells[j * self.columns + i], now_s)
    }

    /// `cell`'s log-odds at `now_s`: its last value faded by the time since.
    fn decayed(&self, cell: &Cell, now_s: f64) -> f64 {
        let age_s = (now_s - f64::from(cell.updated_s)).max(0.0);
        f64::from(cell.log_odds) * (-age_s / self.params.decay_s).exp()
    }

    /// Every cell's log-odds at `now_s`, row by row from the lower-left corner (cell
    /// (i, j) at `j * columns + i`).
    pub fn log_odds_rows(&self, now_s: f64) -> Vec<f32> {
        self.cells
            .iter()
            .map(|c| self.decayed(c, now_s) as f32)
            .collect()
    }

    /// Whether cell (i, j) is occupied at `now_s`.
    pub fn is_occupied(&self, (i, j): (usize, usize), now_s: f64) -> bool {
        (now_s as f32) < self.cells[j * self.columns + i].occupied_until_s
    }

    /// The cells occupied at `now_s`, in row order.
    pub fn occupied_cells(&self, now_s: f64) -> impl Iterator<Item = (usize, usize)> + '_ {
        let now = now_s as f32;
        self.cells
            .iter()
            .enumerate()
            .filter(move |(_, c)| now < c.occupied_until_s)
            .map(|(k, _)| (k % self.columns, k / self.columns))
    }

    /// Whether some cell occupied at `now_s` comes within `reach_m` of point `p`: whether
    /// a disc of that radius there touches the map's obstacles (cells off the grid are not
    /// occupied).
    pub fn disc_touches_occupied(&self, p: Point2<f64>, reach_m: f64, now_s: f64) -> bool {
        let cell = self.params.cell_m;
        let now = now_s as f32;
        let span = |c: f64, origin: f64, count: usize| {
            let lo = ((c - reach_m - origin) / cell).floor();
            let hi = ((c + reach_m - origin) / cell).floor();
            (lo.is_finite() && hi >= 0.0 && lo < count as f64)
                .then(|| (lo.max(0.0) as usize, (hi as usize).min(count - 1)))
        };
        let (Some((i0, i1)), Some((j0, j1))) = (
            span(p.x, self.origin_m.x, self.columns),
            span(p.y, self.origin_m.y, self.rows),
        ) else {
            return false;
        };
        let reach2 = reach_m * reach_m;
        for j in j0..=j1 {
            let y0 = self.origin_m.y + j as f64 * cell;
            let dy = (y0 - p.y).max(p.y - (y0 + cell)).max(0.0);
            let row = &self.cells[j * self.columns + i0..=j * self.columns + i1];
            for (n, c) in row.iter().enumerate() {
                if now < c.occupied_until_s {
                    let x0 = self.origin_m.x + (i0 + n) as f64 * cell;
                    let dx = (x0 - p.x).max(p.x - (x0 + cell)).max(0.0);
                    if dx * dx + dy * dy < reach2 {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// The cells that became occupied since the last call, and forgets them.
    pub fn take_newly_occupied(&mut self) -> Vec<(usize, usize)> {
        std::mem::take(&mut self.newly_occupied)
    }

    /// Adds `delta` log-odds to cell `k` at `now_s`.
    fn add(&mut self, k: usize, delta: f64, now_s: f64) {
        let p = self.params;
        let cell = self.cells[k];
        let was_occupied = (now_s as f32) < cell.occupied_until_s;
        let l = (self.decayed(&cell, now_s) + delta).clamp(-p.max_log_odds, p.max_log_odds);
        let occupied_until_s = if l > p.occupied_log_odds {
            (now_s + p.decay_s * (l / p.occupied_log_odds).ln()) as f32
        } else {
            f32::NEG_INFINITY
        };
        self.cells[k] = Cell {
            log_odds: l as f32,
            updated_s: now_s as f32,
            occupied_until_s,
        };
        if !was_occupied && occupied_until_s > now_s as f32 {
            self.newly_occupied
                .push((k % self.columns, k / self.columns));
        }
    }

    /// The cells the segment from `a` to `b` crosses, in order from `a` (Amanatides and
    /// Woo's traversal), clipped to the grid, as indices.
    fn traverse(&self, a: Point2<f64>, b: Point2<f64>, out: &mut Vec<usize>) {
        out.clear();
        let cell = self.params.cell_m;
        let size = Vector2::new(self.columns as f64, self.rows as f64) * cell;
        let (ga, gb) = (a - self.origin_m, b - self.origin_m);
        let d = gb - ga;
        // Clip the segment to the grid's rectangle (Liang-Barsky).
        let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
        for (p, q) in [
            (-d.x, ga.x),
            (d.x, size.x - ga.x),
            (-d.y, ga.y),
            (d.y, size.y - ga.y),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        if t0 > t1 {
            return;
        }
        let start = ga + d * t0;
        let end = ga + d * t1;
        let clamp = |v: f64, n: usize| ((v / cell).floor().max(0.0) as usize).min(n - 1);
        let (mut i, mut j) = (clamp(start.x, self.columns), clamp(start.y, self.rows));
        let (ie, je) = (clamp(end.x, self.columns), clamp(end.y, self.rows));
        let step = |v: f64| if v > 0.0 { 1_isize } else { -1 };
        let (si, sj) = (step(d.x), step(d.y));
        let next_boundary = |k: usize, s: isize| (k as f64 + if s > 0 { 1.0 } else { 0.0 }) * cell;
        let length = d.norm().max(f64::MIN_POSITIVE);
        let dir = d / length;
        let delta = |v: f64| {
            if v == 0.0 {
                f64::INFINITY
            } else {
                cell / v.abs()
            }
        };
        let (dx, dy) = (delta(dir.x), delta(dir.y));
        let max_to = |p: f64, k: usize, s: isize, v: f64| {
            if v == 0.0 {
                f64::INFINITY
            } else {
                (next_boundary(k, s) - p) / v
            }
        };
        let (mut tx, mut ty) = (max_to(start.x, i, si, dir.x), max_to(start.y, j, sj, dir.y));
        let limit = self.columns + self.rows + 2;
        for _ in 0..limit {
            out.push(j * self.columns + i);
            if i == ie && j == je {
                return;
            }
            if tx < ty {
                let ni = i as isize + si;
                if ni < 0 || ni >= self.columns as isize {
                    return;
                }
                i = ni as usize;
                tx += dx;
            } else {
                let nj = j as isize + sj;
                if nj < 0 || nj >= self.rows as isize {
                    return;
                }
                j = nj as usize;
                ty += dy;
            }
        }
    }

    /// Marks one scan taken at `now_s`: every cell a ray crosses before its end free once,
    /// the end cell of each ray that hit occupied once; a cell that some ray of the scan
    /// ends in on an obstacle is not also marked free by another.
    pub fn mark_rays(&mut self, rays: &[ScanRay], now_s: f64) {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        let mut cells = Vec::new();
        for ray in rays {
            // The end a hair past the surface, so that the hit falls in the obstacle's cell.
            let along = ray.to_m - ray.from_m;
            let nudge = along.try_normalize(0.0).unwrap_or_else(Vector2::zeros) * 1e-6;
            self.traverse(ray.from_m, ray.to_m + nudge, &mut cells);
            let last = cells.len().saturating_sub(1);
            let ends_on_grid = self.cell_at(ray.to_m + nudge).is_some();
            for (n, k) in cells.iter().enumerate() {
                let hit = ray.hit && ends_on_grid && n == last;
                scratch.push((*k, hit));
            }
        }
        self.apply(&mut scratch, now_s, |_| 1.0);
        self.scratch = scratch;
    }

    /// Marks the cells of `points` (obstacle points seen with no ray to them) occupied,
    /// each cell once.
    pub fn mark_points(&mut self, points: &[Point2<f64>], now_s: f64) {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        scratch.extend(
            points
                .iter()
                .filter_map(|p| self.cell_at(*p))
                .map(|(i, j)| (j * self.columns + i, true)),
        );
        self.apply(&mut scratch, now_s, |_| 1.0);
        self.scratch = scratch;
    }

    /// Marks one sonar echo taken at `now_s` (Moravec and Elfes): the cone from `origin`
    /// about `axis_rad` (counter-clockwise from +x) with half-angle `half_aperture_rad`,
    /// free nearer than `range_m`, and when `hit`, the arc at the range occupied, each of its
    /// cells with the share of one hit that a cell's width is of the arc's (at most one).
    pub fn mark_cone(
        &mut self,
        origin: Point2<f64>,
        axis_rad: f64,
        half_aperture_rad: f64,
        range_m: f64,
        hit: bool,
        now_s: f64,
    ) {
        let cell = self.params.cell_m;
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        let reach = range_m + cell;
        let (Some(lo), Some(hi)) = (
            self.clamped_cell(origin - Vector2::new(reach, reach)),
            self.clamped_cell(origin + Vector2::new(reach, reach)),
        ) else {
            self.scratch = scratch;
            return;
        };
        let half_arc = 0.5 * cell;
        for j in lo.1..=hi.1 {
            for i in lo.0..=hi.0 {
                let c = self.cell_centre_m((i, j));
                let v = c - origin;
                let r = v.norm();
                if r > range_m + half_arc {
                    continue;
                }
                let off_axis = wrap_angle(v.y.atan2(v.x) - axis_rad).abs();
                // A cell whose centre lies just outside the cone still overlaps it.
                let angular_slack = if r > 0.0 { (half_arc / r).atan() } else { PI };
                if off_axis > half_aperture_rad + angular_slack {
                    continue;
                }
                let on_arc = (r - range_m).abs() <= half_arc;
                if on_arc && hit {
                    scratch.push((j * self.columns + i, true));
                } else if r < range_m - half_arc {
                    scratch.push((j * self.columns + i, false));
                }
            }
        }
        let arc_width_m = (2.0 * half_aperture_rad * range_m).max(cell);
        let share = (cell / arc_width_m).min(1.0);
        self.apply(&mut scratch, now_s, |hit| if hit { share } else { 1.0 });
        self.scratch = scratch;
    }

    /// The on-grid cell nearest to `p`.
    fn clamped_cell(&self, p: Point2<f64>) -> Option<(usize, usize)> {
        let f = |v: f64, origin: f64, n: usize| {
            let k = ((v - origin) / self.params.cell_m).floor();
            k.is_finite().then(|| (k.max(0.0) as usize).min(n - 1))
        };
        Some((
            f(p.x, self.origin_m.x, self.columns)?,
            f(p.y, self.origin_m.y, self.rows)?,
        ))
    }

    /// Applies a scan's marks once per cell: a hit where any mark of the cell is a hit
    /// (weighted by `hit_weight(true)`), else a miss.
    fn apply(&mut self, marks: &mut [(usize, bool)], now_s: f64, weight: impl Fn(bool) -> f64) {
        // Hits sort after misses, so the last mark of a cell says whether any was a hit.
        marks.sort_unstable();
        let (hit, miss) = (self.params.hit_log_odds, self.params.miss_log_odds);
        let mut k = 0;
        while k < marks.len() {
            let mut last = k;
            while last + 1 < marks.len() && marks[last + 1].0 == marks[k].0 {
                last += 1;
            }
            let (index, is_hit) = marks[last];
            let delta = if is_hit { hit } else { miss } * weight(is_hit);
            self.add(index, delta, now_s);
            k = last + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(cell_m: f64) -> OccupancyGrid {
        OccupancyGrid::new(
            OccupancyParams {
                cell_m,
                ..Default::default()
            },
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 5.0),
        )
        .unwrap()
    }

    #[test]
    fn a_ray_frees_the_cells_it_crosses_and_marks_the_one_it_ends_on() {
        let mut g = grid(0.1);
        assert_eq!(g.size(), (100, 50));
        let ray = ScanRay {
            from_m: Point2::new(1.05, 1.05),
            to_m: Point2::new(3.0, 1.05),
            hit: true,
        };
        g.mark_rays(&[ray], 1.0);
        let hit = g.cell_at(Point2::new(3.0 + 1e-6, 1.05)).unwrap();
        assert_eq!(hit, (30, 10));
        assert!(g.is_occupied(hit, 1.0));
        assert!(g.log_odds((20, 10), 1.0) < 0.0, "crossed: free");
        assert!(g.log_odds((31, 10), 1.0) == 0.0, "beyond the hit: unknown");
        assert_eq!(g.take_newly_occupied(), vec![hit]);
        assert!(g.take_newly_occupied().is_empty());
        // Two rays through it clear it.
        let through = ScanRay {
            to_m: Point2::new(5.0, 1.05),
            hit: false,
            ..ray
        };
        g.mark_rays(&[through], 1.5);
        assert!(g.is_occupied(hit, 1.5), "one miss leaves it occupied");
        g.mark_rays(&[through], 2.0);
        assert!(!g.is_occupied(hit, 2.0), "two clear it");
    }

    #[test]
    fn a_diagonal_ray_crosses_each_cell_between_its_ends_once() {
        let g = grid(0.5);
        let mut cells = Vec::new();
        g.traverse(Point2::new(0.25, 0.25), Point2::new(2.3, 1.4), &mut cells);
        let coords: Vec<(usize, usize)> = cells.iter().map(|k| (k % 20, k / 20)).collect();
        assert_eq!(coords.first(), Some(&(0, 0)));
        assert_eq!(coords.last(), Some(&(4, 2)));
        for w in coords.windows(2) {
            let step = w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1);
            assert_eq!(step, 1, "cells must be face neighbours: {coords:?}");
        }
        // Clipped to the grid: a ray from outside enters at its edge.
        g.traverse(Point2::new(-3.0, 1.2), Point2::new(0.7, 1.2), &mut cells);
        let coords: Vec<(usize, usize)> = cells.iter().map(|k| (k % 20, k / 20)).collect();
        assert_eq!(coords, vec![(0, 2), (1, 2)]);
        g.traverse(Point2::new(-3.0, -1.0), Point2::new(-1.0, -2.0), &mut cells);
        assert!(cells.is_empty());
    }

    #[test]
    fn occupied_wins_within_one_scan() {
        let mut g = grid(0.1);
        let to = Point2::new(3.0, 1.05);
        // A ray ending in a cell, and another passing through that same cell.
        let rays = [
            ScanRay {
                from_m: Point2::new(1.05, 1.05),
                to_m: to,
                hit: true,
            },
            ScanRay {
                from_m: Point2::new(1.05, 1.05),
                to_m: Point2::new(4.0, 1.05),
                hit: false,
            },
        ];
        g.mark_rays(&rays, 0.0);
        assert!(g.is_occupied((30, 10), 0.0));
    }

    #[test]
    fn evidence_fades_with_the_time_constant() {
        let mut g = grid(0.1);
        let ray = ScanRay {
            from_m: Point2::new(1.05, 1.05),
            to_m: Point2::new(2.0, 1.05),
            hit: true,
        };
        for _ in 0..10 {
            g.mark_rays(&[ray], 0.0);
        }
        let cell = (20, 10);
        let l0 = g.log_odds(cell, 0.0);
        assert!((l0 - 3.5).abs() < 1e-6, "held at the maximum: {l0}");
        let l = g.log_odds(cell, 60.0);
        assert!((l - 3.5 / std::f64::consts::E).abs() < 1e-4, "{l}");
        // Occupied until l falls to the threshold: 60 ln(3.5 / 0.4) = 130.1 s.
        assert!(g.is_occupied(cell, 130.0));
        assert!(!g.is_occupied(cell, 130.3));
        assert_eq!(g.occupied_cells(100.0).collect::<Vec<_>>(), vec![cell]);
    }

    #[test]
    fn a_sonar_cone_frees_its_inside_and_spreads_its_arc() {
        let mut g = grid(0.05);
        let origin = Point2::new(1.0, 2.5);
        let half = 15f64.to_radians();
        // Cell centres lie 1.975 and 2.025 m from the origin along the axis: the arc at
        // 2.01 m holds the second.
        g.mark_cone(origin, 0.0, half, 2.01, true, 0.0);
        let on_axis = g.cell_at(Point2::new(3.03, 2.5)).unwrap();
        let l = g.log_odds(on_axis, 0.0);
        let arc = 2.0 * half * 2.01;
        assert!(
            (l - 0.85 * 0.05 / arc).abs() < 1e-6,
            "a share of a hit: {l}"
        );
        assert!(g.log_odds(g.cell_at(Point2::new(2.0, 2.5)).unwrap(), 0.0) < 0.0);
        assert_eq!(
            g.log_odds(g.cell_at(Point2::new(2.0, 3.2)).unwrap(), 0.0),
            0.0
        );
        assert_eq!(
            g.log_odds(g.cell_at(Point2::new(0.5, 2.5)).unwrap(), 0.0),
            0.0
        );
        // Echoes from one post, seen from many places, make it occupied, and its
        // neighbours on the arcs stay free.
        let post = Point2::new(3.0, 2.5);
        let mut g = grid(0.05);
        for k in 0..20 {
            let a = -1.0 + 0.1 * f64::from(k);
            let from = post - Vector2::new(a.cos(), a.sin()) * 1.0;
            g.mark_cone(from, a, half, 1.0, true, 0.0);
        }
        assert!(g.is_occupied(g.cell_at(post).unwrap(), 0.0));
        assert!(
            g.occupied_cells(0.0).count() < 12,
            "arcs cleared by the others"
        );
        // A robot's echo frees the cone and marks nothing.
        let mut g = grid(0.05);
        g.mark_cone(origin, 0.0, half, 2.01, false, 0.0);
        assert_eq!(g.occupied_cells(0.0).count(), 0);
    }

    #[test]
    fn a_disc_touches_the_occupied_cells_within_its_reach() {
        let mut g = grid(0.1);
        g.mark_rays(
            &[ScanRay {
                from_m: Point2::new(1.05, 1.05),
                to_m: Point2::new(3.0, 1.05),
                hit: true,
            }],
            0.0,
        );
        // The cell spans x in [3.0, 3.1], y in [1.0, 1.1].
        assert!(g.disc_touches_occupied(Point2::new(2.8, 1.05), 0.21, 0.0));
        assert!(!g.disc_touches_occupied(Point2::new(2.8, 1.05), 0.19, 0.0));
        assert!(g.disc_touches_occupied(Point2::new(3.05, 1.3), 0.21, 0.0));
        assert!(!g.disc_touches_occupied(Point2::new(-5.0, -5.0), 0.5, 0.0));
        assert!(!g.disc_touches_occupied(Point2::new(12.0, 1.0), 0.5, 0.0));
    }

    #[test]
    fn a_map_too_large_or_badly_set_is_refused_with_the_fix() {
        let e = OccupancyGrid::new(
            OccupancyParams {
                cell_m: 0.01,
                ..Default::default()
            },
            Point2::new(0.0, 0.0),
            Point2::new(100.0, 100.0),
        )
        .unwrap_err();
        let message = e.to_string();
        assert!(message.contains("10000 x 10000"), "{message}");
        assert!(message.contains("larger cell_m"), "{message}");
        let bad = OccupancyParams {
            decay_s: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.check()[0].field, vec!["decay_s"]);
        assert!(OccupancyGrid::new(bad, Point2::new(0.0, 0.0), Point2::new(1.0, 1.0)).is_err());
        assert!(
            OccupancyGrid::new(
                OccupancyParams::default(),
                Point2::new(1.0, 0.0),
                Point2::new(1.0, 1.0)
            )
            .is_err()
        );
    }
}
