//! Wind-aware weighted A* front end (docs/maths.md §5).
//!
//! Costs are in cell units: step = ‖Δidx‖ (1, √2, √3) plus the risk G(n') of
//! the entered cell; h = heuristic_weight · octile/3D-diagonal distance. Keeping
//! the step in cells (not metres) is what makes Table R3 come out right.

use nalgebra::Vector3;

use super::grid::{Cell, Grid};
use super::open_list::{Entry, OpenList};
use crate::planning::obstacles::fmt_p;

/// Risk and heuristic parameters (Eq. 17). Defaults are the paper's experiment values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaStarParams {
    pub k5: f64,
    pub k6: f64,
    pub k7: f64,
    /// Heuristic weight ≥ 1; 1 gives an optimal search.
    pub heuristic_weight: f64,
}

impl Default for WaStarParams {
    fn default() -> Self {
        Self {
            k5: 5.0,
            k6: 0.001,
            k7: 25.0,
            heuristic_weight: 1.0 + 1e-4,
        }
    }
}

impl WaStarParams {
    fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if ok(self.k5)
            && ok(self.k6)
            && ok(self.k7)
            && self.heuristic_weight.is_finite()
            && self.heuristic_weight >= 1.0
        {
            Ok(())
        } else {
            Err(format!(
                "W-A* parameters must be finite with k5, k6, k7 >= 0 and heuristic_weight >= 1: {self:?}"
            ))
        }
    }
}

/// Risk-band extents `(α₊, α₋)` in cells for a wind component `v` (m/s):
/// α₊ = ⌈13|v|/8⌉ on the windward side, α₋ = −⌈3|v|/8⌉ on the lee side.
/// The 1e-9 keeps exact multiples (e.g. 8 m/s → 13) from rounding up.
pub fn alpha_extents(v: f64) -> (i64, i64) {
    let a = v.abs();
    if !a.is_finite() {
        return (0, 0);
    }
    // `as` saturates, so absurd winds just give "the whole line".
    (
        (13.0 * a / 8.0 - 1e-9).ceil().max(0.0) as i64,
        -((3.0 * a / 8.0 - 1e-9).ceil().max(0.0) as i64),
    )
}

/// Per-cell risk G (cells of cost), computed from the grid and the wind.
/// Buffers are kept between calls.
#[derive(Clone, Debug, Default)]
pub struct Risk {
    cost: Vec<f64>,
    dims: [usize; 3],
    near: Vec<u32>,
    last: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl Risk {
    pub fn new() -> Self {
        Self::default()
    }

    /// Arbitrary non-negative per-cell costs (e.g. another cost layer or tests).
    pub fn from_costs(grid: &Grid, cost: Vec<f64>) -> Result<Self, String> {
        if cost.len() != grid.len() || !cost.iter().all(|c| c.is_finite() && *c >= 0.0) {
            return Err(format!(
                "risk needs {} finite non-negative costs, got {}",
                grid.len(),
                cost.len()
            ));
        }
        Ok(Self {
            cost,
            dims: grid.dims(),
            ..Self::default()
        })
    }

    /// Fills G for `wind_xy = [v_x, v_y]` (m/s along the grid's x and y).
    /// For each horizontal axis a free cell gets k5·e^(−k6|α|)+k7, where |α| is
    /// its distance in cells to the nearest occupied cell on the same grid line
    /// that lies within the band: ≤ α₊ downwind of it (the cell is windward),
    /// or ≤ |α₋| upwind of it (the cell is on the lee side).
    pub fn compute(&mut self, grid: &Grid, wind_xy: [f64; 2], p: &WaStarParams) -> Result<(), String> {
        p.validate()?;
        if !wind_xy.iter().all(|v| v.is_finite()) {
            return Err(format!("wind ({:.2}, {:.2}) m/s is not finite", wind_xy[0], wind_xy[1]));
        }
        let dims = grid.dims();
        self.dims = dims;
        self.cost.clear();
        self.cost.resize(grid.len(), 0.0);
        let occ = grid.occupancy();
        for (axis, &v) in wind_xy.iter().enumerate() {
            let (ap, am) = alpha_extents(v);
            if v == 0.0 || (ap == 0 && am == 0) {
                continue;
            }
            let n = dims[axis];
            let clamp = |x: i64| x.unsigned_abs().min(n as u64) as u32;
            // For v > 0 (toward +index) an obstacle at a lower index is upwind,
            // so the cell is in its lee band; one at a higher index is downwind,
            // so the cell is windward of it (α > 0). v < 0 mirrors this.
            let (lim_prev, lim_next) = if v > 0.0 {
                (clamp(am), clamp(ap))
            } else {
                (clamp(ap), clamp(am))
            };
            let lim = lim_prev.max(lim_next) as usize;
            let table: Vec<f64> = (0..=lim).map(|d| p.k5 * (-p.k6 * d as f64).exp() + p.k7).collect();
            let stride: usize = dims[axis + 1..].iter().product();
            let outer: usize = dims[..axis].iter().product();
            self.near.resize(grid.len(), NONE);
            self.last.resize(stride, NONE);
            for o in 0..outer {
                let base = o * n * stride;
                // Forward: distance to the nearest occupied cell at a lower index.
                self.last.fill(NONE);
                for t in 0..n {
                    let row = base + t * stride;
                    for r in 0..stride {
                        if occ[row + r] {
                            self.last[r] = t as u32;
                        } else {
                            let d = if self.last[r] == NONE {
                                NONE
                            } else {
                                t as u32 - self.last[r]
                            };
                            self.near[row + r] = if d <= lim_prev { d } else { NONE };
                        }
                    }
                }
                // Backward: the same toward higher indices, then take the nearer.
                self.last.fill(NONE);
                for t in (0..n).rev() {
                    let row = base + t * stride;
                    for r in 0..stride {
                        if occ[row + r] {
                            self.last[r] = t as u32;
                            continue;
                        }
                        let mut d = self.near[row + r];
                        if self.last[r] != NONE && self.last[r] - t as u32 <= lim_next {
                            d = d.min(self.last[r] - t as u32);
                        }
                        if d != NONE {
                            self.cost[row + r] += table[d as usize];
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// G per cell in the grid's linear-index order.
    pub fn costs(&self) -> &[f64] {
        &self.cost
    }
}

/// A found path. `cells[0]`/`cells[last]` hold `start`/`goal`.
#[derive(Clone, Debug)]
pub struct Path {
    pub cells: Vec<Cell>,
    /// Cell centres of `cells`.
    pub positions: Vec<Vector3<f64>>,
    /// The requested endpoints (not snapped to cell centres).
    pub start: Vector3<f64>,
    pub goal: Vector3<f64>,
    /// g(goal) in cell units, risk included.
    pub cost: f64,
    /// Cells expanded (closed) by the search.
    pub expansions: usize,
}

/// A cell's place in the search, one byte a cell: the test that rejects a blocked or closed
/// neighbour, most of the 26, reads a 2 MB array that stays in cache, not the g values.
const UNSEEN: u8 = 0;
const OPEN: u8 = 1;
const CLOSED: u8 = 2;
const BLOCKED: u8 = 3;

/// Reusable W-A* search state: repeated queries on grids of the same size
/// allocate nothing grid-sized.
#[derive(Clone, Debug, Default)]
pub struct WaStar {
    pub params: WaStarParams,
    /// UNSEEN/OPEN/CLOSED/BLOCKED per cell, set from the occupancy at each query's start.
    state: Vec<u8>,
    /// g (cells of cost) and parent of every OPEN or CLOSED cell; stale elsewhere.
    g: Vec<f64>,
    parent: Vec<u32>,
    open_list: OpenList,
}

const SQRT2: f64 = std::f64::consts::SQRT_2;
const SQRT3: f64 = 1.732_050_807_568_877_2;

/// Diagonal distance in cells: (Σd) + (√2−2)·d_mid + (√3−√2−1)·d_min. In 2D
/// (d_min = 0) this is bit-for-bit the octile form (dx+dy)+(√2−2)·min.
fn diagonal(a: Cell, b: Cell) -> f64 {
    let d = |i: usize| a[i].abs_diff(b[i]);
    let (x, y, z) = (d(0), d(1), d(2));
    let lo = x.min(y).min(z);
    let hi = x.max(y).max(z);
    let mid = x + y + z - lo - hi;
    (x + y + z) as f64 + (SQRT2 - 2.0) * mid as f64 + (SQRT3 - SQRT2 - 1.0) * lo as f64
}

impl WaStar {
    pub fn new(params: WaStarParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Plans from `start` to `goal` (metres; a 2D grid ignores z).
    pub fn plan(&mut self, grid: &Grid, risk: &Risk, start: Vector3<f64>, goal: Vector3<f64>) -> Result<Path, String> {
        let (s, t) = self.check_query(grid, risk, &start, &goal)?;
        self.start_search(grid);

        let [nx, ny, nz] = grid.dims();
        let nbrs = neighbours(grid.dims());
        let (cost, hw) = (&risk.cost, self.params.heuristic_weight);
        let (si, ti) = (grid.index(s).unwrap_or(0), grid.index(t).unwrap_or(0));
        let (state, g, parent) = (&mut self.state, &mut self.g, &mut self.parent);
        (state[si], g[si], parent[si]) = (OPEN, 0.0, NONE);
        self.open_list.push(Entry {
            f: diagonal(s, t) * hw,
            g: 0.0,
            idx: si as u32,
        });
        let cells = CellOf::new(grid.dims());
        let mut expansions = 0usize;
        let mut found = false;
        // An entry is live while its cell is open with exactly the g it was pushed with.
        while let Some(Entry { idx, .. }) = self
            .open_list
            .pop(|e| state[e.idx as usize] == OPEN && g[e.idx as usize] == e.g)
        {
            let u = idx as usize;
            if state[u] == CLOSED {
                continue; // duplicate pushed after the bucket was loaded
            }
            if u == ti {
                found = true;
                break;
            }
            state[u] = CLOSED;
            expansions += 1;
            let gu = g[u];
            let c = cells.of(idx);
            // Interior cells skip the per-neighbour bounds test (2D has no z step).
            let at = |a: usize, n: usize| c[a] == 0 || c[a] + 1 >= n;
            let edge = at(0, nx) || at(1, ny) || (nz > 1 && at(2, nz));
            for &(di, dj, dk, step, off) in &nbrs {
                let (i, j, k) = (c[0] as i64 + di, c[1] as i64 + dj, c[2] as i64 + dk);
                if edge && (i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64) {
                    continue;
                }
                let v = (u as i64 + off) as usize;
                let sv = state[v];
                if sv >= CLOSED {
                    continue; // closed or blocked
                }
                let ng = gu + step + cost[v];
                if sv == UNSEEN || ng < g[v] {
                    (state[v], g[v], parent[v]) = (OPEN, ng, idx);
                    let h = diagonal([i as usize, j as usize, k as usize], t);
                    self.open_list.push(Entry {
                        f: ng + h * hw,
                        g: ng,
                        idx: v as u32,
                    });
                }
            }
        }
        if !found {
            return Err(format!(
                "goal {} m is unreachable from start {} m ({expansions} cells expanded)",
                fmt_p(&goal),
                fmt_p(&start)
            ));
        }
        let cells = self.trace_back(grid, t, ti);
        let positions = cells.iter().map(|&c| grid.center(c)).collect();
        Ok(Path {
            cells,
            positions,
            start,
            goal,
            cost: self.g[ti],
            expansions,
        })
    }

    /// Checks the parameters, that `risk` fits `grid`, and both endpoints: their free cells.
    fn check_query(
        &self,
        grid: &Grid,
        risk: &Risk,
        start: &Vector3<f64>,
        goal: &Vector3<f64>,
    ) -> Result<(Cell, Cell), String> {
        self.params.validate()?;
        if risk.dims != grid.dims() || risk.cost.len() != grid.len() {
            return Err(format!(
                "risk was computed for a {:?} grid, not this {:?} one",
                risk.dims,
                grid.dims()
            ));
        }
        let s = endpoint(grid, "start", start)?;
        let t = endpoint(grid, "goal", goal)?;
        Ok((s, t))
    }

    /// Starts a search on `grid`: every cell unseen or blocked, an empty open list. The g and
    /// parent buffers keep their (stale) values: a cell's are written when it is first opened.
    fn start_search(&mut self, grid: &Grid) {
        let n = grid.len();
        self.state.clear();
        self.state
            .extend(grid.occupancy().iter().map(|&o| if o { BLOCKED } else { UNSEEN }));
        self.g.resize(n, 0.0);
        self.parent.resize(n, NONE);
        self.open_list.clear();
    }

    /// The path's cells from the start to `t` (index `ti`), by its parents; at most one per
    /// grid cell.
    fn trace_back(&self, grid: &Grid, t: Cell, ti: usize) -> Vec<Cell> {
        let (parent, n) = (&self.parent, grid.len());
        let mut cells = vec![t];
        let mut cur = ti;
        while parent[cur] != NONE && cells.len() <= n {
            cur = parent[cur] as usize;
            cells.push(grid.cell(cur));
        }
        cells.reverse();
        cells
    }
}

/// A linear index's cell by multiplication instead of division (exact for 32-bit indices and
/// divisors: Lemire, Kaser and Kurz, "Faster remainder by direct computation", 2019); the
/// search takes a cell's coordinates once per expansion.
struct CellOf {
    plane: (u32, u64),
    row: (u32, u64),
}

impl CellOf {
    fn new([_, ny, nz]: [usize; 3]) -> Self {
        // Grids are at most MAX_CELLS < 2^32 cells, so both divisors fit in 32 bits.
        let magic = |d: usize| (d as u32, (u64::MAX / d as u64).wrapping_add(1));
        Self {
            plane: magic(ny * nz),
            row: magic(nz),
        }
    }

    fn of(&self, idx: u32) -> Cell {
        let div = |a: u32, (d, m): (u32, u64)| {
            let q = if d == 1 {
                a
            } else {
                ((m as u128 * a as u128) >> 64) as u32
            };
            (q, a - q * d)
        };
        let (i, rest) = div(idx, self.plane);
        let (j, k) = div(rest, self.row);
        [i as usize, j as usize, k as usize]
    }
}

/// The neighbour moves of a grid of `[_, ny, nz]` cells: (di, dj, dk, step length in cells,
/// linear-index offset); 8 in 2D (nz = 1), 26 in 3D.
fn neighbours([_, ny, nz]: [usize; 3]) -> Vec<(i64, i64, i64, f64, i64)> {
    let dz: &[i64] = if nz == 1 { &[0] } else { &[-1, 0, 1] };
    let mut nbrs = Vec::with_capacity(26);
    for di in -1..=1i64 {
        for dj in -1..=1i64 {
            for &dk in dz {
                if (di, dj, dk) != (0, 0, 0) {
                    let step = ((di * di + dj * dj + dk * dk) as f64).sqrt();
                    let off = (di * ny as i64 + dj) * nz as i64 + dk;
                    nbrs.push((di, dj, dk, step, off));
                }
            }
        }
    }
    nbrs
}

fn endpoint(grid: &Grid, what: &str, p: &Vector3<f64>) -> Result<Cell, String> {
    let c = grid
        .cell_of(p)
        .ok_or_else(|| format!("{what} {} m is outside the grid ({grid})", fmt_p(p)))?;
    if grid.is_free(c) {
        Ok(c)
    } else {
        Err(format!(
            "{what} {} m is inside an obstacle (inflated cell {c:?})",
            fmt_p(p)
        ))
    }
}

/// Shortens a path to a few waypoints by greedy line-of-sight on the grid:
/// a shortcut is taken only if it touches no occupied cell; otherwise the
/// original grid step is kept (which never enters an occupied cell's interior).
/// The first and last points are `path.start` and `path.goal`.
pub fn prune(grid: &Grid, path: &Path) -> Vec<Vector3<f64>> {
    let mut chain = Vec::with_capacity(path.positions.len() + 2);
    chain.push(path.start);
    chain.extend_from_slice(&path.positions);
    chain.push(path.goal);
    chain.dedup();
    let mut out = vec![chain[0]];
    let mut anchor = 0;
    while anchor + 1 < chain.len() {
        let mut next = anchor + 1;
        while next + 1 < chain.len() && grid.segment_clear(&chain[anchor], &chain[next + 1]) {
            next += 1;
        }
        out.push(chain[next]);
        anchor = next;
    }
    out
}

#[cfg(test)]
#[path = "wastar_tests.rs"]
mod tests;
