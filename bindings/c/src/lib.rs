//! plf-capi: the C ABI of the point light field library, for renderers written in C and C++.
//!
//! A C program opens a `.plf` file (any backend this library links: `svd`, `sh`, `sg`), reads
//! its points, and reconstructs the colour of every point (or of a list of points) for an eye
//! position with the batch kernels, into a buffer it owns. The header, `include/plf.h`, is
//! generated from this file by cbindgen; `include/plf.hpp` wraps it in RAII types for C++.
//!
//! Conventions of every function:
//! - a function that can fail returns a `plf_status` (`PLF_STATUS_OK`, 0, on success) and,
//!   when its `err` argument is not null, stores a new `plf_error` there on failure (the
//!   caller frees it with `plf_error_free`; on success `*err` is left unchanged);
//! - null pointers and wrong lengths are errors (`PLF_STATUS_NULL_ARGUMENT`,
//!   `PLF_STATUS_INVALID_ARGUMENT`), never undefined behaviour the library could detect;
//! - no panic crosses the boundary: one is caught and returned as `PLF_STATUS_INTERNAL`;
//! - a `plf_field` is immutable once opened: every function taking a `const plf_field*` may
//!   be called from several threads at once on the same field.

use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use plf_core::glam::Vec3;
use plf_core::{Registry, Representation};

/// What a call returned: 0 on success, a category otherwise.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(non_camel_case_types)]
pub enum plf_status {
    /// Success.
    Ok = 0,
    /// A required pointer argument was null.
    NullArgument = 1,
    /// An argument is invalid: a length that does not match the field, an index past its
    /// end, a non-finite eye, a path that is not UTF-8.
    InvalidArgument = 2,
    /// The system refused to open or read a file (missing, permissions).
    Io = 3,
    /// A file is not a valid `.plf` file: truncated, damaged (checksum), of a newer version,
    /// or of a backend this library does not link.
    Format = 4,
    /// A bug in the library (a caught panic); the message says where.
    Internal = 5,
}

/// An error: a category and a message (UTF-8, naming the file, the point or the argument).
/// Created by the library, freed by `plf_error_free`.
#[allow(non_camel_case_types)]
pub struct plf_error {
    status: plf_status,
    message: CString,
}

/// An open point light field: its points and one backend's representation. Opened by
/// `plf_field_open`, freed by `plf_field_free`; immutable, so shareable between threads.
#[allow(non_camel_case_types)]
pub struct plf_field {
    field: plf_io::Field,
    kind: CString,
}

// The points are handed out as `float` triples: glam's Vec3 is three f32, `repr(C)`.
const _: () = assert!(std::mem::size_of::<Vec3>() == 12 && std::mem::align_of::<Vec3>() == 4);

fn error(status: plf_status, message: impl Into<String>) -> Box<plf_error> {
    let message = message.into().replace('\0', "\\0");
    Box::new(plf_error {
        status,
        message: CString::new(message).unwrap_or_default(),
    })
}

/// Run `body`; store its error (or a caught panic) in `err` when it is not null.
fn guarded(err: *mut *mut plf_error, body: impl FnOnce() -> Result<(), Box<plf_error>>) -> c_int {
    let outcome = catch_unwind(AssertUnwindSafe(body)).unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        Err(error(
            plf_status::Internal,
            format!("internal error (panic): {what}"),
        ))
    });
    match outcome {
        Ok(()) => plf_status::Ok as c_int,
        Err(e) => {
            let status = e.status as c_int;
            if !err.is_null() {
                // SAFETY: `err` is not null, and the caller passes a pointer to a writable
                // `plf_error*` (the header's contract).
                unsafe { *err = Box::into_raw(e) };
            }
            status
        }
    }
}

fn io_status(e: &plf_io::IoError) -> plf_status {
    match e {
        plf_io::IoError::Io { .. } => plf_status::Io,
        _ => plf_status::Format,
    }
}

fn core_error(e: &plf_core::Error) -> Box<plf_error> {
    error(plf_status::InvalidArgument, e.to_string())
}

/// The backends this library reads.
fn registry() -> Registry {
    // Three distinct, valid kinds: this cannot fail.
    Registry::of(&[plf_svd::BACKEND, plf_sh::BACKEND, plf_sg::BACKEND]).unwrap_or_default()
}

/// Open a `.plf` file.
///
/// `path` is a NUL-terminated UTF-8 path. On success stores a new field in `*field` (free it
/// with `plf_field_free`) and returns `PLF_STATUS_OK`; on failure leaves `*field` unchanged and
/// returns `PLF_STATUS_IO` (the file cannot be opened or read), `PLF_STATUS_FORMAT` (it is not a
/// valid `.plf` file of a backend this library links), `PLF_STATUS_NULL_ARGUMENT` or
/// `PLF_STATUS_INVALID_ARGUMENT` (a path that is not UTF-8), with the error in `*err` when
/// `err` is not null. The whole file is read and checked (lengths, checksum) before anything
/// is returned.
///
/// # Safety
/// `path` is null or a NUL-terminated string; `field` is null or points to a writable
/// `plf_field*`; `err` is null or points to a writable `plf_error*`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_open(
    path: *const c_char,
    field: *mut *mut plf_field,
    err: *mut *mut plf_error,
) -> c_int {
    guarded(err, || {
        if path.is_null() || field.is_null() {
            return Err(error(
                plf_status::NullArgument,
                "plf_field_open: path and field must not be null",
            ));
        }
        // SAFETY: `path` is not null and NUL-terminated (the caller's contract).
        let path = unsafe { CStr::from_ptr(path) };
        let path = path.to_str().map_err(|_| {
            error(
                plf_status::InvalidArgument,
                "plf_field_open: the path is not UTF-8",
            )
        })?;
        let f = plf_io::read_field(Path::new(path), &registry())
            .map_err(|e| error(io_status(&e), e.to_string()))?;
        let kind = CString::new(f.representation.kind()).unwrap_or_default();
        let boxed = Box::new(plf_field { field: f, kind });
        // SAFETY: `field` is not null and points to a writable `plf_field*`.
        unsafe { *field = Box::into_raw(boxed) };
        Ok(())
    })
}

/// Free a field opened by `plf_field_open`. Null is accepted and ignored. The pointers
/// `plf_field_positions`, `plf_field_normals` and `plf_field_kind` returned for it are invalid
/// afterwards.
///
/// # Safety
/// `field` is null or a field from `plf_field_open` not freed before, used by no other thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_free(field: *mut plf_field) {
    if !field.is_null() {
        // SAFETY: `field` came from `Box::into_raw` in `plf_field_open` and is freed once.
        drop(unsafe { Box::from_raw(field) });
    }
}

/// The field behind a `const plf_field*`, or None for null.
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
unsafe fn field_ref<'a>(field: *const plf_field) -> Option<&'a plf_field> {
    // SAFETY: null or a live field (the caller's contract).
    unsafe { field.as_ref() }
}

/// Number of points of the field (0 for null).
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_point_count(field: *const plf_field) -> usize {
    // SAFETY: forwarded contract.
    unsafe { field_ref(field) }.map_or(0, |f| f.field.points.len())
}

/// The positions of the field's points: `3 * plf_field_point_count(field)` floats, x y z per
/// point, world units; borrowed, valid until `plf_field_free(field)`. Null for a null field.
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_positions(field: *const plf_field) -> *const f32 {
    // SAFETY: forwarded contract.
    unsafe { field_ref(field) }.map_or(std::ptr::null(), |f| {
        f.field.points.positions().as_ptr().cast()
    })
}

/// The unit normals of the field's points: `3 * plf_field_point_count(field)` floats, borrowed
/// like `plf_field_positions`. Null for a null field.
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_normals(field: *const plf_field) -> *const f32 {
    // SAFETY: forwarded contract.
    unsafe { field_ref(field) }.map_or(std::ptr::null(), |f| {
        f.field.points.normals().as_ptr().cast()
    })
}

/// The field's backend kind, a NUL-terminated string (`"svd"`, `"sh"`, `"sg"`), borrowed like
/// `plf_field_positions`. Null for a null field.
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_kind(field: *const plf_field) -> *const c_char {
    // SAFETY: forwarded contract.
    unsafe { field_ref(field) }.map_or(std::ptr::null(), |f| f.kind.as_ptr())
}

/// What the field's colours are: 0 display values (show them as they are), 1 linear light
/// (pass them through the sRGB encoding before display); -1 for a null field.
///
/// # Safety
/// `field` is null or a live field from `plf_field_open`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_field_is_linear(field: *const plf_field) -> c_int {
    // SAFETY: forwarded contract.
    unsafe { field_ref(field) }.map_or(-1, |f| {
        c_int::from(f.field.encoding == plf_color::ColorEncoding::Linear)
    })
}

/// The checked arguments of a reconstruction call: the field, the eye, the output rows.
type Call<'a> = (&'a plf_field, Vec3, &'a mut [[f32; 3]]);

/// Check and read the common arguments of the reconstruction calls.
///
/// # Safety
/// As the calls' contracts.
unsafe fn reconstruction_args<'a>(
    field: *const plf_field,
    eye: *const f32,
    out_rgb: *mut f32,
    out_len: usize,
    rows: Option<usize>,
    what: &str,
) -> Result<Call<'a>, Box<plf_error>> {
    if field.is_null() || eye.is_null() || out_rgb.is_null() {
        return Err(error(
            plf_status::NullArgument,
            format!("{what}: field, eye and out_rgb must not be null"),
        ));
    }
    // SAFETY: `field` is not null and a live field (the caller's contract).
    let f = unsafe { &*field };
    // SAFETY: `eye` is not null and points to three floats.
    let e = unsafe { std::slice::from_raw_parts(eye, 3) };
    let eye = Vec3::new(e[0], e[1], e[2]);
    let rows = rows.unwrap_or(f.field.points.len());
    if out_len != 3 * rows {
        return Err(error(
            plf_status::InvalidArgument,
            format!(
                "{what}: out_len is {out_len} floats, the call writes 3 x {rows} = {}",
                3 * rows
            ),
        ));
    }
    if out_rgb.align_offset(std::mem::align_of::<f32>()) != 0 {
        return Err(error(
            plf_status::InvalidArgument,
            format!("{what}: out_rgb is not aligned for float"),
        ));
    }
    // SAFETY: `out_rgb` is not null, aligned, and holds `out_len` = 3 rows floats the caller
    // owns and no one else touches during the call; [f32; 3] has the layout of three floats.
    let out = unsafe { std::slice::from_raw_parts_mut(out_rgb.cast::<[f32; 3]>(), rows) };
    Ok((f, eye, out))
}

fn on_threads(
    threads: usize,
    repr: &dyn Representation,
    run: impl FnOnce(&dyn Representation, bool) -> plf_core::Result<()> + Send,
) -> Result<(), Box<plf_error>> {
    match threads {
        0 => run(repr, true).map_err(|e| core_error(&e)),
        1 => run(repr, false).map_err(|e| core_error(&e)),
        t => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| error(plf_status::Internal, format!("a pool of {t} threads: {e}")))?
            .install(|| run(repr, true))
            .map_err(|e| core_error(&e)),
    }
}

/// Reconstruct the colour of every point for one eye with the batch kernel.
///
/// `eye` is three floats, the eye position in world coordinates (finite). `out_rgb` is the
/// caller's buffer of `out_len` floats, which must be `3 * plf_field_point_count(field)`: RGB
/// per point, in the field's values (`plf_field_is_linear`). `threads`: 0 uses the library's
/// thread pool (every core), 1 the calling thread only, more a pool of that many threads made
/// for the call. The colours equal the Rust library's `reconstruct_all` to the bit, whatever
/// `threads`. Returns `PLF_STATUS_OK`, or `PLF_STATUS_NULL_ARGUMENT` /
/// `PLF_STATUS_INVALID_ARGUMENT` (a wrong `out_len`, a non-finite eye) with `*err` set.
///
/// # Safety
/// `field` is null or a live field; `eye` is null or three readable floats; `out_rgb` is null
/// or `out_len` writable floats; `err` is null or a writable `plf_error*`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_reconstruct_all(
    field: *const plf_field,
    eye: *const f32,
    out_rgb: *mut f32,
    out_len: usize,
    threads: usize,
    err: *mut *mut plf_error,
) -> c_int {
    guarded(err, || {
        // SAFETY: forwarded contract.
        let (f, eye, out) = unsafe {
            reconstruction_args(field, eye, out_rgb, out_len, None, "plf_reconstruct_all")
        }?;
        let points = &f.field.points;
        on_threads(threads, f.field.representation.as_ref(), |r, parallel| {
            if parallel {
                r.par_reconstruct_all(points, eye, out)
            } else {
                r.reconstruct_all(points, eye, out)
            }
        })
    })
}

/// Reconstruct the colours of the points `indices[0 .. count]` for one eye: `out_rgb` receives
/// RGB per listed point, `out_len` must be `3 * count`. On the calling thread. Returns as
/// `plf_reconstruct_all`, and `PLF_STATUS_INVALID_ARGUMENT` for an index past the last point.
///
/// # Safety
/// As `plf_reconstruct_all`, and `indices` is null or `count` readable `uint32_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_reconstruct_indices(
    field: *const plf_field,
    eye: *const f32,
    indices: *const u32,
    count: usize,
    out_rgb: *mut f32,
    out_len: usize,
    err: *mut *mut plf_error,
) -> c_int {
    guarded(err, || {
        if indices.is_null() && count > 0 {
            return Err(error(
                plf_status::NullArgument,
                "plf_reconstruct_indices: indices must not be null",
            ));
        }
        // SAFETY: forwarded contract.
        let (f, eye, out) = unsafe {
            reconstruction_args(
                field,
                eye,
                out_rgb,
                out_len,
                Some(count),
                "plf_reconstruct_indices",
            )
        }?;
        let idx: &[u32] = if count == 0 {
            &[]
        } else {
            // SAFETY: `indices` is not null and holds `count` readable u32 (the contract).
            unsafe { std::slice::from_raw_parts(indices, count) }
        };
        f.field
            .representation
            .reconstruct_indices(&f.field.points, eye, idx, out)
            .map_err(|e| core_error(&e))
    })
}

/// The error's category.
///
/// # Safety
/// `err` is null (returns `PLF_STATUS_OK`) or an error from this library not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_error_status(err: *const plf_error) -> plf_status {
    // SAFETY: null or a live error (the contract).
    unsafe { err.as_ref() }.map_or(plf_status::Ok, |e| e.status)
}

/// The error's message, a NUL-terminated UTF-8 string naming what is wrong and where; borrowed,
/// valid until `plf_error_free(err)`. An empty string for a null error.
///
/// # Safety
/// `err` is null or an error from this library not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_error_message(err: *const plf_error) -> *const c_char {
    // SAFETY: null or a live error (the contract).
    unsafe { err.as_ref() }.map_or(c"".as_ptr(), |e| e.message.as_ptr())
}

/// Free an error. Null is accepted and ignored.
///
/// # Safety
/// `err` is null or an error from this library not freed before.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn plf_error_free(err: *mut plf_error) {
    if !err.is_null() {
        // SAFETY: `err` came from `Box::into_raw` in this library and is freed once.
        drop(unsafe { Box::from_raw(err) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_header_equals_a_fresh_generation() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
        let mut fresh = Vec::new();
        cbindgen::Builder::new()
            .with_config(config)
            .with_src(dir.join("src/lib.rs"))
            .generate()
            .unwrap()
            .write(&mut fresh);
        let committed = std::fs::read(dir.join("include/plf.h")).unwrap_or_default();
        if std::env::var_os("PLF_WRITE_HEADER").is_some() {
            std::fs::write(dir.join("include/plf.h"), &fresh).unwrap();
            return;
        }
        assert!(
            committed == fresh,
            "bindings/c/include/plf.h is stale: regenerate it with PLF_WRITE_HEADER=1 cargo test -p plf-capi"
        );
    }

    #[test]
    fn errors_are_returned_for_null_arguments_and_missing_files_without_a_crash() {
        let mut err: *mut plf_error = std::ptr::null_mut();
        let mut field: *mut plf_field = std::ptr::null_mut();
        // SAFETY: valid pointers to locals, null where the test means null.
        unsafe {
            assert_eq!(
                plf_field_open(std::ptr::null(), &mut field, &mut err),
                plf_status::NullArgument as c_int
            );
            assert!(field.is_null() && !err.is_null());
            plf_error_free(err);
            err = std::ptr::null_mut();
            assert_eq!(
                plf_field_open(c"/nonexistent/x.plf".as_ptr(), &mut field, &mut err),
                plf_status::Io as c_int
            );
            let m = CStr::from_ptr(plf_error_message(err)).to_str().unwrap();
            assert!(m.contains("/nonexistent/x.plf"), "{m}");
            plf_error_free(err);
            // A null err is allowed.
            assert_eq!(
                plf_field_open(
                    c"/nonexistent/x.plf".as_ptr(),
                    &mut field,
                    std::ptr::null_mut()
                ),
                plf_status::Io as c_int
            );
            assert_eq!(plf_field_point_count(std::ptr::null()), 0);
            assert!(plf_field_kind(std::ptr::null()).is_null());
            let eye = [1.0f32, 2.0, 3.0];
            let mut out = [0.0f32; 3];
            err = std::ptr::null_mut();
            assert_eq!(
                plf_reconstruct_all(
                    std::ptr::null(),
                    eye.as_ptr(),
                    out.as_mut_ptr(),
                    3,
                    0,
                    &mut err
                ),
                plf_status::NullArgument as c_int
            );
            plf_error_free(err);
        }
    }
}
