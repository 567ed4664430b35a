//! Why a scenario was rejected ([`ScenarioError`]).

use std::fmt;

use crate::road::RoadError;

/// Why a scenario was rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum ScenarioError {
    /// The file could not be read.
    Io {
        /// The path, as given.
        path: String,
        /// The kind of the operating system's error.
        kind: std::io::ErrorKind,
        /// The operating system's message.
        message: String,
    },
    /// The text is not TOML (or JSON), or has unknown, missing or mistyped
    /// fields. The message is the parser's and includes the line and column.
    Parse {
        /// The file (or other source) the text came from.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// A field is out of its allowed range.
    Field {
        /// The file (or other source) the scenario came from.
        origin: String,
        /// Path of the field, such as `flows[1].rate_veh_h`.
        field: String,
        /// The value as read.
        value: String,
        /// The allowed range or values.
        allowed: String,
    },
    /// The network template rejected its dimensions.
    Network {
        /// The file (or other source) the scenario came from.
        origin: String,
        /// The road module's error.
        source: RoadError,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, message, .. } => write!(f, "{path}: cannot read: {message}"),
            Self::Parse { origin, message } => write!(f, "{origin}: {}", message.trim_end()),
            Self::Field {
                origin,
                field,
                value,
                allowed,
            } => write!(
                f,
                "{origin}: {field} = {value} is out of range: allowed {allowed}"
            ),
            Self::Network { origin, source } => write!(f, "{origin}: network: {source}"),
        }
    }
}

impl std::error::Error for ScenarioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Network { source, .. } => Some(source),
            _ => None,
        }
    }
}
