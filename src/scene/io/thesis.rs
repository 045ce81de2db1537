//! The thesis's own formats (Appendix A.2-A.4), so that files from its tools load and ours
//! can be read by them:
//!
//! - ESFF (A.2): OFF with every vertex attribute on its own line, attribute `j` of vertex `i`
//!   on line `i * n + j`. The thesis never writes `n` down; we infer it from the line count
//!   (`n = (lines - faces) / vertices`, which must divide exactly) and, when a
//!   `# attributes: name:width ...` comment is present (we always write one), take the names
//!   and widths from it. Attribute 0 is the position.
//! - DGFF (A.3): the dual graph, a count then three neighbour triangles per line (`-1` = none).
//! - GCLFF (A.4): centre-line points, a count then `x y z` per line.

use super::{MeshError, ReadReport, content_lines, face, parse_f64, parse_usize, require_faces};
use crate::scene::mesh::Mesh;
use crate::scene::topology::NO_NEIGHBOUR;
use glam::DVec3;
use std::fmt::Write as _;

/// One per-vertex attribute of an ESFF file.
#[derive(Clone, Debug, PartialEq)]
pub struct EsffAttribute {
    pub name: String,
    pub width: usize,
    /// `width` values per vertex, vertex-major.
    pub values: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct EsffFile {
    pub mesh: Mesh,
    /// Attributes after the position, in file order.
    pub attributes: Vec<EsffAttribute>,
    pub report: ReadReport,
}

/// The vertex layout of the thesis's `struct ver` (B.1), used to name attributes of a file
/// without our layout comment when its widths match.
pub const THESIS_LAYOUT: [(&str, usize); 9] = [
    ("pos", 3),
    ("nor", 3),
    ("tan", 3),
    ("uv_texture", 2),
    ("patch_col_texture", 3),
    ("is_partial_patch", 1),
    ("partial_blending", 1),
    ("bound_uv_texture1", 2),
    ("is_mucous_present", 1),
];

const LAYOUT_TAG: &str = "# attributes:";

pub fn parse_esff(file: &str, text: &str) -> Result<EsffFile, MeshError> {
    let declared: Option<Vec<(String, usize)>> = text
        .lines()
        .find_map(|l| l.trim().strip_prefix(LAYOUT_TAG))
        .map(|spec| {
            spec.split_whitespace()
                .map(|item| {
                    let (name, w) = item.split_once(':').unwrap_or((item, "1"));
                    (name.to_string(), w.parse().unwrap_or(0))
                })
                .collect()
        });
    let lines: Vec<(usize, &str)> = content_lines(text).collect();
    let (n0, head) = *lines
        .first()
        .ok_or_else(|| MeshError::invalid(file, "empty file: expected the keyword ESFF"))?;
    if head != "ESFF" {
        return Err(MeshError::parse(
            file,
            n0,
            format!("expected the keyword ESFF, found `{head}`"),
        ));
    }
    let (n1, counts) = *lines.get(1).ok_or_else(|| {
        MeshError::parse(
            file,
            n0,
            "file ends after the keyword: expected `vertices faces edges`",
        )
    })?;
    let c: Vec<&str> = counts.split_whitespace().collect();
    let (nv, nf) = super::counts(file, n1, &c)?;
    let body = &lines[2..];
    if nv == 0 {
        return Err(MeshError::parse(file, n1, "the vertex count is 0"));
    }
    if nf > body.len() || (body.len() - nf) % nv != 0 || body.len() - nf < nv {
        return Err(MeshError::invalid(
            file,
            format!(
                "{} content lines after the counts cannot hold {nv} vertices × n attributes and {nf} faces",
                body.len()
            ),
        ));
    }
    let n_attr = (body.len() - nf) / nv;
    let widths: Vec<usize> = body[..n_attr]
        .iter()
        .map(|(_, l)| l.split_whitespace().count())
        .collect();
    let names: Vec<String> = match &declared {
        Some(d) if d.len() == n_attr && d.iter().map(|x| x.1).eq(widths.iter().copied()) => {
            d.iter().map(|x| x.0.clone()).collect()
        }
        Some(d) => {
            return Err(MeshError::invalid(
                file,
                format!(
                    "the attributes comment declares {} attribute(s) but the file holds {n_attr} per vertex with widths {widths:?}",
                    d.len()
                ),
            ));
        }
        None if THESIS_LAYOUT.iter().map(|x| x.1).eq(widths.iter().copied()) => {
            THESIS_LAYOUT.iter().map(|x| x.0.to_string()).collect()
        }
        None => (0..n_attr)
            .map(|j| {
                if j == 0 {
                    "pos".into()
                } else {
                    format!("attr{j}")
                }
            })
            .collect(),
    };
    if widths[0] != 3 {
        return Err(MeshError::parse(
            file,
            body[0].0,
            format!(
                "attribute 0 is the position and needs 3 values, found {}",
                widths[0]
            ),
        ));
    }
    let mut positions = Vec::with_capacity(nv);
    let mut attributes: Vec<EsffAttribute> = (1..n_attr)
        .map(|j| EsffAttribute {
            name: names[j].clone(),
            width: widths[j],
            values: Vec::with_capacity(nv * widths[j]),
        })
        .collect();
    for i in 0..nv {
        for j in 0..n_attr {
            let (n, l) = body[i * n_attr + j];
            let toks: Vec<&str> = l.split_whitespace().collect();
            if toks.len() != widths[j] {
                return Err(MeshError::parse(
                    file,
                    n,
                    format!(
                        "vertex {i}, attribute `{}`: expected {} value(s), found {}",
                        names[j],
                        widths[j],
                        toks.len()
                    ),
                ));
            }
            let vals = toks
                .iter()
                .map(|t| parse_f64(file, n, t, &names[j]))
                .collect::<Result<Vec<_>, _>>()?;
            if j == 0 {
                positions.push(DVec3::new(vals[0], vals[1], vals[2]));
            } else {
                attributes[j - 1].values.extend(vals);
            }
        }
    }
    let mut triangles = Vec::with_capacity(nf);
    let mut report = ReadReport {
        source_faces: nf,
        ..Default::default()
    };
    for (f, &(n, l)) in body[nv * n_attr..].iter().enumerate() {
        let toks: Vec<&str> = l.split_whitespace().collect();
        face(file, n, f, &toks, nv, &mut triangles, &mut report)?;
    }
    let mesh = Mesh::new(positions, triangles);
    require_faces(file, &mesh)?;
    Ok(EsffFile {
        mesh,
        attributes,
        report,
    })
}

/// Write ESFF with our layout comment. Every attribute must hold `width` values per vertex.
pub fn write_esff(mesh: &Mesh, attributes: &[EsffAttribute]) -> String {
    let nv = mesh.positions.len();
    let mut s = String::new();
    let _ = write!(s, "ESFF\n{LAYOUT_TAG} pos:3");
    for a in attributes {
        debug_assert_eq!(a.values.len(), a.width * nv);
        let _ = write!(s, " {}:{}", a.name, a.width);
    }
    let _ = writeln!(s, "\n{} {} 0", nv, mesh.triangles.len());
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = writeln!(s, "{:.6} {:.6} {:.6}", p.x, p.y, p.z);
        for a in attributes {
            let v = &a.values[i * a.width..(i + 1) * a.width];
            let line: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
            let _ = writeln!(s, "{}", line.join(" "));
        }
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s
}

/// The rows of a counted file (DGFF, GCLFF): its first line the count `n` of `noun`s (the
/// plural; `one` the singular), then `n` rows of three fields each, each made by `row(n, i,
/// line, fields)` in turn, then nothing. Every mistake is named with its line, the first in
/// the file first: a missing or absurd count, a short file, a row that is not three fields
/// (`three`: what a row should be) or that `row` refuses, content after the last row.
fn counted_rows<T>(
    file: &str,
    text: &str,
    (one, noun, three): (&str, &str, &str),
    mut row: impl FnMut(usize, usize, usize, [&str; 3]) -> Result<T, MeshError>,
) -> Result<Vec<T>, MeshError> {
    let mut lines = content_lines(text);
    let (n0, head) = lines
        .next()
        .ok_or_else(|| MeshError::invalid(file, format!("empty file: expected the {one} count")))?;
    let n = parse_usize(file, n0, head, &format!("the {one} count"))?;
    if n > text.len() {
        return Err(MeshError::parse(
            file,
            n0,
            format!("{n} {noun} cannot fit in {} bytes", text.len()),
        ));
    }
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let (ln, l) = lines.next().ok_or_else(|| {
            MeshError::invalid(file, format!("file ends after {i} of the {n} {noun}"))
        })?;
        let t: Vec<&str> = l.split_whitespace().collect();
        let Ok(fields) = <[&str; 3]>::try_from(t.as_slice()) else {
            return Err(MeshError::parse(
                file,
                ln,
                format!("{one} {i}: expected {three}, found {} fields", t.len()),
            ));
        };
        rows.push(row(n, i, ln, fields)?);
    }
    if let Some((ln, _)) = lines.next() {
        return Err(MeshError::parse(
            file,
            ln,
            format!("unexpected content after the {n} {noun}"),
        ));
    }
    Ok(rows)
}

/// Read a DGFF dual graph: per triangle, up to three neighbours (`NO_NEIGHBOUR` for none).
pub fn parse_dgff(file: &str, text: &str) -> Result<Vec<[u32; 3]>, MeshError> {
    let what = ("node", "nodes", "three neighbours");
    counted_rows(file, text, what, |n, i, ln, t| {
        let mut row = [NO_NEIGHBOUR; 3];
        for (k, tok) in t.iter().enumerate() {
            let v: i64 = tok.parse().map_err(|_| {
                MeshError::parse(
                    file,
                    ln,
                    format!("expected an integer (or -1), found `{tok}`"),
                )
            })?;
            row[k] = match v {
                -1 => NO_NEIGHBOUR,
                v if v >= 0 && (v as usize) < n => v as u32,
                v => {
                    return Err(MeshError::parse(
                        file,
                        ln,
                        format!("node {i}: neighbour {v} is out of range (0..{n})"),
                    ));
                }
            };
        }
        Ok(row)
    })
}

pub fn write_dgff(graph: &[[u32; 3]]) -> String {
    let mut s = format!("{}\n", graph.len());
    for row in graph {
        let f = |v: u32| if v == NO_NEIGHBOUR { -1 } else { v as i64 };
        let _ = writeln!(s, "{} {} {}", f(row[0]), f(row[1]), f(row[2]));
    }
    s
}

/// Read GCLFF centre-line points.
pub fn parse_gclff(file: &str, text: &str) -> Result<Vec<DVec3>, MeshError> {
    counted_rows(file, text, ("point", "points", "`x y z`"), |_, _, ln, t| {
        Ok(DVec3::new(
            parse_f64(file, ln, t[0], "x")?,
            parse_f64(file, ln, t[1], "y")?,
            parse_f64(file, ln, t[2], "z")?,
        ))
    })
}

pub fn write_gclff(points: &[DVec3]) -> String {
    let mut s = format!("{}\n", points.len());
    for p in points {
        let _ = writeln!(s, "{:.6} {:.6} {:.6}", p.x, p.y, p.z);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The example of Appendix A.2 verbatim (two attributes: position and normal).
    const A2: &str = "\nESFF\n4 2 0\n-0.500000 -0.500000 0.000000\n-7.500000 -3.500000 1.000000\n0.500000 -0.500000 0.000000\n.500000 3.500000 1.000000\n-0.500000 0.500000 0.000000\n4.500000 3.500000 4.500000\n0.500000 0.500000 0.000000\n7.500000 6.500000 20.000000\n3 0 1 2\n3 0 1 3\n\n";

    #[test]
    fn appendix_a2_example() {
        let e = parse_esff("a2.esff", A2).unwrap();
        assert_eq!(e.mesh.positions.len(), 4);
        assert_eq!(e.mesh.triangles, vec![[0, 1, 2], [0, 1, 3]]);
        assert_eq!(e.attributes.len(), 1);
        assert_eq!(e.attributes[0].width, 3);
        assert_eq!(e.attributes[0].values[3..6], [0.5, 3.5, 1.0]);
    }

    #[test]
    fn esff_round_trip_with_names() {
        let e = parse_esff("a2.esff", A2).unwrap();
        let mut attrs = e.attributes.clone();
        attrs[0].name = "nor".into();
        attrs.push(EsffAttribute {
            name: "uv".into(),
            width: 2,
            values: vec![0.0, 0.5, 1.0, 0.25, 0.0, 0.0, 1.0, 1.0],
        });
        let text = write_esff(&e.mesh, &attrs);
        let back = parse_esff("w.esff", &text).unwrap();
        assert_eq!(back.attributes, attrs);
        assert_eq!(back.mesh, e.mesh);
    }

    #[test]
    fn esff_errors() {
        let err = |t: &str| parse_esff("b.esff", t).unwrap_err().to_string();
        assert!(err("ESFF\n4 2 0\n0 0 0\n3 0 1 2\n").contains("cannot hold"));
        assert!(err("OFF\n1 1 0\n").contains("expected the keyword ESFF"));
        let bad_pos = "ESFF\n3 1 0\n0 0\n1 0\n0 1\n3 0 1 2\n";
        assert!(err(bad_pos).contains("position and needs 3 values"));
        let oob = "ESFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
        assert!(err(oob).contains("b.esff:6:"));
    }

    #[test]
    fn dgff_and_gclff_round_trip() {
        let g = vec![
            [1, NO_NEIGHBOUR, NO_NEIGHBOUR],
            [0, NO_NEIGHBOUR, NO_NEIGHBOUR],
        ];
        let text = write_dgff(&g);
        assert_eq!(text, "2\n1 -1 -1\n0 -1 -1\n");
        assert_eq!(parse_dgff("g.dgff", &text).unwrap(), g);
        for (text, says) in [
            ("2\n1 -1 -1\n", "after 1 of the 2"),
            ("1\n5 -1 -1\n", "out of range"),
        ] {
            let e = parse_dgff("g.dgff", text).unwrap_err().to_string();
            assert!(e.contains(says), "{text:?}: {e}");
        }
        let pts = vec![DVec3::new(1.0, 2.0, 3.5), DVec3::new(-1.0, 0.0, 1100.25)];
        let text = write_gclff(&pts);
        assert_eq!(parse_gclff("c.gclff", &text).unwrap(), pts);
        assert!(
            parse_gclff("c.gclff", "1\n1 2 nan\n")
                .unwrap_err()
                .to_string()
                .contains("finite")
        );
    }
}
