//! The wind's risk layer of the W-A* front end (docs/maths.md §5, Eq. 17): per free cell, a
//! cost for lying within the wind's band of an obstacle on the same grid line.

use super::grid::Grid;
use super::wastar::WaStarParams;

/// No obstacle within the band.
const NONE: u32 = u32::MAX;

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

/// What of the wind the risk layer depends on, per horizontal axis: the side the wind blows
/// toward (−1, 0 for no band, +1) and the band's extents `(α₊, α₋)`. Two winds with the same
/// bands give the same costs on the same grid (`Risk::compute` reads nothing else of the wind),
/// so a replan whose wind estimate moved within them reuses the layer and the search.
pub type Bands = [(i8, i64, i64); 2];

/// The bands of `wind_xy` (m/s along the grid's x and y); non-finite winds have none.
pub fn bands(wind_xy: [f64; 2]) -> Bands {
    wind_xy.map(|v| {
        let (ap, am) = alpha_extents(v);
        if v == 0.0 || (ap == 0 && am == 0) {
            (0, 0, 0)
        } else {
            (if v > 0.0 { 1 } else { -1 }, ap, am)
        }
    })
}

/// Per-cell risk G (cells of cost), computed from the grid and the wind.
/// Buffers are kept between calls.
#[derive(Clone, Debug, Default)]
pub struct Risk {
    pub(super) cost: Vec<f64>,
    pub(super) dims: [usize; 3],
    near: Vec<u32>,
    last: Vec<u32>,
}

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
        for (axis, (side, ap, am)) in bands(wind_xy).into_iter().enumerate() {
            if side == 0 {
                continue;
            }
            let n = dims[axis];
            let clamp = |x: i64| x.unsigned_abs().min(n as u64) as u32;
            // For v > 0 (toward +index) an obstacle at a lower index is upwind,
            // so the cell is in its lee band; one at a higher index is downwind,
            // so the cell is windward of it (α > 0). v < 0 mirrors this.
            let (lim_prev, lim_next) = if side > 0 {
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
