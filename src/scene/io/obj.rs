//! Wavefront OBJ, geometry only: `v` and `f` (with `v/vt/vn` corners and negative, relative
//! indices). Everything else (`vt`, `vn`, groups, materials, smoothing) is skipped: the bake
//! recomputes normals and texture coordinates. Hand-written rather than taken from a crate so
//! that every error carries the line number and the file is never half-read.

use super::{MeshError, ReadReport, content_lines, fan, point, require_faces};
use crate::scene::mesh::Mesh;

pub fn parse(file: &str, text: &str) -> Result<(Mesh, ReadReport), MeshError> {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut report = ReadReport::default();
    let mut corners: Vec<u32> = Vec::new();
    // Faces may reference vertices defined later; check indices after reading everything.
    let mut pending: Vec<(usize, i64)> = Vec::new();
    for (n, line) in content_lines(text) {
        let mut t = line.split_whitespace();
        match t.next() {
            Some("v") => {
                let c: Vec<&str> = t.collect();
                positions.push(point(file, n, &c, || "`v`".into())?);
            }
            Some("f") => {
                corners.clear();
                for tok in t {
                    let first = tok.split('/').next().unwrap_or("");
                    let idx: i64 = first.parse().map_err(|_| {
                        MeshError::parse(file, n, format!("expected a vertex index, found `{tok}`"))
                    })?;
                    let abs = match idx {
                        0 => {
                            return Err(MeshError::parse(
                                file,
                                n,
                                "vertex index 0: OBJ indices start at 1 (or are negative)",
                            ));
                        }
                        i if i > 0 => i - 1,
                        i => positions.len() as i64 + i,
                    };
                    if abs < 0 {
                        return Err(MeshError::parse(
                            file,
                            n,
                            format!("relative index {idx} points before the first vertex"),
                        ));
                    }
                    pending.push((n, abs));
                    corners.push(abs as u32);
                }
                if corners.len() < 3 {
                    return Err(MeshError::parse(
                        file,
                        n,
                        format!("a face needs at least 3 corners, found {}", corners.len()),
                    ));
                }
                report.source_faces += 1;
                if corners.len() > 3 {
                    report.polygons_triangulated += 1;
                }
                fan(&corners, &mut triangles);
            }
            _ => {}
        }
    }
    for (n, idx) in pending {
        if idx as usize >= positions.len() || idx > u32::MAX as i64 {
            return Err(MeshError::parse(
                file,
                n,
                format!(
                    "vertex index {} is out of range (the file has {} vertices)",
                    idx + 1,
                    positions.len()
                ),
            ));
        }
    }
    let mesh = Mesh::new(positions, triangles);
    require_faces(file, &mesh)?;
    Ok((mesh, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_slashes_negatives_and_quads() {
        let text = "# cube corner\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf -4 -2 -1\nf 1//1 2//1 3//1 4//1\n";
        let (m, r) = parse("t.obj", text).unwrap();
        assert_eq!(
            m.triangles,
            vec![[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3]]
        );
        assert_eq!(r.source_faces, 3);
        assert_eq!(r.polygons_triangulated, 1);
    }

    #[test]
    fn errors() {
        let e = |t: &str| parse("b.obj", t).unwrap_err().to_string();
        assert!(
            e("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
                .contains("b.obj:4: vertex index 9 is out of range")
        );
        assert!(e("v 0 0 0\nf 0 1 2\n").contains("start at 1"));
        assert!(e("v 0 0\n").contains("b.obj:1:"));
        assert!(e("v 0 0 nan\n").contains("finite"));
        assert!(e("v 0 0 0\n").contains("no faces"));
        assert!(e("v 0 0 0\nf -5 1 1\n").contains("before the first vertex"));
    }

    #[test]
    fn reads_the_bodyparts3d_stomach_when_present() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/bodyparts3d/FMA7148_Stomach.obj");
        let Ok(text) = std::fs::read_to_string(&path) else {
            eprintln!("skipped: {} is absent", path.display());
            return;
        };
        let (m, _) = parse("stomach.obj", &text).unwrap();
        assert_eq!(m.positions.len(), 4694);
        assert_eq!(m.triangles.len(), 9384);
    }
}
