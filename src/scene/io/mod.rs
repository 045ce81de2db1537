//! Mesh readers and the thesis's file formats (Appendix A): OFF, OBJ, STL in; ESFF, DGFF and
//! GCLFF in and out. The first stop of the scene pipeline: bytes on disk become a [`Mesh`].
//!
//! Every reader fails with a [`MeshError`] that names the file, the line and what was
//! expected. Counts in headers are checked against the size of the input before anything is
//! allocated, so `OFF\n4000000000 1 0` fails at once instead of reserving gigabytes.

pub mod obj;
pub mod off;
pub mod stl;
pub mod thesis;

use super::mesh::Mesh;
use std::path::Path;

/// What went wrong reading a mesh or a thesis file.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}:{line}: {msg}")]
    Parse {
        file: String,
        line: usize,
        msg: String,
    },
    #[error("{file}: {msg}")]
    Invalid { file: String, msg: String },
}

impl MeshError {
    pub(crate) fn parse(file: &str, line: usize, msg: impl Into<String>) -> Self {
        Self::Parse {
            file: file.to_string(),
            line,
            msg: msg.into(),
        }
    }
    pub(crate) fn invalid(file: &str, msg: impl Into<String>) -> Self {
        Self::Invalid {
            file: file.to_string(),
            msg: msg.into(),
        }
    }
}

/// Facts about the input worth reporting, collected while reading.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadReport {
    /// Faces in the file before triangulation.
    pub source_faces: usize,
    /// Faces with more than three corners that were fan-triangulated.
    pub polygons_triangulated: usize,
    /// Vertices merged by welding (STL).
    pub welded_vertices: usize,
}

/// The kinds of mesh file we read, chosen by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Off,
    Obj,
    Stl,
    Esff,
}

impl MeshFormat {
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "off" => Some(Self::Off),
            "obj" => Some(Self::Obj),
            "stl" => Some(Self::Stl),
            "esff" => Some(Self::Esff),
            _ => None,
        }
    }
}

/// Read a mesh file, choosing the reader by extension. STL is welded with a tolerance of
/// `weld_rel` times the bounding-box diagonal (it has no shared vertices).
pub fn load_mesh(path: &Path, weld_rel: f64) -> Result<(Mesh, ReadReport), MeshError> {
    let name = path.display().to_string();
    let format = MeshFormat::from_path(path).ok_or_else(|| {
        MeshError::invalid(
            &name,
            "unknown mesh format: expected a file ending in .off, .obj, .stl or .esff",
        )
    })?;
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        file: name.clone(),
        source,
    })?;
    let text = || {
        std::str::from_utf8(&bytes)
            .map_err(|e| MeshError::invalid(&name, format!("not UTF-8 text: {e}")))
    };
    match format {
        MeshFormat::Off => off::parse(&name, text()?),
        MeshFormat::Obj => obj::parse(&name, text()?),
        MeshFormat::Esff => thesis::parse_esff(&name, text()?).map(|e| (e.mesh, e.report)),
        MeshFormat::Stl => {
            let (mut mesh, mut report) = stl::parse(&name, &bytes)?;
            let diag = mesh.bounds().map(|b| b.diagonal()).unwrap_or(0.0);
            report.welded_vertices = mesh.weld(diag * weld_rel);
            Ok((mesh, report))
        }
    }
}

/// Lines of a text file with comments (`#` to the end of the line) and blank lines removed,
/// each with its 1-based line number.
pub(crate) fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().filter_map(|(i, raw)| {
        let line = raw.split('#').next().unwrap_or("").trim();
        (!line.is_empty()).then_some((i + 1, line))
    })
}

/// Parse a finite float, naming the field when it is not one.
pub(crate) fn parse_f64(file: &str, line: usize, tok: &str, what: &str) -> Result<f64, MeshError> {
    let v: f64 = tok.parse().map_err(|_| {
        MeshError::parse(
            file,
            line,
            format!("expected a number for {what}, found `{tok}`"),
        )
    })?;
    if !v.is_finite() {
        return Err(MeshError::parse(
            file,
            line,
            format!("{what} is `{tok}`: coordinates must be finite"),
        ));
    }
    Ok(v)
}

/// A point from the first three of `toks` (an OFF vertex line, an OBJ `v` line): `who` names
/// the line where it has fewer than three values (made only then: a mesh has a million).
pub(crate) fn point(
    file: &str,
    line: usize,
    toks: &[&str],
    who: impl FnOnce() -> String,
) -> Result<glam::DVec3, MeshError> {
    let [x, y, z, ..] = toks else {
        return Err(MeshError::parse(
            file,
            line,
            format!("{}: expected `x y z`, found {} value(s)", who(), toks.len()),
        ));
    };
    Ok(glam::DVec3::new(
        parse_f64(file, line, x, "x")?,
        parse_f64(file, line, y, "y")?,
        parse_f64(file, line, z, "z")?,
    ))
}

/// The vertex and face counts of an OFF or ESFF header line (`vertices faces edges`).
pub(crate) fn counts(file: &str, line: usize, toks: &[&str]) -> Result<(usize, usize), MeshError> {
    let [v, f, ..] = toks else {
        return Err(MeshError::parse(
            file,
            line,
            "expected the counts `vertices faces edges`",
        ));
    };
    Ok((
        parse_usize(file, line, v, "the vertex count")?,
        parse_usize(file, line, f, "the face count")?,
    ))
}

/// Parse a count or index.
pub(crate) fn parse_usize(
    file: &str,
    line: usize,
    tok: &str,
    what: &str,
) -> Result<usize, MeshError> {
    tok.parse().map_err(|_| {
        MeshError::parse(
            file,
            line,
            format!("expected a non-negative integer for {what}, found `{tok}`"),
        )
    })
}

/// One face line of an OFF or ESFF file, `k i0 .. ik-1`, fan-triangulated into `out`: face
/// `f` at line `n`, corners indexing `nv` vertices (counted from 0). Names its mistake: fewer
/// than 3 corners, fewer listed than announced, an index out of range. Counts a polygon of
/// more than three corners in `report`.
pub(crate) fn face(
    file: &str,
    n: usize,
    f: usize,
    toks: &[&str],
    nv: usize,
    out: &mut Vec<[u32; 3]>,
    report: &mut ReadReport,
) -> Result<(), MeshError> {
    let k = parse_usize(
        file,
        n,
        toks.first().copied().unwrap_or(""),
        "the face's corner count",
    )?;
    if k < 3 {
        return Err(MeshError::parse(
            file,
            n,
            format!("face {f}: a face needs at least 3 corners, found {k}"),
        ));
    }
    if toks.len() < 1 + k {
        return Err(MeshError::parse(
            file,
            n,
            format!(
                "face {f}: announces {k} corners but lists {}",
                toks.len() - 1
            ),
        ));
    }
    let mut corners = Vec::with_capacity(k);
    for tok in &toks[1..=k] {
        let idx = parse_usize(file, n, tok, "a vertex index")?;
        if idx >= nv {
            return Err(MeshError::parse(
                file,
                n,
                format!(
                    "face {f}: vertex index {idx} is out of range (the file has {nv} vertices, numbered from 0)"
                ),
            ));
        }
        corners.push(idx as u32);
    }
    if k > 3 {
        report.polygons_triangulated += 1;
    }
    fan(&corners, out);
    Ok(())
}

/// Fan-triangulate a polygon given by its corner indices.
pub(crate) fn fan(corners: &[u32], out: &mut Vec<[u32; 3]>) {
    for k in 1..corners.len().saturating_sub(1) {
        out.push([corners[0], corners[k], corners[k + 1]]);
    }
}

/// Reject meshes without faces: nothing downstream has meaning for them.
pub(crate) fn require_faces(file: &str, mesh: &Mesh) -> Result<(), MeshError> {
    if mesh.triangles.is_empty() {
        return Err(MeshError::invalid(
            file,
            "the mesh has no faces: at least one triangle is needed",
        ));
    }
    Ok(())
}
