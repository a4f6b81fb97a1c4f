//! Occupancy grid over the planning bounds: one horizontal layer (2D) or a
//! volume (3D). Cell (i, j, k) has its centre at `min + (idx + 0.5)·res`; only
//! cells lying wholly inside the bounds exist (a partial strip at the max side
//! is dropped). Linear index = (i·ny + j)·nz + k, so index order equals
//! lexicographic (i, j, k) order, which the search uses for deterministic ties.

use nalgebra::Vector3;

use crate::planning::obstacles::{ObstacleMap, fmt_p};

/// Default cell size (docs/maths.md §5.1).
pub const DEFAULT_RESOLUTION_M: f64 = 0.1;
/// Upper limit on the cell count; the search keeps ~25 bytes per cell.
pub const MAX_CELLS: usize = 100_000_000;

/// Grid cell coordinates `[i, j, k]` (k = 0 in a 2D grid).
pub type Cell = [usize; 3];

#[derive(Clone, Debug)]
pub struct Grid {
    min: Vector3<f64>,
    res: f64,
    dims: [usize; 3],
    /// `Some(z)` for a single layer at height z.
    layer_z: Option<f64>,
    occ: Vec<bool>,
}

impl Grid {
    /// Rasterises `map`: a cell is occupied when its centre's signed distance
    /// to some obstacle is ≤ `inflate_m` (so with 0 a centre exactly on a face
    /// counts as occupied). `layer_z = Some(z)` gives a 2D grid at height z.
    pub fn build(map: &ObstacleMap, res: f64, inflate_m: f64, layer_z: Option<f64>) -> Result<Self, String> {
        let mut g = Grid {
            min: Vector3::zeros(),
            res,
            dims: [0; 3],
            layer_z,
            occ: Vec::new(),
        };
        g.rebuild(map, inflate_m)?;
        Ok(g)
    }

    /// Re-rasterises with a new map (same resolution and layer), reusing the
    /// occupancy buffer.
    pub fn rebuild(&mut self, map: &ObstacleMap, inflate_m: f64) -> Result<(), String> {
        let res = self.res;
        if !(res.is_finite() && res > 0.0) {
            return Err(format!("grid resolution {res} m must be finite and > 0"));
        }
        if !(inflate_m.is_finite() && inflate_m >= 0.0) {
            return Err(format!("inflation {inflate_m} m must be finite and >= 0"));
        }
        let (lo, hi) = map.bounds();
        let mut dims = [1usize; 3];
        let axes = if self.layer_z.is_some() { 2 } else { 3 };
        for a in 0..axes {
            let n = ((hi[a] - lo[a]) / res + 1e-9).floor();
            if n < 1.0 {
                return Err(format!("bounds are smaller than one {res:.2} m cell along axis {a}"));
            }
            dims[a] = if n > MAX_CELLS as f64 {
                MAX_CELLS + 1
            } else {
                n as usize
            };
        }
        let total = dims
            .iter()
            .try_fold(1usize, |acc, &n| acc.checked_mul(n))
            .unwrap_or(usize::MAX);
        if total > MAX_CELLS {
            return Err(format!("grid of {dims:?} cells exceeds the limit of {MAX_CELLS} cells"));
        }
        let mut min = lo;
        if let Some(z) = self.layer_z {
            if !(z >= lo.z && z <= hi.z) {
                return Err(format!(
                    "layer z = {z:.2} m is outside the bounds {:.2}..{:.2} m",
                    lo.z, hi.z
                ));
            }
            // Centre the single layer on z.
            min.z = z - 0.5 * res;
        }
        self.min = min;
        self.dims = dims;
        self.occ.clear();
        self.occ.resize(total, false);
        for shape in map.shapes() {
            self.stamp(|p| shape.signed_distance(p) <= inflate_m, shape.aabb(), inflate_m);
        }
        Ok(())
    }

    /// Builds a grid from a raw occupancy array (length nx·ny·nz, index order
    /// as above). `nz = 1` makes a 2D grid whose layer is centred at `min.z + res/2`.
    pub fn from_occupancy(min: Vector3<f64>, res: f64, dims: [usize; 3], occ: Vec<bool>) -> Result<Self, String> {
        if !(res.is_finite() && res > 0.0 && min.iter().all(|c| c.is_finite())) {
            return Err("grid origin and resolution must be finite, resolution > 0".into());
        }
        let total = dims
            .iter()
            .try_fold(1usize, |acc, &n| acc.checked_mul(n))
            .unwrap_or(usize::MAX);
        if dims.contains(&0) || total > MAX_CELLS || occ.len() != total {
            return Err(format!(
                "occupancy has {} cells but dims {dims:?} need {total}",
                occ.len()
            ));
        }
        let layer_z = (dims[2] == 1).then_some(min.z + 0.5 * res);
        Ok(Grid {
            min,
            res,
            dims,
            layer_z,
            occ,
        })
    }

    /// Marks the cells within the inflated box `aabb` for which `hit(centre)`.
    fn stamp(&mut self, hit: impl Fn(&Vector3<f64>) -> bool, aabb: (Vector3<f64>, Vector3<f64>), grow: f64) {
        let mut range = [(0usize, 0usize); 3];
        for (a, r) in range.iter_mut().enumerate() {
            if a == 2 && self.layer_z.is_some() {
                *r = (0, 1);
                continue;
            }
            // One spare cell each side absorbs rounding; `hit` decides exactly.
            let lo = ((aabb.0[a] - grow - self.min[a]) / self.res - 0.5).floor() - 1.0;
            let hi = ((aabb.1[a] + grow - self.min[a]) / self.res - 0.5).ceil() + 2.0;
            let n = self.dims[a] as f64;
            *r = (lo.clamp(0.0, n) as usize, hi.clamp(0.0, n) as usize);
        }
        let [_, ny, nz] = self.dims;
        for i in range[0].0..range[0].1 {
            for j in range[1].0..range[1].1 {
                for k in range[2].0..range[2].1 {
                    let idx = (i * ny + j) * nz + k;
                    if !self.occ[idx] && hit(&self.center([i, j, k])) {
                        self.occ[idx] = true;
                    }
                }
            }
        }
    }

    /// `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    pub fn res(&self) -> f64 {
        self.res
    }

    /// True for a single-layer grid.
    pub fn is_2d(&self) -> bool {
        self.dims[2] == 1
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.occ.len()
    }

    pub fn is_empty(&self) -> bool {
        self.occ.is_empty()
    }

    /// Corners `(min, max)` of the region covered by cells.
    pub fn extent(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = Vector3::new(self.dims[0] as f64, self.dims[1] as f64, self.dims[2] as f64);
        (self.min, self.min + n * self.res)
    }

    /// Occupancy flags in linear-index order.
    pub fn occupancy(&self) -> &[bool] {
        &self.occ
    }

    /// Linear index of a cell, `None` if it does not exist.
    pub fn index(&self, c: Cell) -> Option<usize> {
        let [nx, ny, nz] = self.dims;
        (c[0] < nx && c[1] < ny && c[2] < nz).then(|| (c[0] * ny + c[1]) * nz + c[2])
    }

    /// Cell of a linear index (caller keeps `idx < len()`).
    pub fn cell(&self, idx: usize) -> Cell {
        let [_, ny, nz] = self.dims;
        [idx / (ny * nz), (idx / nz) % ny, idx % nz]
    }

    /// Cell containing `p`; a 2D grid ignores `p.z`. Points on the max face
    /// belong to the last cell.
    pub fn cell_of(&self, p: &Vector3<f64>) -> Option<Cell> {
        let mut c = [0usize; 3];
        let axes = if self.is_2d() { 2 } else { 3 };
        for a in 0..axes {
            let f = (p[a] - self.min[a]) / self.res;
            let n = self.dims[a] as f64;
            if !(f >= 0.0 && f <= n) {
                return None; // also rejects NaN
            }
            c[a] = (f.floor() as usize).min(self.dims[a] - 1);
        }
        Some(c)
    }

    /// Centre of a cell (the layer height for a 2D grid).
    pub fn center(&self, c: Cell) -> Vector3<f64> {
        let f = |a: usize| self.min[a] + (c[a] as f64 + 0.5) * self.res;
        Vector3::new(f(0), f(1), f(2))
    }

    /// True if the cell exists and is free.
    pub fn is_free(&self, c: Cell) -> bool {
        self.index(c).is_some_and(|i| !self.occ[i])
    }

    /// True if the straight segment a→b neither enters nor touches an occupied
    /// cell (closed cells, 1e-9-cell tolerance) and stays on the grid.
    /// Conservative on purpose: shortcuts never graze obstacle corners.
    pub fn segment_clear(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let (Some(_), Some(_)) = (self.cell_of(a), self.cell_of(b)) else {
            return false;
        };
        let axes = if self.is_2d() { 2 } else { 3 };
        // Work in cell units; z is flat in 2D.
        let to_cell = |p: &Vector3<f64>| {
            let mut q = (p - self.min) / self.res;
            if axes == 2 {
                q.z = 0.5;
            }
            q
        };
        let (ca, cb) = (to_cell(a), to_cell(b));
        let d = cb - ca;
        // Samples ≤ 0.5 cell apart: every touched cell is a neighbour of the
        // cell of some sample, so checking 3^axes neighbours is exhaustive.
        let steps = (d.amax() * 2.0).ceil().max(1.0) as usize;
        let hi = |a: usize| self.dims[a] as i64 - 1;
        for s in 0..=steps {
            let p = ca + d * (s as f64 / steps as f64);
            let base = [p.x.floor() as i64, p.y.floor() as i64, p.z.floor() as i64];
            for di in -1..=1i64 {
                for dj in -1..=1i64 {
                    for dk in -1..=1i64 {
                        let c = [base[0] + di, base[1] + dj, base[2] + dk];
                        if (0..3).any(|a| c[a] < 0 || c[a] > hi(a)) {
                            continue;
                        }
                        let cu = [c[0] as usize, c[1] as usize, c[2] as usize];
                        if self.is_free(cu) {
                            continue;
                        }
                        let lo = Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64);
                        if segment_hits_box(&ca, &d, &lo, 1e-9) {
                            return false;
                        }
                    }
                }
            }
        }
        true
    }
}

/// Slab test: does `o + t·d`, t∈[0,1], meet the unit box at `lo` grown by eps?
fn segment_hits_box(o: &Vector3<f64>, d: &Vector3<f64>, lo: &Vector3<f64>, eps: f64) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for a in 0..3 {
        let (bmin, bmax) = (lo[a] - eps, lo[a] + 1.0 + eps);
        if d[a].abs() < 1e-15 {
            if o[a] < bmin || o[a] > bmax {
                return false;
            }
        } else {
            let (mut ta, mut tb) = ((bmin - o[a]) / d[a], (bmax - o[a]) / d[a]);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

impl std::fmt::Display for Grid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (lo, hi) = self.extent();
        write!(
            f,
            "{:?} cells of {:.2} m over {} .. {}",
            self.dims,
            self.res,
            fmt_p(&lo),
            fmt_p(&hi)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::obstacles::Shape;

    fn r3_map(dims: (f64, f64)) -> ObstacleMap {
        crate::cmd::planner_scenarios::r3_box_map(dims.0, dims.1)
    }

    #[test]
    fn r3_occupancy_matches_oracle_build_map() {
        // wastar.py: x cells 40..60, y cells 35..65 for the 2 m × 3 m box.
        let g = Grid::build(&r3_map((2.0, 3.0)), 0.1, 0.0, Some(0.0)).unwrap();
        assert_eq!(g.dims(), [100, 100, 1]);
        for i in 0..100 {
            for j in 0..100 {
                let expect = (40..60).contains(&i) && (35..65).contains(&j);
                assert_eq!(!g.is_free([i, j, 0]), expect, "cell {i},{j}");
            }
        }
        assert_eq!(g.cell_of(&Vector3::new(2.0, 4.0, 7.0)), Some([20, 40, 0]));
        assert_eq!(g.cell_of(&Vector3::new(10.0, 10.0, 0.0)), Some([99, 99, 0]));
        assert_eq!(g.cell_of(&Vector3::new(-0.01, 1.0, 0.0)), None);
        assert_eq!(g.cell_of(&Vector3::new(f64::NAN, 1.0, 0.0)), None);
        assert!((g.center([20, 40, 0]) - Vector3::new(2.05, 4.05, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn inflation_matches_exact_distance_3d() {
        let shapes = vec![
            Shape::Cylinder {
                center_xy: [1.0, 1.2],
                radius: 0.3,
                z_min: -2.0,
                z_max: -0.5,
            },
            Shape::Box {
                center: Vector3::new(2.2, 0.8, -1.0),
                half: Vector3::new(0.2, 0.4, 0.3),
            },
        ];
        let b = Some((Vector3::new(0.0, 0.0, -2.5), Vector3::new(3.0, 2.0, 0.0)));
        let map = ObstacleMap::new(shapes, b, 0.0).unwrap();
        let mut g = Grid::build(&map, 0.1, 0.25, None).unwrap();
        assert_eq!(g.dims(), [30, 20, 25]);
        let check = |g: &Grid, infl: f64| {
            for idx in 0..g.len() {
                let c = g.cell(idx);
                assert_eq!(g.index(c), Some(idx));
                let d = map.distance(&g.center(c));
                // Parry and the analytic form may differ by an ulp on the boundary.
                if (d - infl).abs() > 1e-9 {
                    assert_eq!(!g.is_free(c), d <= infl, "cell {c:?} d={d}");
                }
            }
        };
        check(&g, 0.25);
        g.rebuild(&map, 0.0).unwrap();
        check(&g, 0.0);
    }

    #[test]
    fn build_errors() {
        let map = r3_map((2.0, 3.0));
        assert!(Grid::build(&map, 0.0, 0.0, None).unwrap_err().contains("resolution"));
        assert!(Grid::build(&map, 0.1, -1.0, None).unwrap_err().contains("inflation"));
        assert!(Grid::build(&map, 0.1, 0.0, Some(3.0)).unwrap_err().contains("layer"));
        assert!(Grid::build(&map, 1e-6, 0.0, None).unwrap_err().contains("limit"));
        assert!(
            Grid::build(&map, 20.0, 0.0, None)
                .unwrap_err()
                .contains("smaller than one")
        );
        assert!(Grid::from_occupancy(Vector3::zeros(), 0.1, [2, 2, 1], vec![false; 3]).is_err());
    }

    #[test]
    fn segment_clearance() {
        let g = Grid::build(&r3_map((2.0, 3.0)), 0.1, 0.0, Some(0.0)).unwrap();
        let p = |x, y| Vector3::new(x, y, 0.0);
        assert!(g.segment_clear(&p(2.0, 2.0), &p(8.0, 3.0)));
        assert!(!g.segment_clear(&p(2.0, 4.0), &p(8.0, 5.0)));
        // Grazing the box corner (4, 3.5) exactly counts as blocked.
        assert!(!g.segment_clear(&p(3.0, 4.5), &p(5.0, 2.5)));
        assert!(g.segment_clear(&p(3.0, 4.4), &p(5.0, 2.4)));
        assert!(!g.segment_clear(&p(2.0, 2.0), &p(12.0, 2.0)));
    }

    #[test]
    fn pillar_grid_builds_fast() {
        let shapes = (0..60)
            .map(|i| Shape::Cylinder {
                center_xy: [1.0 + (i % 8) as f64 * 2.3, 1.0 + (i / 8) as f64 * 2.3],
                radius: 0.3,
                z_min: 0.0,
                z_max: 5.0,
            })
            .collect();
        let b = Some((Vector3::zeros(), Vector3::new(20.0, 20.0, 5.0)));
        let map = ObstacleMap::new(shapes, b, 0.0).unwrap();
        // Its build time is the bench's (`wastar_3d`), not a timed test's.
        let g = Grid::build(&map, 0.1, 0.3, None).unwrap();
        assert_eq!(g.len(), 200 * 200 * 50);
        assert!(g.occupancy().iter().any(|&o| o));
    }
}
