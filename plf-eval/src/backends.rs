//! The backends this program links: the one list every command, the fuzz targets and the tests
//! share. A new backend is one more entry here and nothing else in `plf-eval`.

use plf_core::{Backend, Encoder, Registry, SpecOptions};

/// Every backend `plf-eval` links, in the order tables and plots show them.
pub const BACKENDS: &[Backend] = &[plf_svd::BACKEND, plf_sh::BACKEND, plf_sg::BACKEND];

/// The Gaussian-splatting conversion (any field to degree-3 SH in display values), which the
/// SH backend provides.
pub use plf_sh::splat as gaussian_splatting;

/// A registry of [`BACKENDS`], for reading files.
pub fn registry() -> Registry {
    // The list's kinds are distinct and valid (tested): this cannot fail.
    Registry::of(BACKENDS).unwrap_or_default()
}

/// Parse a specification (`svd:40x40:20%`) with its options by the backend it names.
///
/// # Errors
/// [`plf_core::Error::InvalidSpec`] naming the specification, what is wrong and the forms.
pub fn parse_spec(spec: &str, options: &SpecOptions) -> plf_core::Result<Box<dyn Encoder>> {
    plf_core::parse_spec(BACKENDS, spec, options)
}

/// The `--help` text of every backend's specification forms and options.
pub fn spec_help() -> String {
    let line = |o: &plf_core::OptionDoc| {
        format!(
            "    {}={} (default {}): {}\n",
            o.name, o.values, o.default, o.help
        )
    };
    let mut s = String::from("Backend specifications and their options (-O key=value,...):\n");
    for b in BACKENDS {
        s.push_str(&format!("\n  {}: {}\n", b.kind(), b.forms));
        s.extend(b.options.iter().map(line));
        s.push_str(&format!("    the paper's pipeline: {}\n", b.paper_options));
    }
    s.push_str("\n  every backend:\n");
    s.extend(plf_color::COLOR_OPTIONS.iter().map(line));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_backend_registers_and_parses_its_own_rows() {
        let reg = Registry::of(BACKENDS).unwrap();
        assert_eq!(reg.kinds().count(), BACKENDS.len());
        for b in BACKENDS {
            for row in (b.matrix_rows)() {
                let e = parse_spec(&row.spec, &row.options).unwrap();
                assert_eq!(e.kind(), b.kind(), "{}", row.spec);
            }
            for spec in b.bench_specs {
                crate::bench::parse_bench_spec(spec).unwrap();
            }
            assert!(parse_spec(&format!("{}:", b.kind()), &b.paper()).is_err());
        }
    }
}
