//! OFF (thesis Appendix A.1), read and written.
//!
//! Read tolerantly: `#` comments and blank lines anywhere, the counts on the keyword line or
//! the next, `COFF`/`NOFF`/`STOFF` extra vertex columns and face colour columns (ignored), and
//! polygon faces (fan-triangulated). Read strictly: counts must match the content exactly.

use super::{MeshError, ReadReport, content_lines, face, parse_f64, parse_usize, require_faces};
use crate::scene::mesh::Mesh;
use glam::DVec3;
use std::fmt::Write as _;

/// Shortest possible vertex line (`0 0 0\n`) and face line (`3 0 1 2\n`), in bytes: a header
/// that promises more than the file can hold is refused before allocating.
const MIN_VERTEX_BYTES: usize = 6;
const MIN_FACE_BYTES: usize = 8;

pub fn parse(file: &str, text: &str) -> Result<(Mesh, ReadReport), MeshError> {
    let mut lines = content_lines(text).peekable();
    let (line_no, first) = lines
        .next()
        .ok_or_else(|| MeshError::invalid(file, "empty file: expected the keyword OFF"))?;
    let mut toks = first.split_whitespace();
    let keyword = toks.next().unwrap_or("");
    if !keyword.ends_with("OFF") {
        return Err(MeshError::parse(
            file,
            line_no,
            format!("expected the keyword OFF (or COFF, NOFF, STOFF), found `{keyword}`"),
        ));
    }
    if keyword.contains('4') || keyword.contains('n') {
        return Err(MeshError::parse(
            file,
            line_no,
            format!("`{keyword}`: homogeneous or n-dimensional OFF is not supported"),
        ));
    }
    // Counts may follow the keyword on the same line.
    let rest: Vec<&str> = toks.collect();
    let (count_line, count_toks): (usize, Vec<&str>) = if rest.is_empty() {
        let (n, l) = lines.next().ok_or_else(|| {
            MeshError::parse(
                file,
                line_no,
                "file ends after the keyword: expected `vertices faces edges`",
            )
        })?;
        (n, l.split_whitespace().collect())
    } else {
        (line_no, rest)
    };
    if count_toks.len() < 2 {
        return Err(MeshError::parse(
            file,
            count_line,
            "expected the counts `vertices faces edges`",
        ));
    }
    let nv = parse_usize(file, count_line, count_toks[0], "the vertex count")?;
    let nf = parse_usize(file, count_line, count_toks[1], "the face count")?;
    let needed = nv
        .saturating_mul(MIN_VERTEX_BYTES)
        .saturating_add(nf.saturating_mul(MIN_FACE_BYTES));
    if needed > text.len() {
        return Err(MeshError::parse(
            file,
            count_line,
            format!(
                "the header announces {nv} vertices and {nf} faces, which need at least {needed} bytes, but the file has only {} bytes",
                text.len()
            ),
        ));
    }
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        let (n, l) = lines.next().ok_or_else(|| {
            MeshError::invalid(
                file,
                format!("file ends after {i} of the {nv} vertices the header announced"),
            )
        })?;
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() < 3 {
            return Err(MeshError::parse(
                file,
                n,
                format!("vertex {i}: expected `x y z`, found {} value(s)", t.len()),
            ));
        }
        positions.push(DVec3::new(
            parse_f64(file, n, t[0], "x")?,
            parse_f64(file, n, t[1], "y")?,
            parse_f64(file, n, t[2], "z")?,
        ));
    }
    let mut triangles = Vec::with_capacity(nf);
    let mut report = ReadReport {
        source_faces: nf,
        ..Default::default()
    };
    for f in 0..nf {
        let (n, l) = lines.next().ok_or_else(|| {
            MeshError::invalid(
                file,
                format!("file ends after {f} of the {nf} faces the header announced"),
            )
        })?;
        let t: Vec<&str> = l.split_whitespace().collect();
        face(file, n, f, &t, nv, &mut triangles, &mut report)?;
    }
    if let Some((n, _)) = lines.next() {
        return Err(MeshError::parse(
            file,
            n,
            format!("unexpected content after the {nf} faces the header announced"),
        ));
    }
    let mesh = Mesh::new(positions, triangles);
    require_faces(file, &mesh)?;
    Ok((mesh, report))
}

/// Write a mesh as OFF with `{:.6}` coordinates (what the thesis's tools wrote).
pub fn write(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 40 + mesh.triangles.len() * 24);
    let _ = writeln!(
        s,
        "OFF\n{} {} 0",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for p in &mesh.positions {
        let _ = writeln!(s, "{:.6} {:.6} {:.6}", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const RECT: &str =
        "OFF\n4 2 0\n-0.5 -0.5 0\n0.5 -0.5 0\n-0.5 0.5 0\n0.5 0.5 0\n3 0 1 2\n3 0 1 3\n";

    #[test]
    fn appendix_a1_example() {
        let (m, r) = parse("rect.off", RECT).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 1, 3]]);
        assert_eq!(r.source_faces, 2);
    }

    #[test]
    fn tolerant_of_comments_colours_and_polygons() {
        let text = "# a comment\nCOFF\n\n# counts\n4 1 0\n0 0 0 1 0 0 1\n1 0 0 1 0 0 1 # trailing\n1 1 0 0 1 0 1\n0 1 0 0 0 1 1\n4 0 1 2 3 255 0 0\n";
        let (m, r) = parse("c.off", text).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(r.polygons_triangulated, 1);
    }

    #[test]
    fn counts_on_keyword_line() {
        let (m, _) = parse("k.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap();
        assert_eq!(m.triangles.len(), 1);
    }

    fn err(text: &str) -> String {
        parse("bad.off", text).unwrap_err().to_string()
    }

    #[test]
    fn bad_inputs_name_file_line_and_expectation() {
        assert!(err("").contains("empty file"));
        assert!(err("PLY\n").contains("bad.off:1: expected the keyword OFF"));
        let e = err("OFF\n4000000000 1 0\n");
        assert!(
            e.contains("bad.off:2:") && e.contains("4000000000 vertices"),
            "{e}"
        );
        let e = err("OFF\n3 1 0\n0 0 0\n1 0 0\n");
        assert!(e.contains("need at least 26 bytes"), "{e}");
        let e = err("OFF\n3 1 0\n0.000000 0.000000 0.000000\n1.000000 0.000000 0.000000\n");
        assert!(e.contains("file ends after 2 of the 3 vertices"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n");
        assert!(
            e.contains("bad.off:6:") && e.contains("out of range"),
            "{e}"
        );
        let e = err("OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("bad.off:4:") && e.contains("`x`"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("must be finite"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("must be finite"), "{e}");
        let e = err("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n");
        assert!(e.contains("no faces"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n");
        assert!(e.contains("bad.off:7: unexpected content"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n");
        assert!(e.contains("at least 3 corners"), "{e}");
        let e = err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n");
        assert!(e.contains("announces 4 corners but lists 3"), "{e}");
        let e = err("OFF\n3 1 0\n0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("expected `x y z`"), "{e}");
    }

    #[test]
    fn absurd_counts_are_refused_at_the_header() {
        // Refused on the counts line, before any vertex is read or any buffer reserved.
        let e = err("OFF\n4000000000 4000000000 0\n0 0 0\n");
        assert!(e.starts_with("bad.off:2:"), "{e}");
        let e = err(&format!("OFF\n{} 1 0\n", usize::MAX));
        assert!(e.starts_with("bad.off:2:"), "{e}");
    }

    #[test]
    fn write_then_read() {
        let (m, _) = parse("rect.off", RECT).unwrap();
        let (m2, _) = parse("again.off", &write(&m)).unwrap();
        assert_eq!(m, m2);
    }
}
