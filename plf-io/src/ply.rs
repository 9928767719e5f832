//! PLY point clouds and triangle meshes (ascii and binary little endian), through `ply-rs-bw`.

use std::io::{Read, Write};
use std::path::Path;

use plf_core::glam::Vec3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType,
    ScalarType,
};
use ply_rs_bw::writer::Writer;

use crate::atomic::write_atomically;
use crate::error::{IoError, Result};

/// Vertices (with optional normals) and triangles read from or written to a PLY file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyData {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Vertex normals, when the file has `nx, ny, nz`.
    pub normals: Option<Vec<Vec3>>,
    /// Triangles (polygons are split into fans), as vertex indices.
    pub faces: Vec<[u32; 3]>,
}

/// The payload encoding of a written PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Human-readable numbers.
    Ascii,
    /// Binary little endian.
    BinaryLittleEndian,
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => f64::from(v),
        Property::UChar(v) => f64::from(v),
        Property::Short(v) => f64::from(v),
        Property::UShort(v) => f64::from(v),
        Property::Int(v) => f64::from(v),
        Property::UInt(v) => f64::from(v),
        Property::Float(v) => f64::from(v),
        Property::Double(v) => v,
        _ => return None,
    })
}

fn index_list(p: &Property) -> Option<Vec<i64>> {
    Some(match p {
        Property::ListChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
        Property::ListUInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
        _ => return None,
    })
}

/// Read a PLY file (ascii or binary) of vertices `x, y, z` with optional `nx, ny, nz`, and
/// optional faces (`vertex_indices` or `vertex_index`).
///
/// # Errors
/// [`IoError::Io`] when the file cannot be read, [`IoError::Format`] for a malformed file, a
/// non-finite coordinate (naming the vertex) or a face index out of range (naming the face),
/// [`IoError::Missing`] when there is no `vertex` element with `x, y, z`; [`IoError::Format`]
/// too for a path that is not a regular file (a FIFO, a device) or a header whose element
/// counts exceed the file; [`IoError::Limit`] for a file over
/// [`crate::files::max_binary_bytes`].
pub fn read_ply(path: &Path) -> Result<PlyData> {
    let bytes = crate::files::read_regular(path, crate::files::max_binary_bytes())?;
    ply_from_bytes(&bytes, path)
}

/// As [`read_ply`], from a whole file's bytes already in memory; `path` names the source in
/// errors. The header's element counts are checked against the bytes that follow it before
/// the parser allocates for them.
///
/// # Errors
/// As [`read_ply`], less the file's own [`IoError::Io`] and [`IoError::Limit`].
pub fn ply_from_bytes(bytes: &[u8], path: &Path) -> Result<PlyData> {
    check_element_counts(bytes, path)?;
    read_ply_from(&mut &bytes[..], path)
}

/// Refuse a header whose element counts cannot fit in the bytes after it (every element takes
/// at least one byte in any encoding), before a parser allocates for them.
fn check_element_counts(bytes: &[u8], path: &Path) -> Result<()> {
    const END: &[u8] = b"end_header";
    let Some(end) = bytes.windows(END.len()).position(|w| w == END) else {
        return Err(IoError::format(path, "not a PLY file: no end_header line"));
    };
    let body = (bytes.len() - end - END.len()) as u64;
    let header = String::from_utf8_lossy(&bytes[..end]);
    for (line_no, line) in header.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("element") {
            continue;
        }
        let (name, count) = (words.next().unwrap_or(""), words.next().unwrap_or(""));
        let Ok(count) = count.parse::<u64>() else {
            return Err(IoError::format(
                path,
                format!(
                    "header line {}: element `{}` has count {count:?}, not a whole number",
                    line_no + 1,
                    crate::files::escape_control(name, false)
                ),
            ));
        };
        if count > body {
            return Err(IoError::format(
                path,
                format!(
                    "header line {}: element `{}` declares {count} entries but only {body} bytes follow the header",
                    line_no + 1,
                    crate::files::escape_control(name, false)
                ),
            ));
        }
    }
    Ok(())
}

/// As [`read_ply`], from any reader; `path` names the source in errors.
///
/// # Errors
/// As [`read_ply`].
pub fn read_ply_from(reader: &mut dyn Read, path: &Path) -> Result<PlyData> {
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut &mut *reader)
        .map_err(|e| IoError::format(path, format!("not a readable PLY file: {e}")))?;
    let verts = ply.payload.get("vertex").ok_or_else(|| IoError::Missing {
        path: path.into(),
        what: "element `vertex`".into(),
    })?;
    let get = |v: &DefaultElement, i: usize, name: &str| -> Result<Option<f64>> {
        match v.get(name) {
            None => Ok(None),
            Some(p) => match scalar(p) {
                Some(x) if x.is_finite() => Ok(Some(x)),
                Some(x) => Err(IoError::format(
                    path,
                    format!("vertex {i}: {name} = {x} is not finite"),
                )),
                None => Err(IoError::format(
                    path,
                    format!("vertex {i}: {name} is a list, not a number"),
                )),
            },
        }
    };
    let mut positions = Vec::with_capacity(verts.len());
    let mut normals = Vec::with_capacity(verts.len());
    let mut has_normals = true;
    for (i, v) in verts.iter().enumerate() {
        let (Some(x), Some(y), Some(z)) = (get(v, i, "x")?, get(v, i, "y")?, get(v, i, "z")?)
        else {
            return Err(IoError::Missing {
                path: path.into(),
                what: format!("vertex properties x, y, z (vertex {i})"),
            });
        };
        positions.push(Vec3::new(x as f32, y as f32, z as f32));
        match (get(v, i, "nx")?, get(v, i, "ny")?, get(v, i, "nz")?) {
            (Some(a), Some(b), Some(c)) => normals.push(Vec3::new(a as f32, b as f32, c as f32)),
            _ => has_normals = false,
        }
    }
    let mut faces = Vec::new();
    if let Some(fs) = ply.payload.get("face") {
        for (f, e) in fs.iter().enumerate() {
            let list = e
                .get("vertex_indices")
                .or_else(|| e.get("vertex_index"))
                .and_then(index_list)
                .ok_or_else(|| {
                    IoError::format(path, format!("face {f}: no vertex_indices list"))
                })?;
            if list.len() < 3 {
                return Err(IoError::format(
                    path,
                    format!("face {f}: {} vertices, need 3", list.len()),
                ));
            }
            if let Some(bad) = list
                .iter()
                .find(|&&k| k < 0 || k as usize >= positions.len())
            {
                return Err(IoError::format(
                    path,
                    format!(
                        "face {f}: vertex index {bad} is outside 0..{}",
                        positions.len()
                    ),
                ));
            }
            for k in 1..list.len() - 1 {
                faces.push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
            }
        }
    }
    Ok(PlyData {
        positions,
        normals: has_normals.then_some(normals),
        faces,
    })
}

fn float_prop(name: &str) -> PropertyDef {
    PropertyDef::new(name.to_owned(), PropertyType::Scalar(ScalarType::Float))
}

/// Write vertices (with normals if given) and faces to `path`, atomically.
///
/// # Errors
/// [`IoError::Format`] when the normals' count differs from the positions', [`IoError::Io`]
/// for a system error.
pub fn write_ply(path: &Path, data: &PlyData, encoding: PlyEncoding) -> Result<()> {
    if let Some(n) = &data.normals
        && n.len() != data.positions.len()
    {
        return Err(IoError::format(
            path,
            format!("{} normals for {} vertices", n.len(), data.positions.len()),
        ));
    }
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    let mut vdef = ElementDef::new("vertex".to_owned());
    for name in ["x", "y", "z"] {
        vdef.properties.add(float_prop(name));
    }
    if data.normals.is_some() {
        for name in ["nx", "ny", "nz"] {
            vdef.properties.add(float_prop(name));
        }
    }
    ply.header.elements.add(vdef);
    let verts = data
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut e = DefaultElement::new();
            e.insert("x".into(), Property::Float(p.x));
            e.insert("y".into(), Property::Float(p.y));
            e.insert("z".into(), Property::Float(p.z));
            if let Some(n) = &data.normals {
                e.insert("nx".into(), Property::Float(n[i].x));
                e.insert("ny".into(), Property::Float(n[i].y));
                e.insert("nz".into(), Property::Float(n[i].z));
            }
            e
        })
        .collect();
    ply.payload.insert("vertex".into(), verts);
    if !data.faces.is_empty() {
        let mut fdef = ElementDef::new("face".to_owned());
        fdef.properties.add(PropertyDef::new(
            "vertex_indices".to_owned(),
            PropertyType::List(ScalarType::UChar, ScalarType::UInt),
        ));
        ply.header.elements.add(fdef);
        let faces = data
            .faces
            .iter()
            .map(|f| {
                let mut e = DefaultElement::new();
                e.insert("vertex_indices".into(), Property::ListUInt(f.to_vec()));
                e
            })
            .collect();
        ply.payload.insert("face".into(), faces);
    }
    write_atomically(path, |w: &mut dyn Write| {
        Writer::<DefaultElement>::new()
            .write_ply(&mut &mut *w, &mut ply)
            .map(|_| ())
            .map_err(|e| IoError::io(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PlyData {
        PlyData {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.5)],
            normals: Some(vec![Vec3::Z; 4]),
            faces: vec![[0, 1, 2], [1, 3, 2]],
        }
    }

    #[test]
    fn round_trip_in_both_encodings() {
        let dir = tempfile::tempdir().unwrap();
        for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
            let p = dir.path().join(format!("{enc:?}.ply"));
            write_ply(&p, &sample(), enc).unwrap();
            assert_eq!(read_ply(&p).unwrap(), sample(), "{enc:?}");
        }
    }

    #[test]
    fn missing_normals_read_as_none_and_quads_split_into_triangles() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let d = read_ply_from(&mut text.as_bytes(), Path::new("quad.ply")).unwrap();
        assert!(d.normals.is_none());
        assert_eq!(d.faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn bad_face_index_and_garbage_name_the_file() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n";
        let e = read_ply_from(&mut text.as_bytes(), Path::new("bad.ply")).unwrap_err();
        assert!(
            e.to_string().contains("bad.ply") && e.to_string().contains("face 0"),
            "{e}"
        );
        let e = read_ply_from(&mut &b"not a ply"[..], Path::new("junk.ply")).unwrap_err();
        assert!(e.to_string().contains("junk.ply"), "{e}");
    }

    #[test]
    fn absurd_element_counts_and_special_files_are_refused_before_parsing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("huge.ply");
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        std::fs::write(&p, text).unwrap();
        let e = read_ply(&p).unwrap_err().to_string();
        assert!(e.contains("1000000000000") && e.contains("line 3"), "{e}");
        let e = read_ply(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("character device"), "{e}");
    }

    #[test]
    fn reads_the_vendored_bunny() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/bunny.ply");
        let d = read_ply(&p).unwrap();
        assert_eq!((d.positions.len(), d.faces.len()), (1839, 3674));
    }
}
