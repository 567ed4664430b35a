//! The `etiquette` multi-call binary.
//!
//! `cargo run` builds only the package that owns a binary, so every process
//! of a run is this one binary: the launcher spawns `current_exe()` with the
//! `world` and `agent` subcommands, and each vehicle is still its own OS
//! process (DESIGN.md, "One binary, many processes").
//!
//! Modules:
//! - [`cli`]: the command line, parsed once into typed options.
//! - [`bus`]: bus arguments to a `zenoh::Config`, in one place.
//! - [`run`]: `etiquette run`, the launcher.
//! - [`summary`]: merging the run record into `summary.json`.
//! - [`agreement`]: agreement per tick, from the agents' audits.
//! - [`outcome`]: how a run ended, in words and as an exit code.
//! - [`solve`]: `etiquette solve`, the least-action order of one snapshot.
//! - [`report`]: `etiquette report`, a run or a sweep as one HTML page.
//! - [`mcap_export`]: a run record as an MCAP file for Foxglove.

pub mod agreement;
pub mod bus;
pub mod cli;
pub mod mcap_export;
pub mod outcome;
pub mod report;
pub mod run;
pub mod security;
pub mod solve;
pub mod summary;
pub mod sweep;

pub use cli::main_entry;
