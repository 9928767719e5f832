//! The backend contract: the one `const` a backend crate exports, so that tools (the matrix, the
//! bench, the file readers, the fuzz targets) work with any backend without naming it.
//!
//! A backend is a kind tag with its deserializer ([`Registration`]), a specification parser
//! that turns `svd:40x40:20%` plus options such as `lookup=bilinear,k_max=3` into an
//! [`Encoder`], and what the tools ask of it: the forms and options it accepts (for `--help` and
//! error messages), the options that select the paper's pipeline, its rows of the default
//! matrix and the configurations the bench times.

use std::fmt::Debug;

use crate::encode::EncodeReport;
use crate::points::PointCloud;
use crate::registry::Registration;
use crate::representation::Representation;
use crate::samples::SampleSet;
use crate::{Error, Result};

/// `key=value` options that refine a backend specification, as a user writes them:
/// `lookup=bilinear,k_max=3`. A comma-separated piece without `=` continues the previous value,
/// so that a value may hold commas itself (`plan=Y:4,I:1,Q:1`). Later keys replace earlier ones.
///
/// ```
/// use plf_core::SpecOptions;
/// let o: SpecOptions = "lookup=bilinear,plan=Y:4,I:1,Q:1".parse().unwrap();
/// assert_eq!(o.get("plan"), Some("Y:4,I:1,Q:1"));
/// assert!(o.only(&["lookup"], "svd:40x40:20%").is_err()); // `plan` is not among them
/// assert!("=3".parse::<SpecOptions>().is_err());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SpecOptions {
    pairs: Vec<(String, String)>,
}

impl std::str::FromStr for SpecOptions {
    type Err = Error;

    fn from_str(text: &str) -> Result<Self> {
        let mut o = Self::default();
        for piece in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match piece.split_once('=') {
                Some((k, v)) => {
                    let k = k.trim();
                    if k.is_empty() || !k.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
                        return Err(Error::InvalidOption {
                            option: piece.to_owned(),
                            reason: "the key must be a name of letters, digits and `_`".into(),
                        });
                    }
                    o.set(k, v.trim());
                }
                None => match o.pairs.last_mut() {
                    Some((_, v)) => {
                        v.push(',');
                        v.push_str(piece);
                    }
                    None => {
                        return Err(Error::InvalidOption {
                            option: piece.to_owned(),
                            reason: "options are key=value".into(),
                        });
                    }
                },
            }
        }
        Ok(o)
    }
}

impl std::fmt::Display for SpecOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (k, v)) in self.pairs.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{k}={v}")?;
        }
        Ok(())
    }
}

impl SpecOptions {
    /// Set `key` to `value`, replacing an earlier value.
    pub fn set(&mut self, key: &str, value: &str) {
        match self.pairs.iter_mut().find(|(k, _)| k == key) {
            Some(p) => p.1 = value.to_owned(),
            None => self.pairs.push((key.to_owned(), value.to_owned())),
        }
    }

    /// These options with `other`'s set on top.
    #[must_use]
    pub fn with(mut self, other: &SpecOptions) -> Self {
        for (k, v) in &other.pairs {
            self.set(k, v);
        }
        self
    }

    /// The value of `key`.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.pairs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Whether no option is set.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The options in the order they were set.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.pairs.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }

    /// Refuse any key not in `known`.
    ///
    /// # Errors
    /// [`Error::InvalidSpec`] naming `spec`, the key, and the keys accepted.
    pub fn only(&self, known: &[&str], spec: &str) -> Result<()> {
        match self
            .pairs
            .iter()
            .find(|(k, _)| !known.contains(&k.as_str()))
        {
            Some((k, _)) => Err(Error::InvalidSpec {
                spec: spec.to_owned(),
                reason: format!("no option `{k}` (options: {})", known.join(", ")),
            }),
            None => Ok(()),
        }
    }

    /// Refuse any key not named in `docs`: a backend's own options and the common ones, as
    /// its `--help` lists them.
    ///
    /// # Errors
    /// [`Error::InvalidSpec`] naming `spec`, the key, and the keys accepted.
    pub fn only_documented(&self, docs: &[&[OptionDoc]], spec: &str) -> Result<()> {
        let known: Vec<&str> = docs.iter().flat_map(|d| d.iter().map(|o| o.name)).collect();
        self.only(&known, spec)
    }

    /// The value of `key` parsed, or `default` when it is not set.
    ///
    /// # Errors
    /// [`Error::InvalidSpec`] naming `spec`, the key and the value.
    pub fn parse_or<T: std::str::FromStr>(&self, key: &str, default: T, spec: &str) -> Result<T> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| Error::InvalidSpec {
                spec: spec.to_owned(),
                reason: format!("option `{key}={v}`: `{v}` is not a valid value"),
            }),
        }
    }

    /// The value of `key` as one of `choices` (its index), or `default` when it is not set.
    ///
    /// # Errors
    /// [`Error::InvalidSpec`] naming `spec`, the key, the value and the choices.
    pub fn choice(&self, key: &str, choices: &[&str], default: usize, spec: &str) -> Result<usize> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => choices
                .iter()
                .position(|c| *c == v)
                .ok_or_else(|| Error::InvalidSpec {
                    spec: spec.to_owned(),
                    reason: format!("option `{key}={v}`: not one of {}", choices.join(", ")),
                }),
        }
    }
}

/// A parsed specification: a backend's fitting configuration, ready to encode. Object safe, so
/// tools hold any backend's as `Box<dyn Encoder>`.
pub trait Encoder: Send + Sync + Debug {
    /// The kind of the representations it produces.
    fn kind(&self) -> &'static str;

    /// Whether this is the paper's pipeline (its fit, its lookup, the colour space's paper plan),
    /// for labelling rows.
    fn is_paper(&self) -> bool;

    /// Encode a sample set ([`crate::encode`]); `progress` is told how many points finished.
    ///
    /// # Errors
    /// The encode's error, naming the point.
    fn encode(
        &self,
        samples: &SampleSet,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<(Box<dyn Representation>, EncodeReport)>;

    /// Encode sample sets arriving in chunks of consecutive points ([`crate::encode_chunks`]);
    /// returns the field, the cloud of every point and the report.
    ///
    /// # Errors
    /// A chunk's error or the encode's, naming the point.
    fn encode_chunks(
        &self,
        chunks: &mut dyn Iterator<Item = Result<SampleSet>>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<(Box<dyn Representation>, PointCloud, EncodeReport)>;

    /// Fit one shard's points ([`crate::encode_fits`]): the per-point fits, serialized, the
    /// shard's cloud and its report, for [`Encoder::assemble`] to make the field of every
    /// shard afterwards.
    ///
    /// # Errors
    /// A chunk's error or the encode's, naming the point.
    /// `first_point` is the index of the shard's first point in the whole cloud (errors name
    /// points by it).
    fn encode_fits(
        &self,
        chunks: &mut dyn Iterator<Item = Result<SampleSet>>,
        first_point: usize,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<(Vec<u8>, PointCloud, EncodeReport)>;

    /// Assemble the field from every shard's serialized fits, in point order
    /// ([`crate::assemble_fits`]): the field [`Encoder::encode_chunks`] of all the points
    /// gives, bit for bit.
    ///
    /// # Errors
    /// [`Error::Layout`] naming a shard whose fits do not decode, or the assembly's error.
    fn assemble(&self, shards: &[&[u8]]) -> Result<Box<dyn Representation>>;
}

/// [`Encoder`]'s four encodes (`encode`, `encode_chunks`, `encode_fits` and `assemble`) for
/// an encoder whose every encode is the work of one [`Fitter`](crate::Fitter), by
/// [`crate::encode`], [`crate::encode_chunks`], [`crate::encode_fits`] and
/// [`crate::assemble_fits`]. Written inside `impl Encoder for ...` beside `kind` and
/// `is_paper`, with the fitter made of `&self` by a closure returning `Result<F>`: plf-sh's
/// is `plf_core::encodes_by_fitter!(|p: &Self| ShFitter::new(*p));`.
#[macro_export]
macro_rules! encodes_by_fitter {
    ($fitter:expr) => {
        fn encode(
            &self,
            samples: &$crate::SampleSet,
            progress: &(dyn Fn(usize) + Sync),
        ) -> $crate::Result<(
            ::std::boxed::Box<dyn $crate::Representation>,
            $crate::EncodeReport,
        )> {
            let (field, report) = $crate::encode(samples, &($fitter)(self)?, progress)?;
            Ok((::std::boxed::Box::new(field), report))
        }

        fn encode_chunks(
            &self,
            chunks: &mut dyn Iterator<Item = $crate::Result<$crate::SampleSet>>,
            progress: &(dyn Fn(usize) + Sync),
        ) -> $crate::Result<(
            ::std::boxed::Box<dyn $crate::Representation>,
            $crate::PointCloud,
            $crate::EncodeReport,
        )> {
            let (field, cloud, report) =
                $crate::encode_chunks(chunks, &($fitter)(self)?, progress)?;
            Ok((::std::boxed::Box::new(field), cloud, report))
        }

        fn encode_fits(
            &self,
            chunks: &mut dyn Iterator<Item = $crate::Result<$crate::SampleSet>>,
            first_point: usize,
            progress: &(dyn Fn(usize) + Sync),
        ) -> $crate::Result<(
            ::std::vec::Vec<u8>,
            $crate::PointCloud,
            $crate::EncodeReport,
        )> {
            $crate::encode_fits(chunks, first_point, &($fitter)(self)?, progress)
        }

        fn assemble(
            &self,
            shards: &[&[u8]],
        ) -> $crate::Result<::std::boxed::Box<dyn $crate::Representation>> {
            Ok(::std::boxed::Box::new($crate::assemble_fits(
                &($fitter)(self)?,
                shards,
            )?))
        }
    };
}

/// One option a backend's specification parser accepts, for `--help` and error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OptionDoc {
    /// The key (`lookup`).
    pub name: &'static str,
    /// The values it takes (`nearest|bilinear`, `a number >= 0`).
    pub values: &'static str,
    /// Its default.
    pub default: &'static str,
    /// What it does.
    pub help: &'static str,
}

/// One row a backend contributes to the default matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct MatrixRow {
    /// The specification (`svd:40x40:20%`).
    pub spec: String,
    /// Its options, including the common `color` and `plan`.
    pub options: SpecOptions,
    /// A label instead of the generated one.
    pub name: Option<String>,
    /// Whether the row is a baseline every other row must beat.
    pub baseline: bool,
    /// The paper's size for this row on its sphere (Figure 3), KB.
    pub paper_kb: Option<f64>,
}

impl MatrixRow {
    /// A row of `spec` with `options` (in [`SpecOptions`] syntax).
    ///
    /// # Panics
    /// When `options` does not parse: the rows are written in the backend's source.
    pub fn new(spec: &str, options: &str) -> Self {
        Self {
            spec: spec.to_owned(),
            options: options
                .parse()
                .expect("a backend's matrix row options parse"),
            name: None,
            baseline: false,
            paper_kb: None,
        }
    }
}

/// Parses a specification with its options into an encoder.
pub type ParseFn = fn(spec: &str, options: &SpecOptions) -> Result<Box<dyn Encoder>>;

/// Everything a tool needs of a backend: each backend crate exports one as `pub const BACKEND`,
/// and a program lists the backends it links once (`&[plf_svd::BACKEND, plf_sh::BACKEND]`).
#[derive(Clone, Copy)]
pub struct Backend {
    /// Its kind tag and deserializer. A specification starts with the kind and `:`.
    pub registration: Registration,
    /// The specification forms it accepts (`svd:MxN:T%, svd:MxN:k=K`).
    pub forms: &'static str,
    /// The options its parser accepts besides the common `color` and `plan`.
    pub options: &'static [OptionDoc],
    /// The options that select the paper's pipeline (`fill=delaunay`).
    pub paper_options: &'static str,
    /// The specification parser.
    pub parse: ParseFn,
    /// Its rows of the default matrix.
    pub matrix_rows: fn() -> Vec<MatrixRow>,
    /// The configurations the bench times by default: a specification, optionally followed by
    /// a space and options (`"sh:4:2560 quantize=q8"`), on top of [`Backend::paper_options`].
    pub bench_specs: &'static [&'static str],
    /// The paper's reconstruction time per point, ns (its section 5), for the bench's ratio.
    pub paper_ns_per_point: Option<f64>,
}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Backend")
            .field("kind", &self.registration.kind)
            .field("forms", &self.forms)
            .finish_non_exhaustive()
    }
}

impl Backend {
    /// The kind tag.
    pub fn kind(&self) -> &'static str {
        self.registration.kind
    }

    /// The paper's pipeline options, parsed.
    ///
    /// # Panics
    /// When the backend's [`Backend::paper_options`] do not parse (a bug in the backend).
    pub fn paper(&self) -> SpecOptions {
        self.paper_options
            .parse()
            .expect("a backend's paper options parse")
    }
}

/// The backend a specification names, by the kind before its first `:`.
///
/// # Errors
/// [`Error::InvalidSpec`] naming the specification and the forms of every backend listed.
pub fn backend_of<'a>(backends: &'a [Backend], spec: &str) -> Result<&'a Backend> {
    let kind = spec.split(':').next().unwrap_or_default();
    backends
        .iter()
        .find(|b| b.kind() == kind)
        .ok_or_else(|| Error::InvalidSpec {
            spec: spec.to_owned(),
            reason: format!(
                "unknown backend `{kind}` (forms: {})",
                backends
                    .iter()
                    .map(|b| b.forms)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })
}

/// Parse `spec` with `options` by the backend it names.
///
/// # Errors
/// As [`backend_of`], and the backend's parser's.
pub fn parse_spec(
    backends: &[Backend],
    spec: &str,
    options: &SpecOptions,
) -> Result<Box<dyn Encoder>> {
    (backend_of(backends, spec)?.parse)(spec, options)
}
