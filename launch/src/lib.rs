//! The `etiquette` multi-call binary.
//!
//! `cargo run` builds only the package that owns a binary, so every process
//! of a run is this one binary: the launcher spawns `current_exe()` with the
//! `world` and `agent` subcommands, and each vehicle is still its own OS
//! process (DESIGN.md, "One binary, many processes").
//!
//! Modules:
//! - [`cli`]: the command line, parsed once into typed options.
//! - [`solve`]: `etiquette solve`, the least-action order of one snapshot.

pub mod cli;
pub mod solve;

pub use cli::main_entry;
