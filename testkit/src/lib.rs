//! Test equipment, not flight code: `relay`, a loopback UDP relay between a vehicle and the
//! companion that times each telemetry sample to its command and makes the link as bad as a
//! radio's. Used by the demo's `--lossy` run, the benchmarks, `experiment lossy` and the tests.

pub mod relay;
