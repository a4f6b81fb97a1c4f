//! Wind-aware weighted A* front end (docs/maths.md §5).
//!
//! Costs are in cell units: step = ‖Δidx‖ (1, √2, √3) plus the risk G(n') of
//! the entered cell; h = heuristic_weight · octile/3D-diagonal distance. Keeping
//! the step in cells (not metres) is what makes Table R3 come out right.

use nalgebra::Vector3;

use super::grid::{Cell, Grid};
use super::open_list::{Entry, OpenList};
use super::risk::Risk;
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
    pub(super) fn validate(&self) -> Result<(), String> {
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
/// No parent (the search's root).
const NONE: u32 = u32::MAX;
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
    /// The goal index and grid size of the last `plan_toward`, whose g and parents `reuse` reads.
    tree: Option<(usize, [usize; 3])>,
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
        self.tree = None;
        let expansions = self.search::<false>(grid, risk, s, t, (&start, &goal))?;
        let ti = grid.index(t).unwrap_or(0);
        let mut cells = self.parents_from(grid, ti);
        cells.reverse();
        Ok(self.path(grid, cells, start, goal, self.g[ti], expansions))
    }

    /// `plan` by a search rooted at the goal: it ends with the cost to the goal of every cell
    /// it closed, so a later query to the same goal from one of them (the vehicle flew on) is
    /// answered by `reuse` without searching, while the grid and the risk stay the same. The
    /// path's cost is the same as `plan`'s (with a heuristic weight of 1 both are optimal;
    /// above 1 both are within that factor of it); among equal-cost paths it may take another.
    pub fn plan_toward(
        &mut self,
        grid: &Grid,
        risk: &Risk,
        start: Vector3<f64>,
        goal: Vector3<f64>,
    ) -> Result<Path, String> {
        let (s, t) = self.check_query(grid, risk, &start, &goal)?;
        self.tree = None;
        let expansions = self.search::<true>(grid, risk, t, s, (&start, &goal))?;
        let (si, ti) = (grid.index(s).unwrap_or(0), grid.index(t).unwrap_or(0));
        self.tree = Some((ti, grid.dims()));
        let cells = self.parents_from(grid, si);
        Ok(self.path(grid, cells, start, goal, self.g[si], expansions))
    }

    /// The path to `goal` from `start` by the last `plan_toward` tree: read off it when the tree
    /// closed `start`'s cell (0 expansions), else by resuming that search toward `start`. Its
    /// closed cells keep their costs to the goal (any consistent heuristic leaves them so), and
    /// its open cells are re-ordered for the new start. `None` if that tree was for another goal
    /// cell or grid size. The caller keeps the grid and the risk the tree was searched on.
    pub fn reuse(
        &mut self,
        grid: &Grid,
        risk: &Risk,
        start: Vector3<f64>,
        goal: Vector3<f64>,
    ) -> Option<Result<Path, String>> {
        let (ti, dims) = self.tree?;
        if dims != grid.dims() || grid.cell_of(&goal).and_then(|c| grid.index(c)) != Some(ti) {
            return None;
        }
        Some(self.resume(grid, risk, start, goal))
    }

    fn resume(&mut self, grid: &Grid, risk: &Risk, start: Vector3<f64>, goal: Vector3<f64>) -> Result<Path, String> {
        let (s, _) = self.check_query(grid, risk, &start, &goal)?;
        let si = grid.index(s).unwrap_or(0);
        let expansions = if self.state[si] == CLOSED {
            0
        } else {
            self.reorder_open(grid, s);
            self.expand::<true>(grid, risk, s, (&start, &goal))?
        };
        let cells = self.parents_from(grid, si);
        Ok(self.path(grid, cells, start, goal, self.g[si], expansions))
    }

    /// Rebuilds the open list from the open cells with f = g + w·h toward `target`.
    fn reorder_open(&mut self, grid: &Grid, target: Cell) {
        let hw = self.params.heuristic_weight;
        self.open_list.clear();
        for (i, _) in self.state.iter().enumerate().filter(|(_, s)| **s == OPEN) {
            let g = self.g[i];
            self.open_list.push(Entry {
                f: g + diagonal(grid.cell(i), target) * hw,
                g,
                idx: i as u32,
            });
        }
    }

    /// Drops the `plan_toward` tree: its grid or risk changed.
    pub fn forget_tree(&mut self) {
        self.tree = None;
    }

    /// Searches from `root` until `target` is closed and returns the expansions. Forward
    /// (`BACKWARD` false) g is the cost from the root and a step costs its length plus the
    /// risk of the cell entered; backward, g is the cost to the root and a step into the
    /// expanded cell pays that cell's risk, so both sum the same costs along a path.
    fn search<const BACKWARD: bool>(
        &mut self,
        grid: &Grid,
        risk: &Risk,
        root: Cell,
        target: Cell,
        names: (&Vector3<f64>, &Vector3<f64>),
    ) -> Result<usize, String> {
        self.start_search(grid);
        let ri = grid.index(root).unwrap_or(0);
        (self.state[ri], self.g[ri], self.parent[ri]) = (OPEN, 0.0, NONE);
        self.open_list.push(Entry {
            f: diagonal(root, target) * self.params.heuristic_weight,
            g: 0.0,
            idx: ri as u32,
        });
        self.expand::<BACKWARD>(grid, risk, target, names)
    }

    /// Expands the open list in order until `target` is closed; returns the expansions.
    fn expand<const BACKWARD: bool>(
        &mut self,
        grid: &Grid,
        risk: &Risk,
        target: Cell,
        (start, goal): (&Vector3<f64>, &Vector3<f64>),
    ) -> Result<usize, String> {
        let [nx, ny, nz] = grid.dims();
        let nbrs = neighbours(grid.dims());
        let (cost, hw) = (&risk.cost, self.params.heuristic_weight);
        let ti = grid.index(target).unwrap_or(0);
        let (state, g, parent) = (&mut self.state, &mut self.g, &mut self.parent);
        let cells = CellOf::new(grid.dims());
        let mut expansions = 0usize;
        // An entry is live while its cell is open with exactly the g it was pushed with.
        while let Some(Entry { idx, .. }) = self
            .open_list
            .pop(|e| state[e.idx as usize] == OPEN && g[e.idx as usize] == e.g)
        {
            let u = idx as usize;
            if state[u] == CLOSED {
                continue; // duplicate pushed after the bucket was loaded
            }
            state[u] = CLOSED;
            if u == ti {
                return Ok(expansions);
            }
            expansions += 1;
            let gu = g[u] + if BACKWARD { cost[u] } else { 0.0 };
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
                let ng = gu + step + if BACKWARD { 0.0 } else { cost[v] };
                if sv == UNSEEN || ng < g[v] {
                    (state[v], g[v], parent[v]) = (OPEN, ng, idx);
                    let h = diagonal([i as usize, j as usize, k as usize], target);
                    self.open_list.push(Entry {
                        f: ng + h * hw,
                        g: ng,
                        idx: v as u32,
                    });
                }
            }
        }
        Err(format!(
            "goal {} m is unreachable from start {} m ({expansions} cells expanded)",
            fmt_p(goal),
            fmt_p(start)
        ))
    }

    /// The `Path` of `cells` (start first), their centres, its cost and the expansions.
    fn path(
        &self,
        grid: &Grid,
        cells: Vec<Cell>,
        start: Vector3<f64>,
        goal: Vector3<f64>,
        cost: f64,
        expansions: usize,
    ) -> Path {
        let positions = cells.iter().map(|&c| grid.center(c)).collect();
        Path {
            cells,
            positions,
            start,
            goal,
            cost,
            expansions,
        }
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

    /// The cells from index `from` along the parents to the search's root; at most one per
    /// grid cell.
    fn parents_from(&self, grid: &Grid, from: usize) -> Vec<Cell> {
        let (parent, n) = (&self.parent, grid.len());
        let mut cells = vec![grid.cell(from)];
        let mut cur = from;
        while parent[cur] != NONE && cells.len() <= n {
            cur = parent[cur] as usize;
            cells.push(grid.cell(cur));
        }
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
