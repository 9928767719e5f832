//! Adaptive budgets per point: one rate-distortion rule with one parameter for every backend.

use serde::{Deserialize, Serialize};

use crate::backend::OptionDoc;
use crate::{Error, Result};

/// How much of its budget (SH order, SVD rank, lobe count) each point keeps.
///
/// With `Auto { db }` a point keeps the smallest budget b whose squared error on the point's own
/// samples is within `db` decibels of the error at the full budget B: err(b) <= err(B) 10^(db /
/// 10) (so 0 when err(B) is 0). A point whose colour does not depend on the view keeps its mean
/// colour only. Each backend says how it lowers a point's budget (SH drops the bands above the
/// order, SVD the singular vectors past the rank).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Budget {
    /// Every point at the full budget.
    #[default]
    Full,
    /// Each point at the smallest budget within `db` decibels of the full one on its samples.
    Auto {
        /// The allowed loss, dB (finite, >= 0).
        db: f64,
    },
}

/// The `budget` option every backend with adaptive budgets takes.
pub const BUDGET_OPTION: OptionDoc = OptionDoc {
    name: "budget",
    values: "full|auto:D (D in dB, e.g. auto:0.5dB)",
    default: "full",
    help: "auto: each point keeps the smallest budget (order, rank) whose error on its own samples is within D dB of the full budget's, so a view-independent point keeps its mean colour only; inspect shows the budgets",
};

impl Budget {
    /// The option value: `full` or `auto:0.5dB`.
    pub fn name(self) -> String {
        match self {
            Budget::Full => "full".to_owned(),
            Budget::Auto { db } => format!("auto:{db}dB"),
        }
    }

    /// Parse `full`, `auto:D` or `auto:DdB` (D in decibels).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `budget`.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |reason: &str| Error::InvalidParameter {
            name: "budget",
            reason: format!(
                "{text:?}: {reason} (full, or auto:D with D a loss in dB >= 0, e.g. auto:0.5dB)"
            ),
        };
        if text == "full" {
            return Ok(Budget::Full);
        }
        let d = text
            .strip_prefix("auto:")
            .ok_or_else(|| bad("not full or auto:D"))?;
        let d = d.strip_suffix("dB").unwrap_or(d);
        let db: f64 = d.parse().map_err(|_| bad("the loss is not a number"))?;
        let b = Budget::Auto { db };
        b.check()?;
        Ok(b)
    }

    /// Validate.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `budget` when the loss is not finite and >= 0.
    pub fn check(self) -> Result<()> {
        match self {
            Budget::Auto { db } if !(db.is_finite() && db >= 0.0) => Err(Error::InvalidParameter {
                name: "budget",
                reason: format!("a loss of {db} dB is not a finite value >= 0"),
            }),
            _ => Ok(()),
        }
    }

    /// The smallest budget whose error is allowed, given the squared errors `err[b]` of every
    /// budget b = 0 ..= B (the last is the full one); B under `Full`, and B for an empty list.
    pub fn choose(self, err: &[f64]) -> usize {
        let full = err.len().saturating_sub(1);
        match self {
            Budget::Full => full,
            Budget::Auto { db } => {
                let allowed = err.last().map_or(0.0, |&e| e * 10f64.powf(db / 10.0));
                err.iter().position(|&e| e <= allowed).unwrap_or(full)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_parse_by_name_and_choose_the_smallest_allowed() {
        assert_eq!(Budget::parse("full").unwrap(), Budget::Full);
        assert_eq!(
            Budget::parse("auto:0.5dB").unwrap(),
            Budget::Auto { db: 0.5 }
        );
        assert_eq!(Budget::parse("auto:2").unwrap(), Budget::Auto { db: 2.0 });
        for bad in ["auto:-1", "auto:NaN", "auto:inf", "auto:x", "half", ""] {
            let e = Budget::parse(bad).unwrap_err().to_string();
            assert!(e.contains("budget"), "{bad}: {e}");
        }
        let err = [4.0, 2.0, 1.2, 1.0];
        assert_eq!(Budget::Full.choose(&err), 3);
        // 10^(1/10) = 1.259: 1.2 is within 1 dB of 1.0, 2.0 is not.
        assert_eq!(Budget::Auto { db: 1.0 }.choose(&err), 2);
        assert_eq!(Budget::Auto { db: 0.0 }.choose(&err), 3);
        assert_eq!(Budget::Auto { db: 10.0 }.choose(&err), 0);
        assert_eq!(Budget::Auto { db: 1.0 }.choose(&[0.0, 0.0]), 0);
        assert_eq!(Budget::Auto { db: 1.0 }.choose(&[]), 0);
    }
}
