//! One error type for the whole crate. Every message names the file, field or
//! device it concerns and says what was expected, so the CLI can print it as a
//! single line.

use std::path::{Path, PathBuf};

/// Crate-wide result alias.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in scage, grouped by where it comes from.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No usable GPU adapter (hardware or software) could be found.
    #[error(
        "no GPU adapter found ({details}). scage needs a Vulkan (or GL) driver; on Debian/Ubuntu \
         install the software Vulkan driver with `apt-get install mesa-vulkan-drivers libvulkan1`, \
         or your GPU vendor's driver"
    )]
    NoAdapter { details: String },

    /// The user asked for an adapter by name and none matched.
    #[error(
        "no GPU adapter matches {wanted:?} (set by {source_of_choice}); available: {available}"
    )]
    AdapterNotFound {
        wanted: String,
        source_of_choice: String,
        available: String,
    },

    /// Creating the device, compiling a pipeline or running a kernel failed.
    #[error("GPU error in {context}: {message}")]
    Gpu { context: String, message: String },

    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A mesh file exists but its content is unusable.
    #[error("{}: {problem}", path.display())]
    Mesh { path: PathBuf, problem: String },

    /// A file's content could not be encoded or decoded by the library that
    /// reads it (JSON, PNG, Burn records); the library's error is the source.
    #[error("{origin}: {what}: {source}")]
    Decode {
        origin: String,
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },

    /// An argument, config field or scene parameter is out of range or malformed.
    #[error("{field}: {problem}")]
    Invalid { field: String, problem: String },
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// Shorthand for [`Error::Mesh`].
    pub fn mesh(path: impl AsRef<Path>, problem: impl Into<String>) -> Self {
        Error::Mesh {
            path: path.as_ref().to_path_buf(),
            problem: problem.into(),
        }
    }

    /// Shorthand for [`Error::Gpu`].
    pub fn gpu(context: impl Into<String>, message: impl std::fmt::Display) -> Self {
        Error::Gpu {
            context: context.into(),
            message: message.to_string(),
        }
    }

    /// Shorthand for [`Error::Decode`]: `what` failed on `origin` because of `source`.
    pub fn decode(
        origin: impl std::fmt::Display,
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Error::Decode {
            origin: origin.to_string(),
            what: what.into(),
            source: Box::new(source),
        }
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
}
