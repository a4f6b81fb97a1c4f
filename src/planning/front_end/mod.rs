//! The front end (docs/maths.md §5): the inflated occupancy grid (`grid`, a 2D layer or 3D, buffers reused
//! across replans), the wind's risk layer on it (`risk`) and the W-A* search over both (`wastar`,
//! its queue in `open_list`), pruned to a short waypoint list for the back end.

pub mod grid;
mod open_list;
pub mod risk;
pub mod wastar;
