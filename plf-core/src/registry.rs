//! The backend registry: stable lowercase kind tag -> deserializer.

use crate::representation::Representation;
use crate::{Error, Result};

/// Reads a representation of one kind from any serde deserializer (through erased-serde).
pub type DeserializeFn = fn(
    &mut dyn erased_serde::Deserializer<'_>,
) -> std::result::Result<Box<dyn Representation>, erased_serde::Error>;

/// A [`DeserializeFn`] for a backend whose stored form `D` is validated into its field `T`
/// by `T::try_from(d)`: decode, then validate outside serde, so the validation's message (which
/// point, which array) reaches the reader's error. Formats such as postcard keep no text for
/// errors raised inside serde (a `#[serde(try_from)]` would lose it).
///
/// # Errors
/// The deserializer's error, or the validation's [`Error`] as its message.
pub fn deserialize_validated<D, T>(
    de: &mut dyn erased_serde::Deserializer<'_>,
) -> std::result::Result<Box<dyn Representation>, erased_serde::Error>
where
    D: serde::de::DeserializeOwned,
    T: TryFrom<D, Error = Error> + Representation + 'static,
{
    let stored: D = erased_serde::deserialize(de)?;
    let field = T::try_from(stored).map_err(<erased_serde::Error as serde::de::Error>::custom)?;
    Ok(Box::new(field))
}

/// A backend's registration: each backend crate exports one as a `pub const`.
///
/// ```
/// # use plf_core::{Registration, Registry};
/// # fn read(_: &mut dyn erased_serde::Deserializer<'_>)
/// #     -> Result<Box<dyn plf_core::Representation>, erased_serde::Error> { unimplemented!() }
/// const MINE: Registration = Registration {
///     kind: "mine",
///     description: "an example",
///     deserialize: read,
///     legacy: &[],
/// };
/// let mut reg = Registry::new();
/// reg.register(MINE).unwrap();
/// assert!(reg.register(MINE).is_err()); // duplicate kind
/// assert!(reg.get("other").is_err());   // unknown kind
/// ```
#[derive(Clone, Copy)]
pub struct Registration {
    /// The stable lowercase tag written into files (`"svd"`, `"sh"`).
    pub kind: &'static str,
    /// One line for `--help` and reports.
    pub description: &'static str,
    /// Reads this kind's representation as the current file format stores it.
    pub deserialize: DeserializeFn,
    /// Readers of the stored forms of older file format versions, oldest first: a file of
    /// version v is read by the first entry whose `through_version` is at least v, and by
    /// `deserialize` when there is none. Empty while the kind's stored form never changed.
    pub legacy: &'static [Legacy],
}

/// How one backend's payload read in files up to a format version, kept so that old files
/// still read after the stored form changed.
#[derive(Clone, Copy)]
pub struct Legacy {
    /// The newest file format version that stored the payload this way.
    pub through_version: u32,
    /// Reads that payload.
    pub deserialize: DeserializeFn,
}

impl Registration {
    /// The deserializer of this kind's payload in a file of format version `version`.
    pub fn deserializer(&self, version: u32) -> DeserializeFn {
        self.legacy
            .iter()
            .find(|l| l.through_version >= version)
            .map_or(self.deserialize, |l| l.deserialize)
    }
}

impl std::fmt::Debug for Registration {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registration")
            .field("kind", &self.kind)
            .field("description", &self.description)
            .finish_non_exhaustive()
    }
}

/// The set of backends a program knows, by kind. Built explicitly from each backend's `const`
/// registration: no inventory or link-time collection.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    entries: Vec<Registration>,
}

/// Whether `kind` is a valid backend kind tag: 1 to 32 bytes of `a-z`, `0-9`, `-`, `_`,
/// starting with a letter. Readers refuse any other tag before showing it.
pub fn is_valid_kind(kind: &str) -> bool {
    !kind.is_empty()
        && kind.len() <= 32
        && kind
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
        && kind.as_bytes()[0].is_ascii_lowercase()
}

impl Registry {
    /// An empty registry.
    pub const fn new() -> Self {
        Self {
            entries: Vec::new(),
        }
    }

    /// A registry of the given registrations.
    ///
    /// # Errors
    /// As [`Registry::register`].
    pub fn with(registrations: &[Registration]) -> Result<Self> {
        let mut r = Self::new();
        for reg in registrations {
            r.register(*reg)?;
        }
        Ok(r)
    }

    /// A registry of every backend listed.
    ///
    /// # Errors
    /// As [`Registry::register`].
    pub fn of(backends: &[crate::Backend]) -> Result<Self> {
        let mut r = Self::new();
        for b in backends {
            r.register(b.registration)?;
        }
        Ok(r)
    }

    /// Add a backend.
    ///
    /// # Errors
    /// [`Error::DuplicateKind`] when the kind is registered already; [`Error::InvalidKind`] when
    /// it is not a stable lowercase name (ASCII lowercase letter first, then lowercase letters,
    /// digits, `-` or `_`, at most 32 bytes).
    pub fn register(&mut self, registration: Registration) -> Result<()> {
        if !is_valid_kind(registration.kind) {
            return Err(Error::InvalidKind(registration.kind.to_owned()));
        }
        if self.entries.iter().any(|e| e.kind == registration.kind) {
            return Err(Error::DuplicateKind(registration.kind.to_owned()));
        }
        self.entries.push(registration);
        Ok(())
    }

    /// The registration of `kind`.
    ///
    /// # Errors
    /// [`Error::UnknownKind`].
    pub fn get(&self, kind: &str) -> Result<&Registration> {
        self.entries
            .iter()
            .find(|e| e.kind == kind)
            .ok_or_else(|| Error::UnknownKind(kind.to_owned()))
    }

    /// The registered kinds, in registration order.
    pub fn kinds(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.entries.iter().map(|e| e.kind)
    }

    /// Read a representation of `kind` from a deserializer, in the current stored form.
    ///
    /// # Errors
    /// [`Error::UnknownKind`], or [`Error::Serialization`] with the deserializer's message. A
    /// representation whose own kind differs from `kind` is an [`Error::Serialization`] too.
    pub fn deserialize(
        &self,
        kind: &str,
        deserializer: &mut dyn erased_serde::Deserializer<'_>,
    ) -> Result<Box<dyn Representation>> {
        self.deserialize_version(kind, u32::MAX, deserializer)
    }

    /// Read a representation of `kind` stored as files of format version `version` store it
    /// ([`Registration::deserializer`]).
    ///
    /// # Errors
    /// As [`Registry::deserialize`].
    pub fn deserialize_version(
        &self,
        kind: &str,
        version: u32,
        deserializer: &mut dyn erased_serde::Deserializer<'_>,
    ) -> Result<Box<dyn Representation>> {
        let reg = self.get(kind)?;
        let repr = (reg.deserializer(version))(deserializer).map_err(|e| Error::Serialization {
            kind: kind.to_owned(),
            message: e.to_string(),
        })?;
        if repr.kind() != kind {
            return Err(Error::Serialization {
                kind: kind.to_owned(),
                message: format!("deserializer produced kind `{}`", repr.kind()),
            });
        }
        Ok(repr)
    }
}
