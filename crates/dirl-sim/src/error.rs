//! The one error type of the simulator core. Every fallible public function returns it, so
//! the binding crate can turn each into a Python exception that names the problem.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum SimError {
    /// A track file or name that could not be read or understood.
    #[error("track {source_name}: {message}")]
    Track { source_name: String, message: String },
    /// A bad argument (unknown reward name, num_envs < 1, wrong action count, ...).
    #[error("{0}")]
    InvalidArgument(String),
}

impl SimError {
    pub fn track(source_name: impl Into<String>, message: impl Into<String>) -> Self {
        SimError::Track { source_name: source_name.into(), message: message.into() }
    }
    pub fn invalid(message: impl Into<String>) -> Self {
        SimError::InvalidArgument(message.into())
    }
}

pub type Result<T> = std::result::Result<T, SimError>;
