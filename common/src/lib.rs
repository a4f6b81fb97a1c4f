//! What the Wind-Driver companion and its simulator both need, and nothing else: the TOML loader
//! with one-line errors (`config_file`), the world-file format and its collision geometry
//! (`world`), the frame conventions (`frames`), MAVLink framing helpers (`framing`) and the
//! binaries' command-line start: one-line errors and the log (`cli`).
//! No I/O beyond reading a named file, no clock, no runtime.

pub mod cli;
pub mod config_file;
pub mod frames;
pub mod framing;
pub mod world;
