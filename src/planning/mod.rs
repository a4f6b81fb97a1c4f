//! Stage 3, where to fly: the wind-aware planner's home (W-A* front end over an occupancy grid,
//! optimising back end). Empty until the planner lands.
//!
//! Pure: may use `frames` and `estimation`; must not use `control`, `flight` or `cmd`.
