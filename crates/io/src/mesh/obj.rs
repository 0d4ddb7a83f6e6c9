//! Wavefront OBJ: `v` and `f` lines, read and written by hand.
//!
//! The `tobj` crate is not used for reading because it renumbers vertices: each object,
//! group or material becomes its own model whose positions are listed in order of first use
//! by a face, and vertices no face uses are dropped. Here the vertices are exactly the file's
//! `v` lines, in order, parsed as `f64`.

use super::{fan, parse_xyz};
use crate::IoError;
use crate::file::{for_each_line, write_atomically};
use clem_geom::{DVec3, TriMesh};
use std::io::Write;
use std::path::Path;

const FORMAT: &str = "OBJ";

/// What the caller needs from the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Want {
    /// Vertices and faces.
    Mesh,
    /// Vertices only; `f` lines are skipped unparsed.
    Points,
}

/// Reads the `v` lines (in file order) and the `f` lines (fan-triangulated, 0-based).
/// Indices are not range-checked here when they are positive (a face may name a vertex
/// defined further down); `TriMesh::new` checks them.
pub(super) fn read(path: &Path, want: Want) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), IoError> {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut polygon = Vec::new();
    for_each_line(path, |line_no, line| {
        let mut words = line.split_ascii_whitespace();
        match words.next() {
            Some("v") => {
                positions.push(parse_xyz(&mut words, path, FORMAT, line_no, "a vertex")?);
            }
            Some("f") if want == Want::Mesh => {
                polygon.clear();
                for word in words {
                    polygon.push(face_index(word, positions.len()).map_err(|why| {
                        IoError::parse(path, FORMAT, format!("line {line_no}: {why}"))
                    })?);
                }
                if polygon.len() < 3 {
                    return Err(IoError::parse(
                        path,
                        FORMAT,
                        format!(
                            "line {line_no}: a face needs at least 3 vertices, got {}",
                            polygon.len()
                        ),
                    ));
                }
                fan(&polygon, &mut triangles);
            }
            // vt, vn, vp, l, p, o, g, s, usemtl, mtllib, comments, blank lines.
            _ => {}
        }
        Ok(())
    })?;
    Ok((positions, triangles))
}

/// The 0-based vertex index of one `f` entry (`v`, `v/vt`, `v//vn` or `v/vt/vn`), with
/// `defined` vertices read so far (negative indices count back from the latest).
fn face_index(word: &str, defined: usize) -> Result<u32, String> {
    let v = word.split('/').next().unwrap_or(word);
    let i: i64 = v
        .parse()
        .map_err(|_| format!("'{word}' is not a vertex index"))?;
    let zero_based = match i {
        0 => return Err("vertex index 0 (OBJ counts from 1)".to_string()),
        i if i > 0 => i - 1,
        i => {
            let back = i.unsigned_abs();
            let defined = defined as u64;
            if back > defined {
                return Err(format!(
                    "relative vertex index {i}, but only {defined} vertices are defined so far"
                ));
            }
            // In range: 0 <= defined - back < defined, which fits i64.
            (defined - back) as i64
        }
    };
    // Too large for any mesh; reported as out of range by `TriMesh::new`.
    Ok(u32::try_from(zero_based).unwrap_or(u32::MAX))
}

/// Writes `v` lines (shortest round-trip `f64` text) and 1-based `f` lines.
pub(super) fn write(path: &Path, mesh: &TriMesh) -> Result<(), IoError> {
    write_atomically(path, |out| {
        writeln!(
            out,
            "# written by clem-io: {} vertices (mm), {} triangles",
            mesh.vertex_count(),
            mesh.triangle_count()
        )?;
        for p in mesh.positions() {
            writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for t in mesh.triangles() {
            let [a, b, c] = t.map(|i| u64::from(i) + 1);
            writeln!(out, "f {a} {b} {c}")?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{read_mesh, read_points};
    use std::fs;

    fn write_file(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
        let path = dir.path().join(name);
        fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn keeps_file_vertex_order_across_groups_and_unused_vertices() {
        let dir = tempfile::tempdir().unwrap();
        // tobj would renumber these (first use: 3, 1, 2 in group a; 4 in group b) and drop
        // vertex 5.
        let path = write_file(
            &dir,
            "order.obj",
            "# test\nmtllib none.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 9 9 9\n\
             vt 0 0\nvn 0 0 1\no a\ng a\nusemtl x\nf 3/1/1 1/1/1 2/1/1\ng b\ns 1\n\
             f 2//1 4//1 3//1\n",
        );
        let mesh = read_mesh(&path).unwrap();
        assert_eq!(mesh.vertex_count(), 5);
        assert_eq!(mesh.positions()[4], DVec3::splat(9.0));
        assert_eq!(mesh.positions()[1], DVec3::X);
        assert_eq!(mesh.triangles(), &[[2, 0, 1], [1, 3, 2]]);
    }

    #[test]
    fn polygons_fan_and_relative_indices_resolve() {
        let dir = tempfile::tempdir().unwrap();
        let path = write_file(
            &dir,
            "poly.obj",
            "v 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nf -4 -3 -2 -1\r\nv 2 0 0\r\n\
             f 2 5 3\r\n",
        );
        let mesh = read_mesh(&path).unwrap();
        assert_eq!(mesh.triangles(), &[[0, 1, 2], [0, 2, 3], [1, 4, 2]]);
    }

    #[test]
    fn nan_coordinate_is_refused_naming_the_vertex() {
        let dir = tempfile::tempdir().unwrap();
        let path = write_file(&dir, "nan.obj", "v 0 0 0\nv 1 NaN 0\nv 0 1 0\nf 1 2 3\n");
        let msg = read_mesh(&path).unwrap_err().to_string();
        assert!(
            msg.contains("nan.obj") && msg.contains("vertex 1 has a non-finite coordinate"),
            "{msg}"
        );
        let msg = read_points(&path).unwrap_err().to_string();
        assert!(msg.contains("nan.obj") && msg.contains("vertex 1"), "{msg}");
    }

    #[test]
    fn bad_faces_and_numbers_are_refused_with_line_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "refers to vertex 8"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999\n",
                "refers to vertex",
            ),
            (
                "v 0 0 0\nv 1 0 0\nf 1 2 -3\n",
                "line 3: relative vertex index -3",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n",
                "line 4: vertex index 0",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",
                "line 4: a face needs at least 3",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n",
                "line 4: 'x' is not a vertex index",
            ),
            ("v 0 0\n", "line 1: a vertex needs x, y and z"),
            ("v 0 0 1..0\n", "line 1: '1..0' is not a number"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "has no faces"),
            ("", "has no faces"),
        ];
        for (i, (text, expected)) in cases.iter().enumerate() {
            let name = format!("bad{i}.obj");
            let path = write_file(&dir, &name, text);
            let msg = read_mesh(&path).unwrap_err().to_string();
            assert!(
                msg.contains(&name) && msg.contains(expected) && !msg.contains('\n'),
                "{msg}"
            );
        }
    }

    #[test]
    fn written_numbers_read_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("exact.obj");
        let p = vec![
            DVec3::new(0.1 + 0.2, f64::MIN_POSITIVE, -f64::MAX),
            DVec3::new(1e300, -1e-300, 5e-324),
            DVec3::new(-0.0, 1.0, std::f64::consts::PI),
        ];
        let mesh = TriMesh::new(p, vec![[0, 1, 2]]).unwrap();
        write(&path, &mesh).unwrap();
        let back = read_mesh(&path).unwrap();
        for (a, b) in back.positions().iter().zip(mesh.positions()) {
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits)
            );
        }
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.contains("\nf 1 2 3\n"), "{text}");
    }
}
