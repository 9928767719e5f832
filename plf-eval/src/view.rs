//! The interactive viewer's server (`plf-eval view`): one page, the three.js modules it imports,
//! and the fields it was given; for each eye the page asks for, every point's colour from the
//! batch kernel, as 8-bit display RGB (or f16).
//!
//! Routes (GET only; anything else is a 4xx):
//!
//! - `/`, `/viewer.js`, `/three/<module>.js`: the page and its modules (embedded in the binary);
//! - `/api/fields`: JSON, one object per field (name, kind, parameters, points, bytes, point
//!   spacing, bounding sphere);
//! - `/api/field/<i>/points`, `/api/field/<i>/normals`: positions and unit normals,
//!   little-endian f32, 3 per point;
//! - `/api/field/<i>/radii`: each point's splat radius in world units, little-endian f32, one
//!   per point (the CPU renderer's, [`crate::render::SplatParams::for_cloud`]);
//! - `/api/field/<i>/colours?eye=X,Y,Z&seq=K[&client=C][&mean=1][&format=u8|f16]`: the colours
//!   for that eye, 3 bytes per point (u8) or 3 little-endian f16; `mean=1` gives the
//!   view-independent mean (the hemisphere average of each point's colour) instead. The
//!   header `X-Reconstruct-Ms` says how long the kernel took.
//!
//! Coalescing: the page keeps one colour request in flight per field and sends only the newest
//! eye when it returns; the server also remembers the newest `seq` each `client` sent per field
//! and answers an older request that is still waiting with `204` (`X-Superseded`) instead of
//! computing it, so a burst of eyes never queues stale work.

use std::collections::HashMap;
use std::io::Read;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use plf_core::glam::Vec3;
use plf_core::{PointCloud, Representation};
use plf_io::Field;
use tiny_http::{Header, Method, Request, Response, Server, StatusCode};

use crate::error::{Error, Result};

include!(concat!(env!("OUT_DIR"), "/viewer_assets.rs"));

/// The page.
const INDEX_HTML: &str = include_str!("../viewer/index.html");
/// The page's script.
const VIEWER_JS: &str = include_str!("../viewer/viewer.js");

/// Largest request body accepted: the API takes none, so anything bigger than a few headers'
/// worth is refused with 413 before it is read.
pub const MAX_BODY_BYTES: usize = 4096;
/// Largest request target (path and query) accepted.
pub const MAX_URL_BYTES: usize = 2048;
/// Local directions (upper hemisphere) the mean colour of a point is averaged over.
pub const MEAN_DIRECTIONS: usize = 64;

/// One field the viewer shows.
pub struct ViewField {
    /// A short name (the file name).
    pub name: String,
    /// The field.
    pub field: Field,
    /// Bytes of the file it came from.
    pub file_bytes: u64,
    /// The typical spacing of the points ([`plf_core::point_spacing`]).
    pub spacing: f32,
    /// Each point's splat radius, world units: the CPU renderer's, from the distance to its
    /// neighbours ([`crate::render::SplatParams::for_cloud`]).
    pub radii: Vec<f32>,
    /// The view-independent mean colours, computed on first request.
    mean: OnceLock<Vec<[f32; 3]>>,
    /// The newest `seq` each client asked of this field.
    latest: Mutex<HashMap<String, u64>>,
}

impl ViewField {
    /// A field to serve, with its point spacing and splat radii measured.
    pub fn new(name: String, field: Field, file_bytes: u64) -> Self {
        let radii = crate::render::SplatParams::for_cloud(&field.points).radii;
        Self::with_radii(name, field, file_bytes, radii)
    }

    /// A field to serve with the splat radii given (world units, one per point; a field
    /// tiled for `--tile` repeats its own points' radii, whose copies lie on top of one
    /// another).
    ///
    /// # Panics
    /// When `radii` has not one entry per point.
    pub fn with_radii(name: String, field: Field, file_bytes: u64, radii: Vec<f32>) -> Self {
        assert_eq!(
            radii.len(),
            field.points.len(),
            "ViewField::with_radii: one radius per point"
        );
        let spacing = plf_core::point_spacing(field.points.positions());
        Self {
            name,
            field,
            file_bytes,
            spacing,
            radii,
            mean: OnceLock::new(),
            latest: Mutex::new(HashMap::new()),
        }
    }

    fn info(&self, index: usize) -> serde_json::Value {
        let p = self.field.points.positions();
        let (lo, hi) = p.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &q| (lo.min(q), hi.max(q)),
        );
        let centre = if p.is_empty() {
            Vec3::ZERO
        } else {
            (lo + hi) * 0.5
        };
        let radius = p.iter().map(|&q| q.distance(centre)).fold(0.0f32, f32::max);
        let n = self.field.points.len();
        serde_json::json!({
            "index": index,
            "name": self.name,
            "kind": self.field.representation.kind(),
            "describe": self.field.representation.describe(),
            "points": n,
            "file_bytes": self.file_bytes,
            "bytes_per_point": self.file_bytes as f64 / n.max(1) as f64,
            "encoding": self.field.encoding.to_string(),
            "source": self.field.source,
            "spacing": self.spacing,
            "centre": centre.to_array(),
            "radius": radius,
        })
    }

    /// Whether a request of `client` with `seq` is still the newest; registers it if so.
    fn register(&self, client: &str, seq: u64) -> bool {
        let mut latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        let newest = latest.entry(client.to_owned()).or_insert(seq);
        if seq >= *newest {
            *newest = seq;
            true
        } else {
            false
        }
    }

    fn is_latest(&self, client: &str, seq: u64) -> bool {
        let latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest.get(client).is_none_or(|&s| s <= seq)
    }

    /// Display-value colours for `eye`, or the mean colours.
    fn colours(&self, eye: Vec3, mean: bool) -> plf_core::Result<Vec<[f32; 3]>> {
        let f = &self.field;
        let mut out = if mean {
            self.mean
                .get_or_init(|| mean_colours(f.representation.as_ref(), &f.points))
                .clone()
        } else {
            let mut out = vec![[0.0f32; 3]; f.points.len()];
            f.representation
                .par_reconstruct_all(&f.points, eye, &mut out)?;
            out
        };
        crate::output::into_display(f.encoding, &mut out);
        Ok(out)
    }
}

/// The hemisphere average of every point's colour: [`MEAN_DIRECTIONS`] local directions of the
/// upper hemisphere on the simulator's Fibonacci lattice ([`crate::scene::fibonacci`], uniform
/// in solid angle), each through `reconstruct_local`.
pub fn mean_colours(repr: &dyn Representation, cloud: &PointCloud) -> Vec<[f32; 3]> {
    let dirs = crate::scene::fibonacci(MEAN_DIRECTIONS, true);
    use rayon::prelude::*;
    (0..cloud.len().min(repr.point_count()))
        .into_par_iter()
        .map(|i| {
            let mut s = [0.0f32; 3];
            for &d in &dirs {
                let c = repr.reconstruct_local(i, d);
                for k in 0..3 {
                    s[k] += c[k];
                }
            }
            s.map(|v| v / MEAN_DIRECTIONS as f32)
        })
        .collect()
}

/// How colours travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColourFormat {
    /// 8-bit display values, 3 bytes a point (the nearest step, clamped to [0, 1]).
    U8,
    /// IEEE half floats, little-endian, 6 bytes a point (unclamped display values).
    F16,
}

/// The bytes of display colours in `format`.
pub fn colour_bytes(colours: &[[f32; 3]], format: ColourFormat) -> Vec<u8> {
    match format {
        ColourFormat::U8 => colours
            .iter()
            .flatten()
            .map(|&v| plf_color::display_to_u8(v))
            .collect(),
        ColourFormat::F16 => colours
            .iter()
            .flatten()
            .flat_map(|&v| half::f16::from_f32(v).to_le_bytes())
            .collect(),
    }
}

/// A parsed colour request.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourQuery {
    /// The eye, world coordinates.
    pub eye: Vec3,
    /// The client's sequence number of this eye.
    pub seq: u64,
    /// The client (a page load).
    pub client: String,
    /// The mean colours instead of the eye's.
    pub mean: bool,
    /// The format.
    pub format: ColourFormat,
}

/// Parse the query of a colour request.
///
/// # Errors
/// A message naming the parameter: a missing or malformed eye (three finite numbers), a
/// malformed `seq`, an unknown parameter or format.
pub fn parse_colour_query(query: &str) -> std::result::Result<ColourQuery, String> {
    let mut q = ColourQuery {
        eye: Vec3::ZERO,
        seq: 0,
        client: String::new(),
        mean: false,
        format: ColourFormat::U8,
    };
    let mut eye = None;
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let v = v.replace("%2C", ",").replace("%2c", ",");
        match k {
            "eye" => {
                let parts: Vec<f32> = v
                    .split(',')
                    .map(|s| s.parse::<f32>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| format!("eye `{v}`: expected three numbers X,Y,Z"))?;
                match parts[..] {
                    [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => {
                        eye = Some(Vec3::new(x, y, z));
                    }
                    _ => return Err(format!("eye `{v}`: expected three finite numbers X,Y,Z")),
                }
            }
            "seq" => {
                q.seq = v
                    .parse()
                    .map_err(|_| format!("seq `{v}`: expected a non-negative integer"))?;
            }
            "client" => {
                if v.len() > 64 || !v.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
                    return Err("client: expected up to 64 letters, digits or '-'".into());
                }
                q.client = v;
            }
            "mean" => q.mean = matches!(v.as_str(), "1" | "true"),
            "format" => {
                q.format = match v.as_str() {
                    "u8" => ColourFormat::U8,
                    "f16" => ColourFormat::F16,
                    _ => return Err(format!("format `{v}`: expected u8 or f16")),
                }
            }
            _ => return Err(format!("unknown parameter `{k}`")),
        }
    }
    q.eye = match (eye, q.mean) {
        (Some(e), _) => e,
        (None, true) => Vec3::ZERO,
        (None, false) => return Err("eye: missing (eye=X,Y,Z)".into()),
    };
    Ok(q)
}

/// The viewer's state: the fields, and the page's files.
pub struct Viewer {
    fields: Vec<ViewField>,
    up: Vec3,
}

type Reply = Response<std::io::Cursor<Vec<u8>>>;

fn header(name: &str, value: &str) -> Header {
    // Names and values here are ASCII literals or numbers: always valid.
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("an ASCII header")
}

fn reply(status: u16, content_type: &str, body: Vec<u8>) -> Reply {
    // Every body's length is known: sent with Content-Length, never chunked.
    Response::from_data(body)
        .with_chunked_threshold(usize::MAX)
        .with_status_code(StatusCode(status))
        .with_header(header("Content-Type", content_type))
        .with_header(header("Cache-Control", "no-store"))
        .with_header(header("X-Content-Type-Options", "nosniff"))
}

fn error_reply(status: u16, message: &str) -> Reply {
    reply(
        status,
        "text/plain; charset=utf-8",
        format!("{message}\n").into_bytes(),
    )
}

impl Viewer {
    /// A viewer of these fields, with +Z up on screen.
    pub fn new(fields: Vec<ViewField>) -> Self {
        Self {
            fields,
            up: Vec3::Z,
        }
    }

    /// The world axis the page keeps up on screen.
    #[must_use]
    pub fn with_up(self, up: Vec3) -> Self {
        Self { up, ..self }
    }

    /// The fields.
    pub fn fields(&self) -> &[ViewField] {
        &self.fields
    }

    /// The answer to a GET of `url` (path and query).
    pub fn answer(&self, url: &str) -> Reply {
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        match path {
            "/" | "/index.html" => reply(200, "text/html; charset=utf-8", INDEX_HTML.into()),
            "/viewer.js" => reply(200, "text/javascript; charset=utf-8", VIEWER_JS.into()),
            // Browsers ask for it; there is none.
            "/favicon.ico" => reply(204, "image/x-icon", Vec::new()),
            "/api/fields" => {
                let list: Vec<_> = self
                    .fields
                    .iter()
                    .enumerate()
                    .map(|(i, f)| f.info(i))
                    .collect();
                let v = serde_json::json!({"fields": list, "three": THREE_VERSION, "up": self.up.to_array()});
                reply(200, "application/json", v.to_string().into_bytes())
            }
            _ => {
                if let Some(name) = path.strip_prefix("/three/") {
                    return match THREE_MODULES.iter().find(|(n, _)| *n == name) {
                        Some((_, bytes)) => {
                            reply(200, "text/javascript; charset=utf-8", bytes.to_vec())
                        }
                        None => error_reply(404, "not found"),
                    };
                }
                if let Some(rest) = path.strip_prefix("/api/field/") {
                    return self.field_api(rest, query);
                }
                error_reply(404, "not found")
            }
        }
    }

    fn field_api(&self, rest: &str, query: &str) -> Reply {
        let Some((index, what)) = rest.split_once('/') else {
            return error_reply(404, "not found");
        };
        let Some(f) = index.parse::<usize>().ok().and_then(|i| self.fields.get(i)) else {
            return error_reply(404, &format!("no field {index}"));
        };
        let vec3_bytes = |v: &[Vec3]| -> Vec<u8> {
            v.iter()
                .flat_map(|p| p.to_array())
                .flat_map(f32::to_le_bytes)
                .collect()
        };
        match what {
            "points" => reply(
                200,
                "application/octet-stream",
                vec3_bytes(f.field.points.positions()),
            ),
            "normals" => reply(
                200,
                "application/octet-stream",
                vec3_bytes(f.field.points.normals()),
            ),
            "radii" => reply(
                200,
                "application/octet-stream",
                f.radii.iter().flat_map(|r| r.to_le_bytes()).collect(),
            ),
            "colours" => {
                let q = match parse_colour_query(query) {
                    Ok(q) => q,
                    Err(m) => return error_reply(400, &m),
                };
                if !f.is_latest(&q.client, q.seq) {
                    // A newer eye of the same client arrived while this one waited.
                    return error_reply(204, "").with_header(header("X-Superseded", "1"));
                }
                let t = Instant::now();
                match f.colours(q.eye, q.mean) {
                    Ok(c) => {
                        let ms = t.elapsed().as_secs_f64() * 1e3;
                        reply(200, "application/octet-stream", colour_bytes(&c, q.format))
                            .with_header(header("X-Reconstruct-Ms", &format!("{ms:.3}")))
                            .with_header(header("X-Seq", &q.seq.to_string()))
                    }
                    Err(e) => error_reply(400, &e.to_string()),
                }
            }
            _ => error_reply(404, "not found"),
        }
    }

    /// Register the eye of a colour request as its client's newest, as it arrives (before it
    /// waits for a worker), so that an older one still waiting is answered as superseded.
    fn arrived(&self, request: &Request) {
        let Some(rest) = request.url().strip_prefix("/api/field/") else {
            return;
        };
        let (path, query) = rest.split_once('?').unwrap_or((rest, ""));
        let field = path
            .strip_suffix("/colours")
            .and_then(|i| i.parse::<usize>().ok())
            .and_then(|i| self.fields.get(i));
        if let (Some(f), Ok(q)) = (field, parse_colour_query(query)) {
            f.register(&q.client, q.seq);
        }
    }

    /// Handle one request: refuse what the viewer does not serve (4xx) before reading any body.
    fn handle(&self, mut request: Request) {
        let url = request.url().to_owned();
        let answer = if url.len() > MAX_URL_BYTES {
            error_reply(414, "request target too long")
        } else if request.body_length().is_some_and(|n| n > MAX_BODY_BYTES) {
            error_reply(413, "request body too large (the viewer takes none)")
        } else if *request.method() != Method::Get {
            error_reply(405, "only GET").with_header(header("Allow", "GET"))
        } else {
            // A small body on a GET is read and ignored, so the connection stays usable.
            let mut sink = Vec::new();
            let _ = request
                .as_reader()
                .take(MAX_BODY_BYTES as u64)
                .read_to_end(&mut sink);
            self.answer(&url)
        };
        // A client that went away is not the server's error.
        let _ = request.respond(answer);
    }
}

/// A running viewer server.
pub struct Running {
    server: Arc<Server>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// The address it listens on.
    pub addr: SocketAddr,
}

impl Running {
    /// Stop accepting requests, finish the ones taken, and wait for the threads.
    pub fn stop(self) {
        self.server.unblock();
        for t in self.threads {
            let _ = t.join();
        }
    }

    /// Block until the server stops.
    pub fn join(self) {
        for t in self.threads {
            let _ = t.join();
        }
    }
}

/// Start serving `viewer` on `addr`: one thread takes requests as they arrive (registering each
/// colour request's eye), `workers` threads answer them (the kernel itself runs on the rayon
/// pool).
///
/// # Errors
/// An I/O error naming the address when it cannot be bound.
pub fn serve(viewer: Viewer, addr: &str, workers: usize) -> Result<Running> {
    let server = Server::from_listener(listener(addr)?, None).map_err(|e| Error::Io {
        message: format!("cannot listen on {addr}: {e}"),
        source: None,
    })?;
    let addr = server
        .server_addr()
        .to_ip()
        .ok_or_else(|| Error::input(format!("{addr}: not an IP address")))?;
    let server = Arc::new(server);
    let viewer = Arc::new(viewer);
    let (tx, rx) = std::sync::mpsc::channel::<Request>();
    let rx = Arc::new(Mutex::new(rx));
    let mut threads = Vec::new();
    {
        let (server, viewer) = (Arc::clone(&server), Arc::clone(&viewer));
        threads.push(std::thread::spawn(move || {
            while let Ok(r) = server.recv() {
                viewer.arrived(&r);
                if tx.send(r).is_err() {
                    break;
                }
            }
            // Dropping the sender ends the workers once the queue is empty.
        }));
    }
    for _ in 0..workers.max(1) {
        let (rx, viewer) = (Arc::clone(&rx), Arc::clone(&viewer));
        threads.push(std::thread::spawn(move || {
            loop {
                let next = rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
                match next {
                    Ok(r) => viewer.handle(r),
                    Err(_) => break,
                }
            }
        }));
    }
    Ok(Running {
        server,
        threads,
        addr,
    })
}

/// A listening socket on `addr` with Nagle's algorithm off, which the accepted connections
/// inherit: a response is written in more than one piece (headers, then the body), and with
/// Nagle on, the last piece of every response after a connection's first waits for the
/// client's delayed acknowledgement (40 ms on Linux).
///
/// # Errors
/// An I/O error naming the address.
fn listener(addr: &str) -> Result<std::net::TcpListener> {
    use socket2::{Domain, Protocol, Socket, Type};
    let io = |what: &str, e: std::io::Error| Error::Io {
        message: format!("cannot listen on {addr}: {what}: {e}"),
        source: None,
    };
    let a: SocketAddr = std::net::ToSocketAddrs::to_socket_addrs(addr)
        .map_err(|e| io("address", e))?
        .next()
        .ok_or_else(|| Error::usage(format!("{addr}: no address")))?;
    let s = Socket::new(Domain::for_address(a), Type::STREAM, Some(Protocol::TCP))
        .map_err(|e| io("socket", e))?;
    s.set_reuse_address(true)
        .map_err(|e| io("SO_REUSEADDR", e))?;
    s.set_tcp_nodelay(true).map_err(|e| io("TCP_NODELAY", e))?;
    s.bind(&a.into()).map_err(|e| io("bind", e))?;
    s.listen(128).map_err(|e| io("listen", e))?;
    Ok(s.into())
}

/// An axis as `--up` names it: `x`, `y`, `z`, `-x`, `-y` or `-z`.
///
/// # Errors
/// A usage error naming the value.
pub fn parse_up(text: &str) -> Result<Vec3> {
    Ok(match text {
        "x" | "+x" => Vec3::X,
        "y" | "+y" => Vec3::Y,
        "z" | "+z" => Vec3::Z,
        "-x" => -Vec3::X,
        "-y" => -Vec3::Y,
        "-z" => -Vec3::Z,
        _ => {
            return Err(Error::usage(format!(
                "--up `{text}`: expected x, y, z, -x, -y or -z"
            )));
        }
    })
}

/// Read the fields a viewer shows.
///
/// # Errors
/// The file's error, naming it.
pub fn load_fields(paths: &[impl AsRef<Path>], tile: Option<usize>) -> Result<Vec<ViewField>> {
    paths
        .iter()
        .map(|p| {
            let p = p.as_ref();
            let mut field = plf_io::read_field(p, &crate::backends::registry())?;
            let file_bytes = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
            let mut bytes = file_bytes;
            let mut radii = crate::render::SplatParams::for_cloud(&field.points).radii;
            if let Some(n) = tile {
                let (points, representation) =
                    crate::bench::tile(&field.points, field.representation.as_ref(), n)?;
                // The copies lie on top of one another: each keeps its original's radius.
                radii = (0..n).map(|i| radii[i % radii.len()]).collect();
                bytes = (file_bytes as f64 * n as f64 / field.points.len().max(1) as f64) as u64;
                field = Field {
                    points,
                    representation,
                    ..field
                };
            }
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(ViewField::with_radii(name, field, bytes, radii))
        })
        .collect()
}
