//! How a run ended, in words and as an exit code.
//!
//! Safety first, then liveness, then agreement: a run is judged by the
//! worst thing that happened in it.

use serde::Serialize;

/// The outcome of a run. Each has its own words in the verdict and its own
/// exit code (`README.md`, `ARCHITECTURE.md`, "Exit codes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Safe, every vehicle left, the agents agreed at every tick. Exit 0.
    Ok,
    /// A separation violation. Exit 1.
    Unsafe,
    /// Traffic stood still (a standstill, or no progress for a long time)
    /// and vehicles never left. Exit 3.
    Stuck,
    /// Traffic flowed to the end, but vehicles were still queued when the
    /// drain ended: demand exceeds capacity. Exit 4.
    Saturated,
    /// Vehicles were lost (their agent died) or blocked behind a lost one.
    /// Exit 5.
    Lost,
    /// Safe and live, but agents disagreed at some tick (pairwise
    /// agreement below 1). Exit 6.
    Disagreed,
}

impl Outcome {
    /// The process exit code.
    pub fn exit_code(self) -> u8 {
        match self {
            Self::Ok => 0,
            Self::Unsafe => 1,
            Self::Stuck => 3,
            Self::Saturated => 4,
            Self::Lost => 5,
            Self::Disagreed => 6,
        }
    }
}
