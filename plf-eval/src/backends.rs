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

/// A specification with its options in one string, as `encode --backend`, `bench --spec` and
/// the matrix's `spec` column write it: the backend's specification (`sh:4:2560`), then, after
/// whitespace, its options in `-O` syntax, separated by commas or by spaces
/// (`sh:4:2560 quantize=q8,codebook=256`, `sg:2 quantize=q8 color=yiq`). Returns the
/// specification and the options as `-O` takes them (empty when there are none).
///
/// ```
/// use plf_eval::backends::split_spec;
/// assert_eq!(split_spec("sg:2"), ("sg:2", String::new()));
/// assert_eq!(
///     split_spec(" sh:4:2560  quantize=q8 plan=Y:4,I:1,Q:1 "),
///     ("sh:4:2560", "quantize=q8,plan=Y:4,I:1,Q:1".to_owned())
/// );
/// ```
pub fn split_spec(text: &str) -> (&str, String) {
    let text = text.trim();
    match text.split_once(char::is_whitespace) {
        Some((spec, options)) => (
            spec,
            options.split_whitespace().collect::<Vec<_>>().join(","),
        ),
        None => (text, String::new()),
    }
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

    #[test]
    fn every_backend_refuses_an_option_it_does_not_document_and_lists_those_it_does() {
        for b in BACKENDS {
            let row = &(b.matrix_rows)()[0];
            let mut options = row.options.clone();
            options.set("frobnicate", "1");
            let e = parse_spec(&row.spec, &options).err().unwrap().to_string();
            assert!(e.contains("no option `frobnicate`"), "{}: {e}", row.spec);
            for doc in b.options.iter().chain(&plf_color::COLOR_OPTIONS) {
                assert!(
                    e.contains(doc.name),
                    "{}: `{}` not listed: {e}",
                    row.spec,
                    doc.name
                );
                // A documented key is never refused as unknown (its value may be wrong).
                let mut options = row.options.clone();
                options.set(doc.name, doc.default);
                if let Err(e) = parse_spec(&row.spec, &options) {
                    assert!(!e.to_string().contains("no option"), "{}: {e}", row.spec);
                }
            }
        }
    }
}
