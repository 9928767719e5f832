//! `docs/CONVENTIONS.md` names the tests that pin each rule: every test it names exists.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file under `dir`, skipping build output.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() && name != "target" && !name.starts_with('.') {
            sources(&p, out);
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

/// Every `.rs` file of the workspace's member crates (as the workspace manifest lists them).
fn workspace_sources() -> Vec<PathBuf> {
    let manifest = std::fs::read_to_string(workspace().join("Cargo.toml")).unwrap();
    let members = manifest
        .lines()
        .find_map(|l| l.trim().strip_prefix("members = "))
        .expect("the workspace lists its members on one line");
    let mut files = Vec::new();
    for crate_dir in members.trim_matches(['[', ']']).split(',') {
        sources(
            &workspace().join(crate_dir.trim().trim_matches('"')),
            &mut files,
        );
    }
    assert!(files.len() > 50, "{members}");
    files
}

/// The backticked names in the "Pinned by:" paragraphs and in the hard-case table's test column.
fn named_tests(text: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut pinned = false;
    for line in text.lines() {
        if line.starts_with("Pinned by:") {
            pinned = true;
        } else if line.trim().is_empty() {
            pinned = false;
        }
        let table_tests = line.starts_with("| ") && !line.starts_with("| case");
        let part = if pinned {
            line
        } else if table_tests {
            line.split('|').nth(2).unwrap_or("")
        } else {
            continue;
        };
        for (i, chunk) in part.split('`').enumerate() {
            if i % 2 == 1
                && chunk
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
            {
                names.push(chunk.to_owned());
            }
        }
    }
    names
}

#[test]
fn every_test_the_conventions_name_exists() {
    let text = std::fs::read_to_string(workspace().join("docs/CONVENTIONS.md")).unwrap();
    let names = named_tests(&text);
    assert!(
        names.len() > 60,
        "the conventions name {} tests",
        names.len()
    );
    let files = workspace_sources();
    let all: String = files
        .iter()
        .map(|f| std::fs::read_to_string(f).unwrap())
        .collect();
    let missing: Vec<&String> = names
        .iter()
        .filter(|n| !all.contains(&format!("fn {n}(")))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/CONVENTIONS.md names tests that do not exist: {missing:?}"
    );
}

#[test]
fn no_source_cites_a_document_outside_the_repository() {
    let files = workspace_sources();
    // Spelled in two parts so that this file does not match itself.
    let outside = format!("{}{}", "DES", "IGN");
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(
            !text.contains(&outside),
            "{} cites {outside}; cite docs/CONVENTIONS.md",
            f.display()
        );
    }
}
