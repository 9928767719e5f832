//! `plf._plf`: the native half of the `plf` Python package, on the workspace's own crates.
//!
//! Everything a Python user reaches goes through `python/plf/__init__.py`, which converts and
//! checks arrays (dtype, shape, contiguity) with messages naming the argument and documents
//! each function; this module takes arrays already in the layout it needs (C-contiguous
//! float32 `(N, 3)`, uint64 offsets) and checks their shapes again, since it can be called
//! directly.
//!
//! Errors become Python exceptions carrying the library's whole message: a file the system
//! refuses is the `OSError` subclass of its cause (`FileNotFoundError`, ...), a file that is not
//! valid in its format (truncated, damaged, of another kind) is [`FormatError`] (an `OSError`),
//! and invalid data or arguments are `ValueError` (a NaN colour names the point and the sample).
//! No panic crosses into Python: PyO3 turns one into `pyo3_runtime.PanicException`.
//!
//! Long work (reading, encoding, simulating, capturing, reconstructing) runs with the GIL
//! released, on the library's rayon thread pool.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadwriteArray2, PyUntypedArrayMethods,
};
use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{EncodeReport, PointCloud, SampleSet, SpecOptions};
use plf_eval::backends::{parse_spec, registry, split_spec};
use plf_eval::input::{
    DatasetArgs, Input, capture_source, encode_sample_chunks, simulation_source,
};
use plf_eval::simulate::SIMULATION_ENCODING;
use plf_io::IoError;
use plf_io::plf::{Compression, PointForm, WriteOptions};
use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _plf,
    FormatError,
    PyOSError,
    "A file that is not valid in its format: truncated, damaged (checksum), of a version or a backend this build does not read, or holding invalid data. The message names the file and what is wrong where."
);

/// A file layout from its names (`points`: f32 or compact; `compress`: none or zstd; `order`:
/// input or morton).
fn write_options(points: &str, compress: &str, order: &str) -> PyResult<WriteOptions> {
    let points = match points {
        "f32" => PointForm::F32,
        "compact" => PointForm::Compact,
        _ => {
            return Err(PyValueError::new_err(format!(
                "points: `{points}`: expected f32 or compact"
            )));
        }
    };
    let compression = match compress {
        "none" => Compression::None,
        "zstd" => Compression::Zstd,
        _ => {
            return Err(PyValueError::new_err(format!(
                "compress: `{compress}`: expected none or zstd"
            )));
        }
    };
    let order = order
        .parse::<plf_core::PointOrder>()
        .map_err(|e| PyValueError::new_err(format!("order: {e}")))?;
    Ok(WriteOptions {
        points,
        compression,
        order,
    })
}

/// The Python exception for a plf-io error, carrying `message`: by its cause.
fn io_error_with(e: &IoError, message: String) -> PyErr {
    match e {
        IoError::Io { source, .. } => std::io::Error::new(source.kind(), message).into(),
        IoError::Output { .. } => PyValueError::new_err(message),
        _ => FormatError::new_err(message),
    }
}

/// The Python exception for a plf-io error, with its message.
fn io_error(e: &IoError) -> PyErr {
    io_error_with(e, e.to_string())
}

/// The Python exception for a command error, with its whole chain of causes as the message: a
/// plf-io error in the chain decides the class; otherwise `OSError` for the system's refusals
/// and `ValueError` for everything else.
fn eval_error(e: &plf_eval::error::Error) -> PyErr {
    let message = e.report();
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<IoError>() {
            return io_error_with(io, message);
        }
        cause = c.source();
    }
    match e {
        plf_eval::error::Error::Io { .. } => PyOSError::new_err(message),
        _ => PyValueError::new_err(message),
    }
}

fn core_error(e: &plf_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Positions or normals of a cloud as a fresh `(N, 3)` float32 array.
fn vec3_array<'py>(py: Python<'py>, v: &[Vec3]) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = v.iter().flat_map(|p| p.to_array()).collect();
    let n = v.len();
    // A vector of 3N values always reshapes to (N, 3).
    flat.into_pyarray(py)
        .reshape([n, 3])
        .unwrap_or_else(|_| PyArray2::zeros(py, [n, 3], false))
}

/// Colours as a fresh `(N, 3)` float32 array, without copying them.
fn rgb_array<'py>(py: Python<'py>, v: Vec<[f32; 3]>) -> Bound<'py, PyArray2<f32>> {
    let n = v.len();
    v.into_flattened()
        .into_pyarray(py)
        .reshape([n, 3])
        .unwrap_or_else(|_| PyArray2::zeros(py, [n, 3], false))
}

/// An `(N, 3)` float32 argument as rows, naming it in the error.
fn rows3(name: &str, a: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<[f32; 3]>> {
    let shape = a.shape();
    if shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, 3), got {shape:?}"
        )));
    }
    let s = a.as_slice().map_err(|_| {
        PyValueError::new_err(format!("{name}: expected a C-contiguous float32 array"))
    })?;
    Ok(s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn eye_of(eye: [f32; 3]) -> Vec3 {
    Vec3::from_array(eye)
}

/// Run `f` on a rayon pool of `threads` threads (`None`: the library's global pool).
fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> plf_core::Result<T> + Send,
) -> PyResult<T> {
    match threads {
        None => f().map_err(|e| core_error(&e)),
        Some(0) => Err(PyValueError::new_err(
            "threads: must be at least 1 (or None)",
        )),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| PyOSError::new_err(format!("threads: {e}")))?
            .install(f)
            .map_err(|e| core_error(&e)),
    }
}

fn encoding_of(name: &str, what: &str) -> PyResult<ColorEncoding> {
    name.parse::<ColorEncoding>()
        .map_err(|e| PyValueError::new_err(format!("{what}: `{name}`: {e} (display or linear)")))
}

/// A point light field: points (positions, unit normals) and one backend's representation.
#[pyclass(module = "plf", frozen, name = "Field")]
struct PyField {
    field: plf_io::Field,
    bytes: OnceLock<u64>,
}

impl PyField {
    fn new(field: plf_io::Field) -> Self {
        Self {
            field,
            bytes: OnceLock::new(),
        }
    }

    fn check_out(&self, out: &PyReadwriteArray2<'_, f32>) -> PyResult<()> {
        let n = self.field.points.len();
        if out.shape() != [n, 3] {
            return Err(PyValueError::new_err(format!(
                "out: expected shape ({n}, 3), got {:?}",
                out.shape()
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl PyField {
    /// Number of points.
    fn __len__(&self) -> usize {
        self.field.points.len()
    }

    /// `<plf.Field N points, parameters (values)>`.
    fn __repr__(&self) -> String {
        format!(
            "<plf.Field {} points, {} ({} values)>",
            self.field.points.len(),
            self.field.representation.describe(),
            self.field.encoding
        )
    }

    /// The backend kind (`"svd"`, `"sh"`, `"sg"`).
    #[getter]
    fn kind(&self) -> &'static str {
        self.field.representation.kind()
    }

    /// Where the field came from (a scene, a dataset, arrays).
    #[getter]
    fn source(&self) -> &str {
        &self.field.source
    }

    /// What the colour values mean: `"display"` or `"linear"`.
    #[getter]
    fn encoding(&self) -> String {
        self.field.encoding.to_string()
    }

    /// Positions, a fresh `(N, 3)` float32 array.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        vec3_array(py, self.field.points.positions())
    }

    /// Unit normals, a fresh `(N, 3)` float32 array.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        vec3_array(py, self.field.points.normals())
    }

    /// Bytes of the `.plf` file `write(path)` writes (f32 points, no compression).
    #[getter]
    fn nbytes(&self, py: Python<'_>) -> PyResult<u64> {
        if let Some(&b) = self.bytes.get() {
            return Ok(b);
        }
        let b = py
            .detach(|| plf_io::plf::to_bytes(&self.field, Path::new("<memory>")))
            .map_err(|e| io_error(&e))?
            .len() as u64;
        Ok(*self.bytes.get_or_init(|| b))
    }

    /// Bytes of the representation's payload alone.
    #[getter]
    fn payload_nbytes(&self) -> u64 {
        self.field.representation.stored_bytes()
    }

    /// The representation's parameters in words.
    fn describe(&self) -> String {
        self.field.representation.describe()
    }

    /// Per colour channel, what the backend reports of it (`inspect`): name, then figures.
    fn channels<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.field
            .representation
            .channel_summary()
            .into_iter()
            .map(|c| {
                let d = PyDict::new(py);
                d.set_item("channel", c.channel)?;
                for (k, v) in c.figures {
                    d.set_item(k, v)?;
                }
                Ok(d)
            })
            .collect()
    }

    /// Write the field to a `.plf` file, atomically (a failed write leaves any earlier file
    /// intact). `points`: `"f32"` (exact) or `"compact"` (positions as 16-bit offsets in the
    /// bounding box, normals octahedral); `compress`: `"none"` or `"zstd"` (the payload
    /// entropy-coded); `order`: `"input"` (the field's point order) or `"morton"` (the points
    /// sorted along the Morton curve, so that neighbours compress together; every point keeps
    /// its colours, only its index changes). Raises `OSError` when the system refuses the write
    /// and `ValueError` for an unknown form.
    #[pyo3(signature = (path, points = "f32", compress = "none", order = "input"))]
    fn write(
        &self,
        py: Python<'_>,
        path: PathBuf,
        points: &str,
        compress: &str,
        order: &str,
    ) -> PyResult<()> {
        let options = write_options(points, compress, order)?;
        py.detach(|| plf_io::plf::write_field_with(&path, &self.field, &options))
            .map_err(|e| io_error(&e))
    }

    /// The colour of every point seen from `eye` (world coordinates, three finite numbers), by
    /// the batch kernel: a new `(N, 3)` float32 array in the field's values (`encoding`), or,
    /// given `out` (a C-contiguous writable float32 `(N, 3)` array), written there and `None`
    /// returned. `threads`: `None` (the library's thread pool, every core), 1 (this thread) or
    /// a count. The GIL is released meanwhile. Bit-identical to `plf-eval reconstruct` and to
    /// the library's `reconstruct_all`. Raises `ValueError` for a non-finite eye or a wrong
    /// `out`.
    #[pyo3(signature = (eye, out = None, threads = None))]
    fn reconstruct<'py>(
        &self,
        py: Python<'py>,
        eye: [f32; 3],
        out: Option<PyReadwriteArray2<'py, f32>>,
        threads: Option<usize>,
    ) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        let (f, eye) = (&self.field, eye_of(eye));
        let run = |buf: &mut [[f32; 3]]| {
            py.detach(|| match threads {
                Some(1) => f
                    .representation
                    .reconstruct_all(&f.points, eye, buf)
                    .map_err(|e| core_error(&e)),
                t => with_threads(t, || {
                    f.representation.par_reconstruct_all(&f.points, eye, buf)
                }),
            })
        };
        match out {
            Some(mut o) => {
                self.check_out(&o)?;
                let flat = o.as_slice_mut().map_err(|_| {
                    PyValueError::new_err("out: expected a C-contiguous writable float32 array")
                })?;
                let (rows, _) = flat.as_chunks_mut::<3>();
                run(rows)?;
                Ok(None)
            }
            None => {
                let mut buf = vec![[0.0f32; 3]; f.points.len()];
                run(&mut buf)?;
                Ok(Some(rgb_array(py, buf)))
            }
        }
    }

    /// `reconstruct` for each row of `eyes` (`(E, 3)` float32): an `(E, N, 3)` float32 array.
    #[pyo3(signature = (eyes, threads = None))]
    fn reconstruct_many<'py>(
        &self,
        py: Python<'py>,
        eyes: PyReadonlyArray2<'py, f32>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let eyes = rows3("eyes", &eyes)?;
        let f = &self.field;
        let n = f.points.len();
        let mut buf = vec![[0.0f32; 3]; n * eyes.len()];
        py.detach(|| {
            with_threads(threads, || {
                for (e, part) in eyes.iter().zip(buf.chunks_mut(n.max(1))) {
                    f.representation
                        .par_reconstruct_all(&f.points, eye_of(*e), part)?;
                }
                Ok(())
            })
        })?;
        let e = eyes.len();
        buf.into_flattened()
            .into_pyarray(py)
            .reshape([e, n, 3])
            .map_err(|err| PyValueError::new_err(err.to_string()))
    }

    /// The colours of the points `indices` (uint32) from `eye`: an `(len(indices), 3)` array.
    /// Raises `ValueError` for an index past the end.
    #[pyo3(signature = (indices, eye))]
    fn reconstruct_indices<'py>(
        &self,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, u32>,
        eye: [f32; 3],
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let idx = indices
            .as_slice()
            .map_err(|_| PyValueError::new_err("indices: expected a contiguous uint32 array"))?;
        let f = &self.field;
        let mut buf = vec![[0.0f32; 3]; idx.len()];
        py.detach(|| {
            f.representation
                .reconstruct_indices(&f.points, eye_of(eye), idx, &mut buf)
        })
        .map_err(|e| core_error(&e))?;
        Ok(rgb_array(py, buf))
    }

    /// Export the field as a Gaussian-splatting PLY (the 3DGS viewers' layout, display values)
    /// at `path`, atomically: an SH field of order <= 3 in display values converts exactly, any
    /// other is refitted to degree-3 SH from its own reconstruction. Returns a dict: `gaussians`,
    /// `method` (`"exact"` or `"refitted"`), and for a refit its `reason` and `rms` (the RMS
    /// difference, display values, between the refit and the field). Raises `OSError` when the
    /// write is refused.
    fn export_3dgs<'py>(&self, py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
        use plf_eval::backends::gaussian_splatting::{ExportMethod, export_3dgs};
        let f = &self.field;
        let (splats, method) = py
            .detach(|| {
                let (mut splats, method) =
                    export_3dgs(f.representation.as_ref(), &f.points, f.encoding)?;
                plf_eval::export::size_splats(&mut splats, &f.points);
                plf_eval::export::write_splats(&path, &splats)
                    .map_err(plf_eval::error::Error::from)?;
                Ok::<_, plf_eval::error::Error>((splats.len(), method))
            })
            .map_err(|e| eval_error(&e))?;
        let d = PyDict::new(py);
        d.set_item("gaussians", splats)?;
        match method {
            ExportMethod::Exact => d.set_item("method", "exact")?,
            ExportMethod::Refitted { reason, rms } => {
                d.set_item("method", "refitted")?;
                d.set_item("reason", reason)?;
                d.set_item("rms", rms)?;
            }
        }
        Ok(d)
    }

    /// A field of `n` points whose point i is this field's point i mod len (positions shifted
    /// per copy): for timing reconstruction at scale, as `plf-eval bench` does.
    fn tiled(&self, py: Python<'_>, n: usize) -> PyResult<PyField> {
        let f = &self.field;
        let (points, representation) = py
            .detach(|| plf_eval::bench::tile(&f.points, f.representation.as_ref(), n))
            .map_err(|e| eval_error(&e))?;
        Ok(PyField::new(plf_io::Field {
            points,
            representation,
            source: format!("{} (tiled to {n} points)", f.source),
            encoding: f.encoding,
        }))
    }
}

/// Read a `.plf` file.
#[pyfunction]
fn read(py: Python<'_>, path: PathBuf) -> PyResult<PyField> {
    let field = py
        .detach(|| plf_io::read_field(&path, &registry()))
        .map_err(|e| io_error(&e))?;
    Ok(PyField::new(field))
}

fn report_dict<'py>(
    py: Python<'py>,
    r: &EncodeReport,
    seconds: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("points", r.points)?;
    d.set_item("samples", r.samples)?;
    d.set_item("dropped_below_horizon", r.dropped_below_horizon)?;
    d.set_item("points_without_samples", r.points_without_samples)?;
    d.set_item("points_single_site", r.points_single_site)?;
    d.set_item("points_collinear", r.points_collinear)?;
    d.set_item("duplicates_merged", r.duplicates_merged)?;
    d.set_item("targets", r.targets)?;
    d.set_item("seconds", seconds)?;
    Ok(d)
}

/// The encoder of `backend`, a specification optionally followed by its options as `plf-eval
/// encode --backend` takes it (`"sg:2 quantize=q8"`), with `options` set on top: the bare
/// specification, the options and the encoder.
fn encoder_of(
    backend: &str,
    options: &[(String, String)],
) -> PyResult<(String, SpecOptions, Box<dyn plf_core::Encoder>)> {
    let (spec, own) = split_spec(backend);
    let mut spec_options: SpecOptions = own.parse().map_err(|e| core_error(&e))?;
    for (k, v) in options {
        spec_options.set(k, v);
    }
    let encoder = parse_spec(spec, &spec_options).map_err(|e| core_error(&e))?;
    Ok((spec.to_owned(), spec_options, encoder))
}

/// Encode flat sample arrays with a backend (see `plf.encode`, which checks and converts them).
#[pyfunction]
#[pyo3(signature = (positions, normals, offsets, directions, colours, backend, options, color_space, encoding, source, quiet))]
#[allow(clippy::too_many_arguments)]
fn encode<'py>(
    py: Python<'py>,
    positions: PyReadonlyArray2<'py, f32>,
    normals: PyReadonlyArray2<'py, f32>,
    offsets: PyReadonlyArray1<'py, u64>,
    directions: PyReadonlyArray2<'py, f32>,
    colours: PyReadonlyArray2<'py, f32>,
    backend: &str,
    options: Vec<(String, String)>,
    color_space: &str,
    encoding: &str,
    source: String,
    quiet: bool,
) -> PyResult<(PyField, Bound<'py, PyDict>)> {
    let to = encoding_of(color_space, "color_space")?;
    let from = encoding_of(encoding, "encoding")?;
    let (_, _, encoder) = encoder_of(backend, &options)?;
    let v = |name: &str, a: &PyReadonlyArray2<'py, f32>| -> PyResult<Vec<Vec3>> {
        Ok(rows3(name, a)?.into_iter().map(Vec3::from_array).collect())
    };
    let (p, n, d) = (
        v("positions", &positions)?,
        v("normals", &normals)?,
        v("directions", &directions)?,
    );
    let c = rows3("colours", &colours)?;
    let o = offsets
        .as_slice()
        .map_err(|_| PyValueError::new_err("offsets: expected a contiguous uint64 array"))?
        .iter()
        .map(|&x| usize::try_from(x))
        .collect::<Result<Vec<usize>, _>>()
        .map_err(|_| PyValueError::new_err("offsets: a value exceeds this machine's usize"))?;
    let t = Instant::now();
    let (field, report) = py
        .detach(|| {
            let cloud = PointCloud::new(p, n)?;
            let points = cloud.len();
            let set = SampleSet::new(cloud, o, d, c)?;
            encode_sample_chunks(
                encoder.as_ref(),
                &mut std::iter::once(Ok(set)),
                points,
                source,
                from,
                to,
                quiet,
            )
        })
        .map_err(|e| core_error(&e))?;
    let seconds = t.elapsed().as_secs_f64();
    let report = report_dict(py, &report, seconds)?;
    Ok((PyField::new(field), report))
}

/// A sample set as the dict of arrays `plf.encode` takes, with its source and encoding.
fn samples_dict<'py>(
    py: Python<'py>,
    set: &SampleSet,
    source: String,
    encoding: ColorEncoding,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("positions", vec3_array(py, set.points().positions()))?;
    d.set_item("normals", vec3_array(py, set.points().normals()))?;
    let offsets: Vec<u64> = set.offsets().iter().map(|&o| o as u64).collect();
    d.set_item("offsets", offsets.into_pyarray(py))?;
    let (mut dirs, mut cols) = (Vec::new(), Vec::new());
    for i in 0..set.point_count() {
        let (dd, cc) = set.point_samples(i);
        dirs.extend_from_slice(dd);
        cols.extend_from_slice(cc);
    }
    d.set_item("directions", vec3_array(py, &dirs))?;
    d.set_item("colours", rgb_array(py, cols))?;
    d.set_item("source", source)?;
    d.set_item("encoding", encoding.to_string())?;
    Ok(d)
}

/// Capture a dataset folder's split into sample arrays (see `plf.capture`).
#[pyfunction]
#[pyo3(signature = (dataset_dir, split, truth, no_manifest, allow_outside, encoding, orient_normals))]
#[allow(clippy::too_many_arguments)]
fn capture<'py>(
    py: Python<'py>,
    dataset_dir: PathBuf,
    split: &str,
    truth: bool,
    no_manifest: bool,
    allow_outside: bool,
    encoding: &str,
    orient_normals: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let to = encoding_of(encoding, "encoding")?;
    let args = DatasetArgs {
        no_manifest,
        allow_outside,
        orient_normals,
    };
    let (set, views, report, eyes, orientation) = py
        .detach(|| {
            let mut d = plf_io::capture::Dataset::load_with(&dataset_dir, split, &args.options())?;
            if truth {
                d.sampling = plf_io::capture::Sampling::GroundTruth;
            }
            let eyes: Vec<Vec3> = d.views.iter().map(|v| v.position).collect();
            let (set, views, report) = d.capture()?;
            let set = set
                .map_values(|v| plf_io::capture::CAPTURE_ENCODING.convert(to, v))
                .map_err(|e| IoError::Data {
                    path: dataset_dir.clone(),
                    source: e,
                })?;
            Ok::<_, IoError>((set, views, report, eyes, d.orientation))
        })
        .map_err(|e| io_error(&e))?;
    let d = samples_dict(py, &set, capture_source(&dataset_dir, split), to)?;
    d.set_item("views", views.into_pyarray(py))?;
    d.set_item("eyes", vec3_array(py, &eyes))?;
    let r = PyDict::new(py);
    r.set_item("points", report.points)?;
    r.set_item("views", report.views)?;
    r.set_item("pairs", report.pairs)?;
    r.set_item("samples", report.samples)?;
    r.set_item("facing", report.facing)?;
    r.set_item("frame", report.frame)?;
    r.set_item("alpha", report.alpha)?;
    r.set_item("depth", report.depth)?;
    r.set_item("mesh_depth", report.mesh_depth)?;
    r.set_item("points_without_samples", report.points_without_samples)?;
    r.set_item("warnings", report.warnings())?;
    if let Some(o) = orientation {
        let od = PyDict::new(py);
        od.set_item("points", o.points)?;
        od.set_item("flipped", o.flipped)?;
        od.set_item("unseen", o.unseen)?;
        r.set_item("orientation", od)?;
    }
    d.set_item("report", r)?;
    Ok(d)
}

/// Simulate a scene file, or the embedded sphere, into sample arrays (see `plf.simulate`).
#[pyfunction]
#[pyo3(signature = (scene, encoding, quiet))]
fn simulate<'py>(
    py: Python<'py>,
    scene: Option<PathBuf>,
    encoding: &str,
    quiet: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let to = encoding_of(encoding, "encoding")?;
    let input = Input::new(scene.as_deref(), &DatasetArgs::default());
    if matches!(input, Input::Dataset(..) | Input::Samples(_)) {
        return Err(PyValueError::new_err(format!(
            "{input}: not a scene file (.toml); plf.capture reads a dataset folder"
        )));
    }
    let (set, source) = py
        .detach(|| {
            let s = input
                .scene(usize::MAX)?
                .ok_or_else(|| plf_eval::error::Error::input("not a scene"))?;
            // One chunk: the sample set exactly as the simulator built it.
            let mut set = SampleSet::default();
            for c in plf_eval::simulate::simulate_chunks(&s, s.len().max(1), quiet) {
                set = c?.samples;
            }
            let set = set.map_values(|v| SIMULATION_ENCODING.convert(to, v))?;
            Ok::<_, plf_eval::error::Error>((set, simulation_source(&s, &input)))
        })
        .map_err(|e| eval_error(&e))?;
    samples_dict(py, &set, source, to)
}

/// Encode one shard of an input into a part file (see `plf.distributed`): what
/// `plf-eval encode INPUT --shard I/N -o PART` does. Returns a dict of the shard's figures.
#[pyfunction]
#[pyo3(signature = (input, backend, options, index, shards, output, color_space, chunk_points, no_manifest, allow_outside, orient_normals))]
#[allow(clippy::too_many_arguments)]
fn encode_shard<'py>(
    py: Python<'py>,
    input: Option<PathBuf>,
    backend: &str,
    options: Vec<(String, String)>,
    index: u32,
    shards: u32,
    output: PathBuf,
    color_space: &str,
    chunk_points: usize,
    no_manifest: bool,
    allow_outside: bool,
    orient_normals: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let to = encoding_of(color_space, "color_space")?;
    if shards == 0 || index >= shards {
        return Err(PyValueError::new_err(format!(
            "shard {index} of {shards}: expected 0 <= index < shards"
        )));
    }
    let (backend, spec_options, encoder) = encoder_of(backend, &options)?;
    let backend = backend.as_str();
    let args = DatasetArgs {
        no_manifest,
        allow_outside,
        orient_normals,
    };
    let t = Instant::now();
    let part = py
        .detach(|| {
            let input = Input::new(input.as_deref(), &args);
            plf_io::files::check_output_file(&output, &input.files())?;
            let part = input.encode_shard(
                encoder.as_ref(),
                backend,
                &spec_options,
                (index, shards),
                chunk_points.max(1),
                true,
                to,
            )?;
            plf_io::part::write_part(&output, &part)?;
            Ok::<_, plf_eval::error::Error>(part)
        })
        .map_err(|e| eval_error(&e))?;
    let d = PyDict::new(py);
    d.set_item("index", part.index)?;
    d.set_item("shards", part.shards)?;
    d.set_item("start", part.start)?;
    d.set_item("end", part.end)?;
    d.set_item("samples", part.report[1])?;
    d.set_item("seconds", t.elapsed().as_secs_f64())?;
    d.set_item("part", output)?;
    Ok(d)
}

/// Merge part files into a `.plf` file: what `plf-eval merge PARTS -o OUTPUT` does. Returns
/// a dict of the merged field's figures.
#[pyfunction]
#[pyo3(signature = (parts, output, points = "f32", compress = "none", order = "input"))]
fn merge<'py>(
    py: Python<'py>,
    parts: Vec<PathBuf>,
    output: PathBuf,
    points: &str,
    compress: &str,
    order: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let options = write_options(points, compress, order)?;
    let t = Instant::now();
    let (report, bytes) = py
        .detach(|| {
            plf_io::files::check_output_file(&output, &parts)?;
            let checked = plf_eval::commands::merge::check_parts(&parts)?;
            let (field, report) = plf_eval::commands::merge::merge_parts(&checked)?;
            plf_io::plf::write_field_with(&output, &field, &options)?;
            let bytes = std::fs::metadata(&output).map(|m| m.len()).unwrap_or(0);
            Ok::<_, plf_eval::error::Error>((report, bytes))
        })
        .map_err(|e| eval_error(&e))?;
    let d = report_dict(py, &report, t.elapsed().as_secs_f64())?;
    d.set_item("bytes", bytes)?;
    d.set_item("output", output)?;
    Ok(d)
}

/// The backend specification forms and options, as `plf-eval encode --help` lists them.
#[pyfunction]
fn backends_help() -> String {
    plf_eval::backends::spec_help()
}

/// The native module.
#[pymodule]
fn _plf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyField>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(capture, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(backends_help, m)?)?;
    m.add_function(wrap_pyfunction!(encode_shard, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add("FormatError", m.py().get_type::<FormatError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
