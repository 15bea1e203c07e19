//! Errors from scene reading, each naming file, line and object where known.

use thiserror::Error;

/// A scene could not be read.
#[derive(Debug, Error)]
pub enum SceneError {
    /// Syntax or semantic problem at a known place.
    #[error("{loc}: {msg}")]
    At { loc: String, msg: String },
    /// A file could not be found or opened.
    #[error("cannot open {what} \"{path}\": {reason}")]
    Open { what: &'static str, path: String, reason: String },
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

impl SceneError {
    /// Error at a location.
    pub fn at(loc: impl std::fmt::Display, msg: impl Into<String>) -> Self {
        SceneError::At { loc: loc.to_string(), msg: msg.into() }
    }
}

/// Result alias for scene reading.
pub type Result<T> = std::result::Result<T, SceneError>;
