//! Wind-Driver: a MAVLink offboard companion that flies quadrotors precisely in strong wind.
//!
//! The simulator it is tested against lives in the `wind-driver-sitl` crate (`wind_sitl`).

pub use wind_sitl as sitl;
