//! The one error type of `plf-eval`'s commands, by category, with exit codes.

use std::fmt::Display;

/// A boxed cause.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Result with the command [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What a command can fail on. The category decides the exit code ([`Error::exit_code`]); the
/// message says what and where, and the cause (`source`) why.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The command line asks for something malformed or refused: a specification, an option, a
    /// size, an output path that is an input.
    #[error("{message}")]
    Usage {
        /// What is wrong, naming the flag or value.
        message: String,
        /// The cause, if any.
        #[source]
        source: Option<BoxError>,
    },
    /// An input is invalid: a scene file, a dataset, a `.plf` or samples file, a matrix file,
    /// or data the fit refuses.
    #[error("{message}")]
    Input {
        /// What is wrong, naming the file, the point or the field.
        message: String,
        /// The cause, if any.
        #[source]
        source: Option<BoxError>,
    },
    /// The operating system refused to read or write a file.
    #[error("{message}")]
    Io {
        /// The operation and the file.
        message: String,
        /// The system's error.
        #[source]
        source: Option<BoxError>,
    },
}

impl Error {
    /// A usage error with no cause.
    pub fn usage(message: impl Display) -> Self {
        Self::Usage {
            message: message.to_string(),
            source: None,
        }
    }

    /// An input error with no cause.
    pub fn input(message: impl Display) -> Self {
        Self::Input {
            message: message.to_string(),
            source: None,
        }
    }

    fn usage_of(e: BoxError) -> Self {
        Self::Usage {
            message: e.to_string(),
            source: Some(e),
        }
    }

    fn input_of(e: BoxError) -> Self {
        Self::Input {
            message: e.to_string(),
            source: Some(e),
        }
    }

    fn io_of(e: BoxError) -> Self {
        Self::Io {
            message: e.to_string(),
            source: Some(e),
        }
    }

    /// The process exit code: 2 usage, 3 input, 4 I/O (1 is left to panics and clap's own).
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Usage { .. } => 2,
            Self::Input { .. } => 3,
            Self::Io { .. } => 4,
        }
    }

    /// The message with its chain of causes, each once, joined by `: `.
    pub fn report(&self) -> String {
        let mut s = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            let t = c.to_string();
            if !s.contains(&t) {
                s.push_str(": ");
                s.push_str(&t);
            }
            cause = c.source();
        }
        s
    }
}

impl From<plf_io::IoError> for Error {
    fn from(e: plf_io::IoError) -> Self {
        let make = match &e {
            plf_io::IoError::Io { .. } => Self::io_of,
            plf_io::IoError::Output { .. } => Self::usage_of,
            _ => Self::input_of,
        };
        make(Box::new(e))
    }
}

impl From<plf_core::Error> for Error {
    fn from(e: plf_core::Error) -> Self {
        let make = match &e {
            plf_core::Error::InvalidSpec { .. } | plf_core::Error::InvalidOption { .. } => {
                Self::usage_of
            }
            _ => Self::input_of,
        };
        make(Box::new(e))
    }
}

impl From<crate::scene::SceneError> for Error {
    fn from(e: crate::scene::SceneError) -> Self {
        Self::input_of(Box::new(e))
    }
}

/// Context for any error: `result.input_at(path)?` makes it an input error whose message names
/// `path` (or any context).
pub trait Context<T> {
    /// An [`Error::Input`] with `context` before the cause.
    ///
    /// # Errors
    /// When `self` is an error.
    fn input_at(self, context: impl Display) -> Result<T>;
    /// An [`Error::Usage`] with `context` before the cause.
    ///
    /// # Errors
    /// When `self` is an error.
    fn usage_at(self, context: impl Display) -> Result<T>;
    /// An [`Error::Io`] with `context` before the cause.
    ///
    /// # Errors
    /// When `self` is an error.
    fn io_at(self, context: impl Display) -> Result<T>;
}

impl<T, E: Into<BoxError>> Context<T> for std::result::Result<T, E> {
    fn input_at(self, context: impl Display) -> Result<T> {
        self.map_err(|e| Error::Input {
            message: context.to_string(),
            source: Some(e.into()),
        })
    }
    fn usage_at(self, context: impl Display) -> Result<T> {
        self.map_err(|e| Error::Usage {
            message: context.to_string(),
            source: Some(e.into()),
        })
    }
    fn io_at(self, context: impl Display) -> Result<T> {
        self.map_err(|e| Error::Io {
            message: context.to_string(),
            source: Some(e.into()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn categories_give_exit_codes_and_the_report_names_each_cause_once() {
        let io: Error = plf_io::IoError::io(
            "/x/y.plf",
            std::io::Error::new(std::io::ErrorKind::NotFound, "gone"),
        )
        .into();
        assert_eq!(io.exit_code(), 4);
        assert_eq!(io.report(), "/x/y.plf: gone");
        let spec: Error = plf_core::Error::InvalidSpec {
            spec: "svd:1".into(),
            reason: "unknown form".into(),
        }
        .into();
        assert_eq!(spec.exit_code(), 2);
        let e: Result<()> = Err(std::io::Error::other("disk")).input_at("scene.toml");
        let e = e.unwrap_err();
        assert_eq!(
            (e.exit_code(), e.report().as_str()),
            (3, "scene.toml: disk")
        );
    }
}
