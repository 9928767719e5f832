//! The viewer's server (`plf-eval view`) over real TCP: colours equal the library's, malformed
//! and hostile requests get 4xx and the server keeps serving, stale eyes are not computed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use plf_core::glam::Vec3;
use plf_eval::view::{ColourFormat, ViewField, Viewer, colour_bytes, parse_colour_query, serve};

/// A small field: the embedded sphere simulated, fitted with SH of order 2.
fn sphere_field() -> plf_io::Field {
    let scene = plf_eval::scene::default_scene().unwrap();
    let sim = plf_eval::simulate::simulate(&scene, true).unwrap();
    let enc = plf_eval::backends::parse_spec("sh:2:320", &Default::default()).unwrap();
    let (representation, _) = enc.encode(&sim.samples, &|_| {}).unwrap();
    plf_io::Field {
        points: sim.samples.points().clone(),
        representation,
        source: "test".into(),
        encoding: plf_color::ColorEncoding::Display,
    }
}

/// Send raw bytes, return the status code and the body.
fn raw(addr: SocketAddr, request: &[u8]) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    // The server may answer and close before a large body is sent: a failed write is fine.
    let _ = s.write_all(request);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out);
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {text:?}"));
    let body = out
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| out[i + 4..].to_vec())
        .unwrap_or_default();
    (status, body)
}

fn get(addr: SocketAddr, target: &str) -> (u16, Vec<u8>) {
    raw(
        addr,
        format!("GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").as_bytes(),
    )
}

#[test]
fn the_server_answers_colours_equal_to_the_library_and_refuses_bad_requests() {
    let field = sphere_field();
    let n = field.points.len();
    let eye = Vec3::new(3.0, -1.5, 1.25);
    let mut want = vec![[0.0f32; 3]; n];
    field
        .representation
        .reconstruct_all(&field.points, eye, &mut want)
        .unwrap();
    let splat_radii = plf_eval::render::SplatParams::for_cloud(&field.points).radii;
    let viewer = Viewer::new(vec![ViewField::new("sphere.plf".into(), field, 1000)]);
    let running = serve(viewer, "127.0.0.1:0", 2).unwrap();
    let addr = running.addr;

    let (status, body) = get(addr, "/api/field/0/colours?eye=3,-1.5,1.25&seq=1&client=a");
    assert_eq!(status, 200);
    assert_eq!(body, colour_bytes(&want, ColourFormat::U8));
    let (_, f16) = get(
        addr,
        "/api/field/0/colours?eye=3,-1.5,1.25&seq=2&client=a&format=f16",
    );
    assert_eq!(f16, colour_bytes(&want, ColourFormat::F16));
    assert_eq!(f16.len(), 6 * n);
    let (_, points) = get(addr, "/api/field/0/points");
    assert_eq!(points.len(), 12 * n);
    // The splat radii are the CPU renderer's.
    let (status, radii) = get(addr, "/api/field/0/radii");
    assert_eq!(status, 200);
    let radii: Vec<f32> = radii
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert_eq!(radii, splat_radii);
    let (status, info) = get(addr, "/api/fields");
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&info).unwrap();
    assert_eq!(info["fields"][0]["points"], n);
    assert!(info["fields"][0]["spacing"].as_f64().unwrap() > 0.0);

    // The mean colours do not depend on the eye.
    let (_, m1) = get(addr, "/api/field/0/colours?mean=1&seq=1&client=m");
    let (_, m2) = get(
        addr,
        "/api/field/0/colours?mean=1&eye=-4,0,1&seq=2&client=m",
    );
    assert_eq!(m1, m2);
    assert_ne!(m1, body);

    // A request older than one its client already sent is not computed.
    let (status, _) = get(addr, "/api/field/0/colours?eye=1,2,3&seq=1&client=a");
    assert_eq!(status, 204);

    let hostile: Vec<(Vec<u8>, u16)> = vec![
        (b"GET /api/field/0/colours?eye=1,NaN,2 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/0/colours?eye=1,2 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/0/colours?eye=1e40,0,0 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/0/colours HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/0/colours?eye=1,2,3&format=png HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/0/colours?eye=1,2,3&client=%00%00 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 400),
        (b"GET /api/field/1/colours?eye=1,2,3 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /api/field/99999999999999999999/points HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /../Cargo.toml HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /three/../../Cargo.toml HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /three/..%2F..%2FCargo.toml HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /%2e%2e/%2e%2e/etc/passwd HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"GET /etc/passwd HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 404),
        (b"DELETE /api/fields HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".to_vec(), 405),
        (
            format!("GET /{} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n", "a".repeat(5000)).into_bytes(),
            414,
        ),
        (
            {
                let mut r = b"POST /api/fields HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: 10485760\r\n\r\n"
                    .to_vec();
                r.extend(std::iter::repeat_n(b'x', 1 << 20));
                r
            },
            413,
        ),
    ];
    for (request, want_status) in hostile {
        let (status, _) = raw(addr, &request);
        let line = String::from_utf8_lossy(&request[..request.len().min(70)]).into_owned();
        assert_eq!(status, want_status, "{line}");
        // And the server keeps serving.
        assert_eq!(get(addr, "/api/fields").0, 200, "after {line}");
    }
    // Garbage that is not HTTP at all.
    let mut s = TcpStream::connect(addr).unwrap();
    let _ = s.write_all(b"\x00\x01\x02 not http\r\n\r\n");
    drop(s);
    assert_eq!(get(addr, "/").0, 200);
    running.stop();
}

#[test]
fn a_colour_query_names_what_is_wrong() {
    let q = parse_colour_query("eye=1,2.5,-3&seq=7&client=ab-1&format=f16").unwrap();
    assert_eq!(q.eye, Vec3::new(1.0, 2.5, -3.0));
    assert_eq!(
        (q.seq, q.client.as_str(), q.format),
        (7, "ab-1", ColourFormat::F16)
    );
    assert_eq!(
        parse_colour_query("eye=1%2C2%2C3").unwrap().eye,
        Vec3::new(1.0, 2.0, 3.0)
    );
    for (bad, names) in [
        ("eye=1,2", "eye"),
        ("eye=a,b,c", "eye"),
        ("eye=1,inf,2", "eye"),
        ("seq=1", "eye"),
        ("eye=1,2,3&seq=-1", "seq"),
        ("eye=1,2,3&x=1", "x"),
        ("eye=1,2,3&format=jpg", "format"),
    ] {
        let e = parse_colour_query(bad).unwrap_err();
        assert!(e.contains(names), "{bad}: {e}");
    }
}

#[test]
fn a_tiled_field_repeats_its_points_splat_radii() {
    let field = sphere_field();
    let n = field.points.len();
    let want = plf_eval::render::SplatParams::for_cloud(&field.points).radii;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sphere.plf");
    plf_io::write_field(&path, &field).unwrap();
    let fields = plf_eval::view::load_fields(&[&path], Some(2 * n + 5)).unwrap();
    let radii = &fields[0].radii;
    // The copies lie on top of one another: measured on the tiled cloud, each would find
    // its copies as neighbours and shrink to nothing.
    assert_eq!(radii.len(), 2 * n + 5);
    assert!(radii.iter().enumerate().all(|(i, r)| *r == want[i % n]));
}
