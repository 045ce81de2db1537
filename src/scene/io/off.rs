//! OFF (thesis Appendix A.1), read and written.
//!
//! Read tolerantly: `#` comments and blank lines anywhere, the counts on the keyword line or
//! the next, `COFF`/`NOFF`/`STOFF` extra vertex columns and face colour columns (ignored), and
//! polygon faces (fan-triangulated). Read strictly: counts must match the content exactly.

use super::{MeshError, ReadReport, content_lines, counts, face, point, require_faces};
use crate::scene::mesh::Mesh;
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
    let (nv, nf) = counts(file, count_line, &count_toks)?;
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
    // the next line of the `nv` vertices or `nf` faces the header announced, after `i` of them
    let mut next = |i: usize, of: usize, what: &str| {
        lines.next().ok_or_else(|| {
            MeshError::invalid(
                file,
                format!("file ends after {i} of the {of} {what} the header announced"),
            )
        })
    };
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        let (n, l) = next(i, nv, "vertices")?;
        let t: Vec<&str> = l.split_whitespace().collect();
        positions.push(point(file, n, &t, || format!("vertex {i}"))?);
    }
    let mut triangles = Vec::with_capacity(nf);
    let mut report = ReadReport {
        source_faces: nf,
        ..Default::default()
    };
    for f in 0..nf {
        let (n, l) = next(f, nf, "faces")?;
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
        // each file, and what its error must say
        let v3 = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n";
        for (text, says) in [
            ("".to_string(), &["empty file"][..]),
            ("PLY\n".into(), &["bad.off:1: expected the keyword OFF"]),
            (
                "OFF\n4000000000 1 0\n".into(),
                &["bad.off:2:", "4000000000 vertices"],
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n".into(),
                &["need at least 26 bytes"],
            ),
            (
                "OFF\n3 1 0\n0.000000 0.000000 0.000000\n1.000000 0.000000 0.000000\n".into(),
                &["file ends after 2 of the 3 vertices"],
            ),
            (format!("{v3}3 0 1 5\n"), &["bad.off:6:", "out of range"]),
            (
                "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n".into(),
                &["bad.off:4:", "`x`"],
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n".into(),
                &["must be finite"],
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n".into(),
                &["must be finite"],
            ),
            ("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n".into(), &["no faces"]),
            (
                format!("{v3}3 0 1 2\n3 0 1 2\n"),
                &["bad.off:7: unexpected content"],
            ),
            (format!("{v3}2 0 1\n"), &["at least 3 corners"]),
            (
                format!("{v3}4 0 1 2\n"),
                &["announces 4 corners but lists 3"],
            ),
            (
                "OFF\n3 1 0\n0 0\n1 0 0\n0 1 0\n3 0 1 2\n".into(),
                &["expected `x y z`"],
            ),
        ] {
            let e = err(&text);
            assert!(says.iter().all(|w| e.contains(w)), "{text:?}: {e}");
        }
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
