//! Embeds the viewer's three.js (`plf-eval view`) from its npm package when it is installed
//! (`npm ci --prefix plf-eval/viewer`); without it the binary builds, and `view` says how to
//! install it. Nothing is fetched here.

use std::path::{Path, PathBuf};

/// The module files the page imports, as the npm package lays them out.
const THREE_FILES: [(&str, &str); 3] = [
    ("three.module.js", "build/three.module.js"),
    ("three.core.js", "build/three.core.js"),
    ("OrbitControls.js", "examples/jsm/controls/OrbitControls.js"),
];

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let three = manifest.join("viewer/node_modules/three");
    println!(
        "cargo:rerun-if-changed={}",
        three.join("package.json").display()
    );
    let present = THREE_FILES.iter().all(|(_, p)| three.join(p).is_file());
    let mut code = String::from(
        "/// three.js modules embedded from its npm package: (served name, bytes), or empty when\n\
         /// the package was not installed at build time.\n\
         pub const THREE_MODULES: &[(&str, &[u8])] = &[\n",
    );
    if present {
        for (name, path) in THREE_FILES {
            let p = three.join(path);
            println!("cargo:rerun-if-changed={}", p.display());
            code.push_str(&format!(
                "    ({name:?}, include_bytes!({:?})),\n",
                p.display().to_string()
            ));
        }
    } else {
        println!(
            "cargo:warning=plf-eval view: three.js is not installed (npm ci --prefix plf-eval/viewer); the viewer will say so when started"
        );
    }
    code.push_str("];\n");
    let version = std::fs::read_to_string(three.join("package.json"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.trim_start().starts_with("\"version\""))
                .and_then(|l| l.split('"').nth(3).map(str::to_owned))
        })
        .unwrap_or_default();
    code.push_str(&format!(
        "/// The embedded three.js version (empty when not embedded).\npub const THREE_VERSION: &str = {version:?};\n"
    ));
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default());
    write_if_changed(&out.join("viewer_assets.rs"), &code);
}

fn write_if_changed(path: &Path, text: &str) {
    if std::fs::read_to_string(path).ok().as_deref() != Some(text) {
        std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}
