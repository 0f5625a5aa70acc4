//! Which parts a ray meets, fast: the parts' bounding circles in a grid
//! over the table, walked cell by cell along the ray's shadow on the table
//! (Amanatides–Woo), with each part tested once.
//!
//! The styled renderer's shadow, sky and reflection rays, and the ground
//! truth's "is anything on top of it" test, ask it.

use crate::geometry::Vec3;
use crate::parts::{Part, RayHit};

/// Grid cell side, mm (about one nut).
const CELL_MM: f64 = 10.0;

/// The farthest [`Occluders`] measures a cell's distance to the nearest part, cells.
const CLEAR_CAP: u8 = 8;

/// The parts of a scene, indexed for ray queries.
#[derive(Debug, Clone)]
pub struct Occluders<'a> {
    parts: &'a [Part],
    /// Bounding sphere per part: centre and radius.
    spheres: Vec<(Vec3, f64)>,
    origin: (f64, f64),
    columns: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
    /// Highest point of any bounding sphere in each cell.
    cell_top: Vec<f64>,
    /// Per cell, how many cells away (Chebyshev, at most [`CLEAR_CAP`])
    /// the nearest cell holding a part is.
    clear: Vec<u8>,
    /// Highest point of any bounding sphere.
    top: f64,
}

/// Per-query scratch: which parts this query has tested.
#[derive(Debug, Clone, Default)]
pub struct Visits {
    stamp: Vec<u32>,
    now: u32,
}

impl Visits {
    fn begin(&mut self, parts: usize) {
        if self.stamp.len() < parts {
            self.stamp.resize(parts, 0);
        }
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.now = 1;
        }
    }

    /// Marks part `i` tested; false when it already was.
    fn first(&mut self, i: usize) -> bool {
        let fresh = self.stamp[i] != self.now;
        self.stamp[i] = self.now;
        fresh
    }
}

impl<'a> Occluders<'a> {
    /// Indexes `parts`.
    pub fn new(parts: &'a [Part]) -> Self {
        let spheres: Vec<(Vec3, f64)> =
            parts.iter().map(|p| (p.pose.position, p.kind.bounding_radius())).collect();
        let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
        let mut top = 0.0f64;
        for (c, r) in &spheres {
            lo = (lo.0.min(c.x - r), lo.1.min(c.y - r));
            hi = (hi.0.max(c.x + r), hi.1.max(c.y + r));
            top = top.max(c.z + r);
        }
        if spheres.is_empty() {
            (lo, hi) = ((0.0, 0.0), (CELL_MM, CELL_MM));
        }
        let columns = (((hi.0 - lo.0) / CELL_MM).ceil() as usize).clamp(1, 4096);
        let rows = (((hi.1 - lo.1) / CELL_MM).ceil() as usize).clamp(1, 4096);
        let mut cells = vec![Vec::new(); columns * rows];
        let mut cell_top = vec![f64::NEG_INFINITY; columns * rows];
        for (i, (c, r)) in spheres.iter().enumerate() {
            let cx0 = (((c.x - r - lo.0) / CELL_MM).floor().max(0.0) as usize).min(columns - 1);
            let cx1 = (((c.x + r - lo.0) / CELL_MM).floor().max(0.0) as usize).min(columns - 1);
            let cy0 = (((c.y - r - lo.1) / CELL_MM).floor().max(0.0) as usize).min(rows - 1);
            let cy1 = (((c.y + r - lo.1) / CELL_MM).floor().max(0.0) as usize).min(rows - 1);
            for y in cy0..=cy1 {
                for x in cx0..=cx1 {
                    cells[y * columns + x].push(i as u32);
                    cell_top[y * columns + x] = cell_top[y * columns + x].max(c.z + r);
                }
            }
        }
        let clear = clear_distances(&cells, columns, rows);
        Self { parts, spheres, origin: lo, columns, rows, cells, cell_top, clear, top }
    }

    /// The parts indexed.
    pub fn parts(&self) -> &'a [Part] {
        self.parts
    }

    /// Whether a climbing ray from `origin` clears every part before it
    /// reaches one: the parts nearest its cell are `clear` cells away, and
    /// by then it is above the highest of all.
    fn clears_early(&self, origin: Vec3, dir: Vec3) -> bool {
        let flat = (dir.x * dir.x + dir.y * dir.y).sqrt();
        if dir.z <= 0.0 {
            return false;
        }
        let (cx, cy) = ((origin.x - self.origin.0) / CELL_MM, (origin.y - self.origin.1) / CELL_MM);
        if cx < 0.0 || cy < 0.0 || cx >= self.columns as f64 || cy >= self.rows as f64 {
            return false;
        }
        let clear = f64::from(self.clear[cy as usize * self.columns + cx as usize]);
        clear >= 2.0 && origin.z + (clear - 1.0) * CELL_MM * dir.z / flat.max(1e-12) > self.top
    }

    /// Calls `visit` with every part whose cell the ray `origin + t·dir`
    /// (t ≥ 0, within the parts' height range) passes, each once, until it
    /// returns true; returns whether one did.
    fn walk(
        &self,
        origin: Vec3,
        dir: Vec3,
        visits: &mut Visits,
        mut visit: impl FnMut(usize) -> bool,
    ) -> bool {
        if self.clears_early(origin, dir) {
            return false;
        }
        visits.begin(self.parts.len());
        // The stretch of the ray within 0 <= z <= top.
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        if dir.z.abs() < 1e-12 {
            if origin.z < 0.0 || origin.z > self.top {
                return false;
            }
        } else {
            let (a, b) = ((0.0 - origin.z) / dir.z, (self.top - origin.z) / dir.z);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        // ...and within the grid.
        let extent = [(self.origin.0, self.columns), (self.origin.1, self.rows)];
        for (axis, (lo, n)) in extent.iter().enumerate() {
            let (o, d) = if axis == 0 { (origin.x, dir.x) } else { (origin.y, dir.y) };
            let hi = lo + *n as f64 * CELL_MM;
            if d.abs() < 1e-12 {
                if o < *lo || o > hi {
                    return false;
                }
            } else {
                let (a, b) = ((lo - o) / d, (hi - o) / d);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return false;
        }
        let start = origin + dir * t0;
        let cell = |v: f64, lo: f64, n: usize| (((v - lo) / CELL_MM).floor().max(0.0) as usize).min(n - 1);
        let (mut cx, mut cy) =
            (cell(start.x, self.origin.0, self.columns), cell(start.y, self.origin.1, self.rows));
        let step = |d: f64| if d > 0.0 { 1i64 } else { -1 };
        let next = |c: usize, lo: f64, o: f64, d: f64| {
            if d.abs() < 1e-12 {
                (f64::INFINITY, f64::INFINITY)
            } else {
                let edge = lo + (c as f64 + if d > 0.0 { 1.0 } else { 0.0 }) * CELL_MM;
                ((edge - o) / d, CELL_MM / d.abs())
            }
        };
        let (mut tx, dtx) = next(cx, self.origin.0, origin.x, dir.x);
        let (mut ty, dty) = next(cy, self.origin.1, origin.y, dir.y);
        let mut entered = t0;
        loop {
            let at = cy * self.columns + cx;
            // A ray climbing past everything in this cell meets none of it here.
            let above = dir.z > 0.0 && origin.z + dir.z * entered > self.cell_top[at];
            if !above {
                for &i in &self.cells[at] {
                    let i = i as usize;
                    if visits.first(i) && visit(i) {
                        return true;
                    }
                }
            }
            entered = tx.min(ty);
            if tx.min(ty) > t1 {
                return false;
            }
            if tx < ty {
                let n = cx as i64 + step(dir.x);
                if n < 0 || n >= self.columns as i64 {
                    return false;
                }
                cx = n as usize;
                tx += dtx;
            } else {
                let n = cy as i64 + step(dir.y);
                if n < 0 || n >= self.rows as i64 {
                    return false;
                }
                cy = n as usize;
                ty += dty;
            }
        }
    }

    /// Whether the ray may pass through part `i`'s bounding sphere ahead of `origin`.
    fn near(&self, i: usize, origin: Vec3, dir: Vec3) -> bool {
        let (c, r) = self.spheres[i];
        let to = c - origin;
        let along = to.dot(dir);
        along > -r && to.dot(to) - along * along <= r * r
    }

    /// Whether the ray from `origin` along unit `dir` meets any part.
    pub fn blocked(&self, origin: Vec3, dir: Vec3, visits: &mut Visits) -> bool {
        self.walk(origin, dir, visits, |i| {
            self.near(i, origin, dir) && self.parts[i].cast(origin, dir).is_some()
        })
    }

    /// The first part the ray from `origin` along unit `dir` meets.
    pub fn first_hit(&self, origin: Vec3, dir: Vec3, visits: &mut Visits) -> Option<(usize, RayHit)> {
        let mut best: Option<(usize, RayHit)> = None;
        self.walk(origin, dir, visits, |i| {
            if self.near(i, origin, dir) {
                if let Some(hit) = self.parts[i].cast(origin, dir) {
                    if best.is_none_or(|(_, b)| hit.t < b.t) {
                        best = Some((i, hit));
                    }
                }
            }
            false
        });
        best
    }

    /// The part seen first looking straight down at table point `(x, y)`,
    /// with the height of its surface there; on equal heights the part
    /// dropped first, as the overhead renderer resolves them.
    pub fn top_at(&self, x: f64, y: f64) -> Option<(usize, f64)> {
        let cx = (x - self.origin.0) / CELL_MM;
        let cy = (y - self.origin.1) / CELL_MM;
        if cx < 0.0 || cy < 0.0 || cx >= self.columns as f64 || cy >= self.rows as f64 {
            return None;
        }
        let mut best: Option<(usize, f64)> = None;
        let mut cell: Vec<u32> = self.cells[cy as usize * self.columns + cx as usize].clone();
        cell.sort_unstable();
        for i in cell {
            let i = i as usize;
            if let Some(hit) = self.parts[i].hit_from_above(x, y) {
                if best.is_none_or(|(_, z)| hit.z > z) {
                    best = Some((i, hit.z));
                }
            }
        }
        best
    }
}

/// Per cell, the Chebyshev distance in cells to the nearest non-empty
/// cell (0 for one holding a part), at most [`CLEAR_CAP`].
fn clear_distances(cells: &[Vec<u32>], columns: usize, rows: usize) -> Vec<u8> {
    let mut clear: Vec<u8> = cells.iter().map(|c| if c.is_empty() { CLEAR_CAP } else { 0 }).collect();
    for _ in 0..CLEAR_CAP {
        let before = clear.clone();
        for y in 0..rows {
            for x in 0..columns {
                let mut best = before[y * columns + x];
                for ny in y.saturating_sub(1)..(y + 2).min(rows) {
                    for nx in x.saturating_sub(1)..(x + 2).min(columns) {
                        best = best.min(before[ny * columns + nx].saturating_add(1));
                    }
                }
                clear[y * columns + x] = best;
            }
        }
    }
    clear
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::parts::PartKind;
    use crate::scene::{Preset, Scene, SceneConfig};

    /// The grid gives the same answers as testing every part.
    #[test]
    fn grid_queries_agree_with_testing_every_part() {
        let scene = Scene::generate(SceneConfig::new(Preset::Overlap, 3));
        let occ = Occluders::new(&scene.parts);
        let mut visits = Visits::default();
        let mut checked = (0, 0);
        for k in 0..4000 {
            let f = f64::from(k);
            let origin = Vec3::new((f * 7.31) % 188.0, (f * 3.17) % 141.0, (f * 0.37) % 12.0);
            let elevation = 0.3 + (f * 0.013) % 1.2;
            let azimuth = f * 2.39;
            let dir =
                Vec3::new(elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(), elevation.sin());
            let brute = scene
                .parts
                .iter()
                .enumerate()
                .filter_map(|(i, p)| p.cast(origin, dir).map(|h| (i, h.t)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let grid = occ.first_hit(origin, dir, &mut visits).map(|(i, h)| (i, h.t));
            assert_eq!(grid, brute, "ray {k}");
            assert_eq!(occ.blocked(origin, dir, &mut visits), brute.is_some());
            checked.0 += usize::from(brute.is_some());
            checked.1 += 1;
            let down = scene
                .parts
                .iter()
                .enumerate()
                .filter_map(|(i, p)| p.hit_from_above(origin.x, origin.y).map(|h| (i, h.z)))
                .fold(
                    None,
                    |best: Option<(usize, f64)>, (i, z)| {
                        if best.is_none_or(|(_, b)| z > b) {
                            Some((i, z))
                        } else {
                            best
                        }
                    },
                );
            assert_eq!(occ.top_at(origin.x, origin.y), down);
        }
        assert!(checked.0 > 300 && checked.0 < checked.1, "{checked:?}: some rays hit, some miss");
    }

    #[test]
    fn a_ray_from_inside_the_bore_hits_the_far_wall_and_one_leaving_the_metal_nothing() {
        let nut =
            Part { kind: PartKind::M8_NUT, pose: Pose::new(Vec3::new(50.0, 50.0, 3.25), 0.0, 0.0, 0.0) };
        let across = nut.cast(Vec3::new(50.0, 50.0, 3.0), Vec3::new(1.0, 0.0, 0.0)).expect("the bore wall");
        assert!((across.t - 3.4).abs() < 1e-9);
        assert!(nut.cast(Vec3::new(55.0, 50.0, 3.0), Vec3::new(0.0, 0.0, 1.0)).is_none(), "inside the metal");
        assert!(nut.cast(Vec3::new(50.0, 50.0, 3.0), Vec3::new(0.0, 0.0, 1.0)).is_none(), "up the bore");
        assert!(nut.cast(Vec3::new(70.0, 50.0, 3.0), Vec3::new(1.0, 0.0, 0.0)).is_none(), "behind the ray");
    }
}
