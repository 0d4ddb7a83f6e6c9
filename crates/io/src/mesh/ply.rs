//! PLY through `ply-rs-bw`: ASCII and binary (either endianness) reading, ASCII and
//! little-endian binary writing.

use super::fan;
use crate::IoError;
use crate::file::{open_regular, write_atomically};
use clem_geom::{DVec3, TriMesh};
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Header, Property, PropertyAccess, PropertyAccessResult, PropertyDef,
    PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
use std::io::{self, BufReader, ErrorKind, Seek};
use std::path::Path;

pub(super) use ply_rs_bw::ply::Encoding;

const FORMAT: &str = "PLY";
/// Names under which files store a face's vertex list.
const FACE_LISTS: [&str; 2] = ["vertex_indices", "vertex_index"];

/// What the caller needs from the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Want {
    /// Vertices and faces (a missing `face` element gives no faces).
    Mesh,
    /// Vertices only; reading stops after the `vertex` element.
    Points,
}

/// One vertex: its `x`, `y`, `z`; other properties are dropped as they are read.
#[derive(Debug, Clone, Copy)]
struct VertexRecord([f64; 3]);

impl VertexRecord {
    fn set(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        let slot = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.0[slot] = value;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for VertexRecord {
    fn new() -> Self {
        // The header check guarantees x, y and z are present, so NaN never survives.
        Self([f64::NAN; 3])
    }
    fn set_float(&mut self, name: &str, value: f32) -> PropertyAccessResult {
        self.set(name, f64::from(value))
    }
    fn set_double(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        self.set(name, value)
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let value = match property {
            Property::Char(v) => f64::from(v),
            Property::UChar(v) => f64::from(v),
            Property::Short(v) => f64::from(v),
            Property::UShort(v) => f64::from(v),
            Property::Int(v) => f64::from(v),
            Property::UInt(v) => f64::from(v),
            Property::Float(v) => f64::from(v),
            Property::Double(v) => v,
            _ => return PropertyAccessResult::Ignored,
        };
        self.set(name, value)
    }
    fn get_double(&self, name: &str) -> Option<f64> {
        match name {
            "x" => Some(self.0[0]),
            "y" => Some(self.0[1]),
            "z" => Some(self.0[2]),
            _ => None,
        }
    }
}

/// One face: the list the parser built for `vertex_indices` / `vertex_index`, kept as it came.
#[derive(Debug, Clone, Default)]
struct FaceRecord(Option<Property>);

impl PropertyAccess for FaceRecord {
    fn new() -> Self {
        Self(None)
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if FACE_LISTS.contains(&name) {
            self.0 = Some(property);
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }
}

/// An element the reader does not need: everything is read and dropped. Zero-sized, so a
/// `Vec` of them never allocates.
#[derive(Debug, Clone, Copy)]
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Self
    }
}

/// A triangle for writing: indices as `int`, which the caller checked fit.
#[derive(Debug, Clone, Copy)]
struct TriangleOut([i32; 3]);

impl PropertyAccess for TriangleOut {
    fn new() -> Self {
        Self([0; 3])
    }
    fn get_list_int(&self, name: &str) -> Option<&[i32]> {
        (name == "vertex_indices").then_some(&self.0[..])
    }
}

/// Reads vertices (file order) and, for [`Want::Mesh`], faces fan-triangulated.
pub(super) fn read(path: &Path, want: Want) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), IoError> {
    let (file, file_bytes) = open_regular(path)?;
    let mut reader = Reader::new(BufReader::new(file));
    let header = Parser::<Skip>::new()
        .read_header(&mut reader)
        .map_err(|e| parse_error(path, &e))?;
    let header_bytes = reader
        .get_mut()
        .stream_position()
        .map_err(|e| IoError::read(path, e))?;
    check_header(path, &header, want, file_bytes.saturating_sub(header_bytes))?;

    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut polygon = Vec::new();
    for (name, def) in &header.elements {
        if name == "vertex" {
            let vertices = Parser::<VertexRecord>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(|e| parse_error(path, &e))?;
            positions = vertices
                .into_iter()
                .map(|v| DVec3::from_array(v.0))
                .collect();
            if want == Want::Points {
                break;
            }
        } else if name == "face" && want == Want::Mesh {
            let faces = Parser::<FaceRecord>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(|e| parse_error(path, &e))?;
            triangles.reserve(faces.len());
            for (i, face) in faces.iter().enumerate() {
                face_indices(face, &mut polygon).map_err(|why| {
                    IoError::parse(path, FORMAT, format!("face {i} (counting from 0): {why}"))
                })?;
                if polygon.len() < 3 {
                    let why = format!(
                        "face {i} (counting from 0) has {} vertices; at least 3 are needed",
                        polygon.len()
                    );
                    return Err(IoError::parse(path, FORMAT, why));
                }
                fan(&polygon, &mut triangles);
            }
        } else {
            Parser::<Skip>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(|e| parse_error(path, &e))?;
        }
    }
    Ok((positions, triangles))
}

/// A parser error as one line. End-of-file errors are called what they are, truncation, as
/// is an error on an unfinished last line (an ASCII file cut mid-line).
fn parse_error(path: &Path, e: &ParseError) -> IoError {
    let truncated = e.kind() == ErrorKind::UnexpectedEof
        || e.line()
            .is_some_and(|line| is_unfinished_last_line(path, line));
    if truncated {
        IoError::parse(path, FORMAT, format!("truncated file: {e}"))
    } else {
        IoError::parse(path, FORMAT, e.to_string())
    }
}

/// Whether line `line` (counting from 1) is the file's last line and lacks a line break.
/// Reads the file again, which only happens on the way to an error.
fn is_unfinished_last_line(path: &Path, line: usize) -> bool {
    let Ok(bytes) = std::fs::read(path) else {
        return false;
    };
    let breaks = bytes.iter().filter(|&&b| b == b'\n').count();
    !bytes.ends_with(b"\n") && line == breaks + 1
}

/// Checks that the header has what is read (a vertex element with scalar x, y, z; a face
/// element, if any, with an integer list of vertex indices) and that the file is large
/// enough to hold every declared element, before any payload is allocated.
fn check_header(
    path: &Path,
    header: &Header,
    want: Want,
    payload_bytes: u64,
) -> Result<(), IoError> {
    let refuse = |why: String| IoError::parse(path, FORMAT, why);
    let vertex = header
        .elements
        .get("vertex")
        .ok_or_else(|| refuse("the header declares no 'vertex' element".to_string()))?;
    for axis in ["x", "y", "z"] {
        match vertex.properties.get(axis).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(_)) => {}
            Some(PropertyType::List(..)) => {
                return Err(refuse(format!("vertex property '{axis}' is a list")));
            }
            None => {
                return Err(refuse(format!(
                    "the vertex element has no property '{axis}'"
                )));
            }
        }
    }
    if let (Some(face), Want::Mesh) = (header.elements.get("face"), want) {
        let list = FACE_LISTS
            .iter()
            .find_map(|name| face.properties.get(*name))
            .ok_or_else(|| {
                refuse("the face element has no 'vertex_indices' or 'vertex_index'".to_string())
            })?;
        match &list.data_type {
            PropertyType::List(_, ScalarType::Float | ScalarType::Double)
            | PropertyType::Scalar(_) => {
                return Err(refuse(format!(
                    "face property '{}' must be a list of integers",
                    list.name
                )));
            }
            PropertyType::List(..) => {}
        }
    }

    // Every element occupies at least `min_bytes` (binary: its scalars and list counts;
    // ASCII: one character and a separator per property), so the declared counts are
    // bounded by the file size. This refuses a header that declares, say, 10^12 vertices
    // in a 1 kB file before the parser starts to allocate and loop.
    let binary = header.encoding != Encoding::Ascii;
    let mut needed: u128 = 0;
    for (name, def) in &header.elements {
        let min_bytes: u64 = if binary {
            def.properties
                .values()
                .map(|p| match &p.data_type {
                    PropertyType::Scalar(s) | PropertyType::List(s, _) => scalar_bytes(s),
                })
                .sum()
        } else {
            2 * def.properties.len() as u64
        };
        let before = needed;
        needed += u128::from(min_bytes.max(1)) * def.count as u128;
        if needed > u128::from(payload_bytes) {
            let with_before = if before > 0 {
                " (with the elements before them)"
            } else {
                ""
            };
            return Err(refuse(format!(
                "the header declares {} '{name}' elements, which{with_before} need at least \
                 {needed} bytes, but only {payload_bytes} bytes follow the header (the file \
                 is truncated or the header is corrupt)",
                def.count
            )));
        }
    }
    Ok(())
}

/// Size in bytes of a binary scalar.
fn scalar_bytes(s: &ScalarType) -> u64 {
    match s {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// The face's vertex indices as `u32` into `out`. Indices too large for `u32` become
/// `u32::MAX`, which `TriMesh::new` reports as out of range.
fn face_indices(face: &FaceRecord, out: &mut Vec<u32>) -> Result<(), String> {
    fn push<T: Copy + Into<i64>>(values: &[T], out: &mut Vec<u32>) -> Result<(), String> {
        for &v in values {
            let v: i64 = v.into();
            if v < 0 {
                return Err(format!("negative vertex index {v}"));
            }
            out.push(u32::try_from(v).unwrap_or(u32::MAX));
        }
        Ok(())
    }
    out.clear();
    match &face.0 {
        Some(Property::ListChar(v)) => push(v, out),
        Some(Property::ListUChar(v)) => push(v, out),
        Some(Property::ListShort(v)) => push(v, out),
        Some(Property::ListUShort(v)) => push(v, out),
        Some(Property::ListInt(v)) => push(v, out),
        Some(Property::ListUInt(v)) => push(v, out),
        // The header check admits only integer lists, which the parser always sets.
        _ => Err("no integer vertex index list".to_string()),
    }
}

/// Writes a `vertex` element of `double` x, y, z and a `face` element with a
/// `list uchar int vertex_indices`.
pub(super) fn write(path: &Path, mesh: &TriMesh, encoding: Encoding) -> Result<(), IoError> {
    if i32::try_from(mesh.vertex_count()).is_err() {
        return Err(IoError::Unrepresentable {
            path: path.to_path_buf(),
            format: FORMAT,
            reason: format!(
                "{} vertices do not fit PLY 'int' vertex indices",
                mesh.vertex_count()
            ),
        });
    }
    let mut header = Header::new();
    header.encoding = encoding;
    header
        .comments
        .push("written by clem-io; coordinates in mm".to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    vertex.count = mesh.vertex_count();
    for axis in ["x", "y", "z"] {
        vertex.properties.add(PropertyDef::new(
            axis.to_string(),
            PropertyType::Scalar(ScalarType::Double),
        ));
    }
    let mut face = ElementDef::new("face".to_string());
    face.count = mesh.triangle_count();
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::Int),
    ));
    header.elements.add(vertex.clone());
    header.elements.add(face.clone());

    write_atomically(path, |out| {
        let vertex_writer = Writer::<VertexRecord>::new();
        vertex_writer.write_header(out, &header)?;
        for p in mesh.positions() {
            let v = VertexRecord(p.to_array());
            write_element(&vertex_writer, out, &v, &vertex, encoding)?;
        }
        let face_writer = Writer::<TriangleOut>::new();
        for t in mesh.triangles() {
            // Fits: every index is below the vertex count, checked above to fit i32.
            let t = TriangleOut(t.map(|i| i as i32));
            write_element(&face_writer, out, &t, &face, encoding)?;
        }
        Ok(())
    })
}

fn write_element<E: PropertyAccess, W: io::Write>(
    writer: &Writer<E>,
    out: &mut W,
    element: &E,
    def: &ElementDef,
    encoding: Encoding,
) -> io::Result<()> {
    match encoding {
        Encoding::Ascii => writer.write_ascii_element(out, element, def),
        Encoding::BinaryLittleEndian => writer.write_little_endian_element(out, element, def),
        Encoding::BinaryBigEndian => writer.write_big_endian_element(out, element, def),
    }
    .map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{MeshFormat, read_mesh, read_points, write_mesh};
    use std::fs;

    fn ply_bytes(header: &str, payload: &[u8]) -> Vec<u8> {
        let mut b = header.as_bytes().to_vec();
        b.extend_from_slice(payload);
        b
    }

    #[test]
    fn ascii_with_extra_properties_polygons_and_other_elements() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("extra.ply");
        let text = "ply\nformat ascii 1.0\ncomment x\n\
            element vertex 4\nproperty float32 x\nproperty float32 y\nproperty float32 z\n\
            property float32 confidence\nproperty uchar red\n\
            element face 1\nproperty uchar flags\nproperty list uint8 int32 vertex_indices\n\
            property list uchar float texcoord\n\
            element edge 1\nproperty int vertex1\nproperty int vertex2\n\
            end_header\n\
            0 0 0 0.5 255\n1 0 0 0.5 1\n1 1 0 0.5 1\n0 1 0 0.5 1\n\
            7 4 0 1 2 3 2 0.5 0.5\n0 1\n";
        fs::write(&path, text).unwrap();
        let mesh = read_mesh(&path).unwrap();
        assert_eq!(mesh.positions()[2], DVec3::new(1.0, 1.0, 0.0));
        assert_eq!(mesh.triangles(), &[[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn big_endian_double_vertex_index_ushort_list() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("be.ply");
        let header = "ply\nformat binary_big_endian 1.0\nelement vertex 3\n\
            property double x\nproperty double y\nproperty double z\nproperty float intensity\n\
            element face 1\nproperty list uchar ushort vertex_index\nend_header\n";
        let mut payload = Vec::new();
        for v in [[0.1f64, 0.2, 0.3], [1.0, 2.0, 3.0], [-4.5, 5.5, 6.5]] {
            for c in v {
                payload.extend_from_slice(&c.to_be_bytes());
            }
            payload.extend_from_slice(&1.0f32.to_be_bytes());
        }
        payload.push(3);
        for i in [2u16, 0, 1] {
            payload.extend_from_slice(&i.to_be_bytes());
        }
        fs::write(&path, ply_bytes(header, &payload)).unwrap();
        let mesh = read_mesh(&path).unwrap();
        assert_eq!(mesh.positions()[0], DVec3::new(0.1, 0.2, 0.3));
        assert_eq!(mesh.triangles(), &[[2, 0, 1]]);
    }

    #[test]
    fn vertices_without_faces_are_points_not_a_mesh() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scan.ply");
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n\
            property float y\nproperty float z\nproperty float confidence\nend_header\n\
            1 2 3 1\n4 5 6 1\n";
        fs::write(&path, text).unwrap();
        assert_eq!(
            read_points(&path).unwrap(),
            vec![DVec3::new(1.0, 2.0, 3.0), DVec3::new(4.0, 5.0, 6.0)]
        );
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(
            msg.contains("scan.ply") && msg.contains("has no faces"),
            "{msg}"
        );
    }

    #[test]
    fn nan_coordinate_is_refused_naming_the_vertex() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.ply");
        let header = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n\
            property float x\nproperty float y\nproperty float z\n\
            element face 1\nproperty list uchar int vertex_indices\nend_header\n";
        let mut payload = Vec::new();
        for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, f32::NAN] {
            payload.extend_from_slice(&c.to_le_bytes());
        }
        payload.push(3);
        for i in [0i32, 1, 2] {
            payload.extend_from_slice(&i.to_le_bytes());
        }
        fs::write(&path, ply_bytes(header, &payload)).unwrap();
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(
            msg.contains("nan.ply") && msg.contains("vertex 2 has a non-finite coordinate"),
            "{msg}"
        );
        let msg = read_points(&path).unwrap_err().to_string();
        assert!(msg.contains("nan.ply") && msg.contains("vertex 2"), "{msg}");

        // ASCII: the PLY grammar has no NaN token, so it is a parse error on its line.
        let path = dir.path().join("nan_ascii.ply");
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n\
            property float y\nproperty float z\nend_header\n0 nan 0\n";
        fs::write(&path, text).unwrap();
        let msg = read_points(&path).unwrap_err().to_string();
        assert!(
            msg.contains("nan_ascii.ply") && msg.contains("not a valid PLY file: Line 8"),
            "{msg}"
        );
    }

    #[test]
    fn out_of_range_and_negative_indices_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
            property float y\nproperty float z\nelement face 2\n\
            property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        for (name, last, expected) in [
            (
                "range.ply",
                "3 0 1 3\n",
                "triangle 1 refers to vertex 3, but the mesh has only 3",
            ),
            (
                "neg.ply",
                "3 0 -1 2\n",
                "face 1 (counting from 0): negative vertex index -1",
            ),
            (
                "short.ply",
                "2 0 1\n",
                "face 1 (counting from 0) has 2 vertices",
            ),
        ] {
            let path = dir.path().join(name);
            fs::write(&path, format!("{head}{last}")).unwrap();
            let msg = read_mesh(&path).unwrap_err().to_string();
            assert!(msg.contains(name) && msg.contains(expected), "{msg}");
        }
    }

    #[test]
    fn absurd_declared_counts_are_refused_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        for (name, encoding) in [
            ("huge_bin.ply", "binary_little_endian"),
            ("huge.ply", "ascii"),
        ] {
            let path = dir.path().join(name);
            let text = format!(
                "ply\nformat {encoding} 1.0\nelement vertex 1000000000\nproperty float x\n\
                 property float y\nproperty float z\nelement face 1\n\
                 property list uchar int vertex_indices\nend_header\n0 0 0\n"
            );
            fs::write(&path, text).unwrap();
            let msg = read_mesh(&path).unwrap_err().to_string();
            assert!(
                msg.contains(name)
                    && msg.contains("declares 1000000000 'vertex' elements")
                    && msg.contains("truncated"),
                "{msg}"
            );
        }
        // An element with no properties still counts one byte each.
        let path = dir.path().join("empty_elements.ply");
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n\
            property float y\nproperty float z\nelement nothing 18446744073709551615\nend_header\n";
        fs::write(&path, text).unwrap();
        let msg = read_points(&path).unwrap_err().to_string();
        assert!(msg.contains("'nothing' elements"), "{msg}");
    }

    #[test]
    fn truncated_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.ply");
        let mesh = TriMesh::planar_grid(20, 20, 1.0).unwrap();
        write_mesh(&path, &mesh, MeshFormat::PlyBinary).unwrap();
        let bytes = fs::read(&path).unwrap();
        // Cut in the face element, where the size check (which counts 1 byte per face)
        // cannot see it: the parser's end-of-file error reports it.
        fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(
            msg.contains("cut.ply") && msg.contains("truncated file"),
            "{msg}"
        );
        // Cut in half: the size check refuses it up front.
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(
            msg.contains("cut.ply") && msg.contains("truncated"),
            "{msg}"
        );
        // ASCII cut mid-line or at a line break.
        write_mesh(&path, &mesh, MeshFormat::PlyAscii).unwrap();
        let bytes = fs::read(&path).unwrap();
        let text = std::str::from_utf8(&bytes).unwrap();
        let line_break = text[..bytes.len() / 2].rfind('\n').unwrap() + 1;
        for end in [line_break + 3, line_break] {
            fs::write(&path, &bytes[..end]).unwrap();
            let msg = read_mesh(&path).unwrap_err().to_string();
            assert!(
                msg.contains("cut.ply") && msg.contains("truncated file"),
                "{msg}"
            );
        }
        // Cut inside the header.
        fs::write(&path, &bytes[..40]).unwrap();
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(msg.contains("cut.ply is not a valid PLY file"), "{msg}");
    }

    #[test]
    fn bad_headers_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("solid x\n", "magic number"),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
                "the vertex element has no property 'z'",
            ),
            (
                "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
                "no 'vertex' element",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n\
              element face 0\nproperty list uchar float vertex_indices\nend_header\n",
                "must be a list of integers",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n\
              element face 0\nproperty list uchar int corners\nend_header\n",
                "no 'vertex_indices'",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
              end_header\n0 0 zero\n",
                "Line 8",
            ),
        ];
        for (i, (text, expected)) in cases.iter().enumerate() {
            let name = format!("bad{i}.ply");
            let path = dir.path().join(&name);
            fs::write(&path, text).unwrap();
            let msg = read_mesh(&path).unwrap_err().to_string();
            assert!(
                msg.contains(&name) && msg.contains(expected) && !msg.contains('\n'),
                "{msg}"
            );
        }
    }

    #[test]
    fn writes_double_coordinates_and_int_indices() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.ply");
        let mesh = TriMesh::planar_grid(2, 2, 1.0).unwrap();
        write_mesh(&path, &mesh, MeshFormat::PlyAscii).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("ply\nformat ascii 1.0\n"), "{text}");
        assert!(text.contains("property double x\n"), "{text}");
        assert!(
            text.contains("property list uchar int vertex_indices\n"),
            "{text}"
        );
        assert!(text.ends_with("3 0 1 3\n3 0 3 2\n"), "{text}");
    }
}
