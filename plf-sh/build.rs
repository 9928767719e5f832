//! Sets `cfg(plf_unoptimized)` when this crate is compiled without optimisation (`OPT_LEVEL`
//! 0, cargo's `dev` profile unless a profile raises it). There the batch kernel's functions
//! per order and per stored form are not forced inline: an unoptimised build gives every value
//! of inlined code its own stack slot, and with all of them inlined into one function the
//! batch's frame was 11 MB, more than a main thread's stack. Optimised builds (at any level,
//! with or without debug assertions) inline them as before, and the two give the same bits.
fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rustc-check-cfg=cfg(plf_unoptimized)");
    if std::env::var("OPT_LEVEL").is_ok_and(|level| level == "0") {
        println!("cargo::rustc-cfg=plf_unoptimized");
    }
}
