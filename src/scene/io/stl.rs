//! STL, binary and ASCII. STL stores three positions per facet and shares nothing, so the
//! caller welds coincident positions afterwards (see [`crate::scene::mesh::Mesh::weld`]).
//! Binary is recognised by its exact size (84 + 50 n bytes); anything else must be ASCII.

use super::{MeshError, ReadReport, parse_f64, require_faces};
use crate::scene::mesh::Mesh;
use glam::DVec3;

pub fn parse(file: &str, bytes: &[u8]) -> Result<(Mesh, ReadReport), MeshError> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if 84usize.saturating_add(n.saturating_mul(50)) == bytes.len() {
            return parse_binary(file, bytes, n);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        MeshError::invalid(
            file,
            "neither binary STL (size is not 84 + 50 × the facet count in its header) nor ASCII STL (not text)",
        )
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(MeshError::invalid(
            file,
            "neither binary STL (size does not match its facet count) nor ASCII STL (does not start with `solid`)",
        ));
    }
    parse_ascii(file, text)
}

fn parse_binary(file: &str, bytes: &[u8], n: usize) -> Result<(Mesh, ReadReport), MeshError> {
    let mut positions = Vec::with_capacity(n * 3);
    for f in 0..n {
        let rec = &bytes[84 + 50 * f..84 + 50 * (f + 1)];
        for k in 0..3 {
            let mut c = [0f64; 3];
            for (a, slot) in c.iter_mut().enumerate() {
                let o = 12 + 12 * k + 4 * a;
                let v = f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
                if !v.is_finite() {
                    return Err(MeshError::invalid(
                        file,
                        format!(
                            "facet {f}, vertex {k}: coordinate is {v}: coordinates must be finite"
                        ),
                    ));
                }
                *slot = v as f64;
            }
            positions.push(DVec3::from_array(c));
        }
    }
    finish(file, positions, n)
}

fn parse_ascii(file: &str, text: &str) -> Result<(Mesh, ReadReport), MeshError> {
    let mut positions = Vec::new();
    let mut in_facet = 0usize;
    let mut facets = 0usize;
    let mut facet_line = 0;
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let mut t = raw.split_whitespace();
        match t.next() {
            Some("facet") => {
                in_facet = 0;
                facet_line = n;
            }
            Some("vertex") => {
                let c: Vec<&str> = t.collect();
                if c.len() != 3 {
                    return Err(MeshError::parse(file, n, "`vertex` needs x y z"));
                }
                positions.push(DVec3::new(
                    parse_f64(file, n, c[0], "x")?,
                    parse_f64(file, n, c[1], "y")?,
                    parse_f64(file, n, c[2], "z")?,
                ));
                in_facet += 1;
            }
            Some("endfacet") => {
                if in_facet != 3 {
                    return Err(MeshError::parse(
                        file,
                        facet_line,
                        format!("facet has {in_facet} vertices: STL facets are triangles"),
                    ));
                }
                facets += 1;
            }
            _ => {}
        }
    }
    if positions.len() != facets * 3 {
        return Err(MeshError::invalid(
            file,
            "file ends inside a facet (truncated ASCII STL)",
        ));
    }
    finish(file, positions, facets)
}

fn finish(file: &str, positions: Vec<DVec3>, n: usize) -> Result<(Mesh, ReadReport), MeshError> {
    let triangles = (0..n as u32)
        .map(|f| [3 * f, 3 * f + 1, 3 * f + 2])
        .collect();
    let mesh = Mesh::new(positions, triangles);
    require_faces(file, &mesh)?;
    Ok((
        mesh,
        ReadReport {
            source_faces: n,
            ..Default::default()
        },
    ))
}

/// Binary STL of a mesh (used by tests and by people who want to look at a phantom elsewhere).
pub fn write_binary(mesh: &Mesh) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in 0..mesh.triangles.len() {
        let n = mesh.area_vector(t).normalize_or_zero().as_vec3();
        out.extend(n.to_array().iter().flat_map(|v| v.to_le_bytes()));
        for p in mesh.corners(t) {
            out.extend(p.as_vec3().to_array().iter().flat_map(|v| v.to_le_bytes()));
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASCII: &str = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";

    #[test]
    fn ascii_then_weld_shares_the_edge() {
        let (mut m, r) = parse("a.stl", ASCII.as_bytes()).unwrap();
        assert_eq!(r.source_faces, 2);
        assert_eq!(m.positions.len(), 6);
        assert_eq!(m.weld(1e-6), 2);
        assert_eq!(m.positions.len(), 4);
    }

    #[test]
    fn binary_round_trip() {
        let (mut m, _) = parse("a.stl", ASCII.as_bytes()).unwrap();
        m.weld(1e-6);
        let bytes = write_binary(&m);
        assert_eq!(bytes.len(), 84 + 100);
        let (b, _) = parse("b.stl", &bytes).unwrap();
        assert_eq!(b.triangles.len(), 2);
        assert_eq!(b.positions[1], m.positions[1]);
    }

    #[test]
    fn errors() {
        let e = |b: &[u8]| parse("x.stl", b).unwrap_err().to_string();
        assert!(e(b"garbage").contains("neither binary STL"));
        assert!(e(b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n").contains("x.stl:2: facet has 2 vertices"));
        assert!(
            e(b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n").contains("truncated")
        );
        assert!(e(b"solid x\nendsolid x\n").contains("no faces"));
        let mut bin = write_binary(&Mesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y],
            vec![[0, 1, 2]],
        ));
        bin[96..100].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(e(&bin).contains("must be finite"));
    }
}
