//! The front end (docs/maths.md §5): the inflated occupancy grid (`grid`, a 2D layer or 3D, buffers reused
//! across replans) and the W-A* search over it with the wind's risk band (`wastar`, its queue in
//! `open_list`), pruned to a short waypoint list for the back end.

pub mod grid;
mod open_list;
pub mod wastar;
