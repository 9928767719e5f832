//! Errors of a scene file, with the field and line they concern, and the number checks made
//! on the raw text before it is parsed.

use std::path::{Path, PathBuf};

/// An error in a scene file, naming the file and (from the TOML parser) the line and field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
    /// The TOML is malformed or a field is wrong; the parser's message has line and column.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range.
    #[error("{path}{loc}: field `{field}`: {reason}", path = .path.display(), loc = line_suffix(*.line))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, dotted (`cameras.count`, `lights[0].position`).
        field: String,
        /// The line of the field in the file (1-based), where it is written there.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// The scene asks for more memory than this program allows; the message gives the estimate.
    #[error("{path}{loc}: field `{field}`: {reason}", path = .path.display(), loc = line_suffix(*.line))]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The field whose size is too large.
        field: String,
        /// Its line in the file.
        line: Option<usize>,
        /// The estimate and the limit.
        reason: String,
    },
    /// A file the scene refers to could not be read.
    #[error("{path}: {source}")]
    Input {
        /// The scene file.
        path: PathBuf,
        /// The error reading the referred file.
        source: plf_io::IoError,
    },
}

fn line_suffix(line: Option<usize>) -> String {
    line.map_or_else(String::new, |l| format!(":{l}"))
}

/// Line (1-based) of byte `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    1 + text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// The line where a dotted field (`lights[1].position`, `cameras.count`) is written, if it is.
pub(super) fn locate_field(text: &str, field: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let doc = DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut found = None;
    for part in field.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let (key, value) = table.get_key_value(name)?;
        let mut value = value;
        found = Some(key.span().start);
        if let Some(i) = index {
            let DeValue::Array(a) = value.get_ref() else {
                return found.map(|at| line_of(text, at));
            };
            value = a.get(i)?;
            found = Some(value.span().start);
        }
        match value.get_ref() {
            DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found.map(|at| line_of(text, at))
}

/// Every float in the file must be finite and within `f32` (every number of a scene is an
/// `f32`): `nan`, `inf` or `1e39` anywhere is an error naming the field and line.
pub(super) fn check_numbers(text: &str, path: &Path) -> Result<(), SceneError> {
    use toml::de::{DeTable, DeValue};
    fn walk(
        v: &DeValue<'_>,
        at: usize,
        field: &str,
        text: &str,
        path: &Path,
    ) -> Result<(), SceneError> {
        match v {
            DeValue::Float(f) => {
                let x: f64 = f.as_str().replace('_', "").parse().unwrap_or(f64::NAN);
                if !x.is_finite() || x.abs() > f64::from(f32::MAX) {
                    return Err(SceneError::Invalid {
                        path: path.into(),
                        field: field.into(),
                        line: Some(line_of(text, at)),
                        reason: format!("{} is not a finite number within f32 range", f.as_str()),
                    });
                }
                Ok(())
            }
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    walk(
                        e.get_ref(),
                        e.span().start,
                        &format!("{field}[{i}]"),
                        text,
                        path,
                    )?;
                }
                Ok(())
            }
            DeValue::Table(t) => {
                for (k, e) in t {
                    let name = if field.is_empty() {
                        k.get_ref().to_string()
                    } else {
                        format!("{field}.{}", k.get_ref())
                    };
                    walk(e.get_ref(), e.span().start, &name, text, path)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    let Ok(doc) = DeTable::parse(text) else {
        return Ok(()); // the typed parse reports syntax errors with their line
    };
    walk(&DeValue::Table(doc.into_inner()), 0, "", text, path)
}
