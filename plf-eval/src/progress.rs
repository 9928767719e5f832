//! The one progress bar of every long command.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` `unit`s (`points`, `rows`) labelled `what`, with elapsed time and estimate, and
/// the current item as its message; hidden when `quiet` (and by indicatif whenever stderr is not
/// a terminal, so piped output stays clean).
pub fn bar(what: &str, unit: &str, len: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len as u64);
    let template =
        format!("{what:>8} [{{bar:40}}] {{pos}}/{{len}} {unit} {{elapsed}} (eta {{eta}}) {{msg}}");
    if let Ok(s) = ProgressStyle::with_template(&template) {
        b.set_style(s.progress_chars("=> "));
    }
    b
}
