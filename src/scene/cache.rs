//! The baked-scene cache (what ESFF was for in the thesis, §A.2): a versioned, checksummed
//! binary file that loads in milliseconds. Written atomically (temporary file in the same
//! folder, then rename), so a crash or a bad input never leaves a half-written cache.
//!
//! Layout, little-endian:
//! ```text
//! magic "EBSCENE\0" | format u32 | 0 u32 | input_hash u64 | payload_len u64 | crc32 u32 | 0 u32
//! payload: meta JSON, vertices, triangles, triangle_patch, triangle_ring, textures,
//!          each as (byte length u64, bytes)
//! ```
//! The CRC-32 (IEEE, crc32fast) covers the payload. A cache whose `input_hash` differs from
//! that of the scene being run is stale and is refused with a message saying to re-bake.

use super::{BakedScene, BakedVertex, SceneMeta};
use std::io::Write;
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"EBSCENE\0";
/// Bump when the layout or the meaning of any baked value changes.
pub const FORMAT_VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 4 + 8 + 8 + 4 + 4;

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("{file}: cannot read or write: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not an endobridge scene cache (bad magic)")]
    NotACache { file: String },
    #[error(
        "{file}: cache format {found}, this build reads format {FORMAT_VERSION}: re-bake it with `endobridge bake`"
    )]
    Version { file: String, found: u32 },
    #[error("{file}: corrupt cache: {msg}")]
    Corrupt { file: String, msg: String },
    #[error(
        "{file}: stale cache: it was baked from other inputs (hash {found:016x}, scene now {expected:016x}): re-bake it with `endobridge bake`"
    )]
    Stale {
        file: String,
        found: u64,
        expected: u64,
    },
}

fn section(out: &mut Vec<u8>, bytes: &[u8]) {
    out.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(bytes);
}

/// Serialise a baked scene.
/// Timings are left out, so the same inputs give the same bytes.
pub fn to_bytes(scene: &BakedScene) -> Vec<u8> {
    let mut m = scene.meta.clone();
    m.stats.stage_ms.clear();
    m.stats.total_ms = 0.0;
    let meta = serde_json::to_vec(&m).expect("scene meta serialises");
    let mut payload =
        Vec::with_capacity(meta.len() + scene.vertices.len() * 72 + scene.triangles.len() * 14);
    section(&mut payload, &meta);
    section(&mut payload, bytemuck::cast_slice(&scene.vertices));
    section(&mut payload, bytemuck::cast_slice(&scene.triangles));
    section(&mut payload, bytemuck::cast_slice(&scene.triangle_patch));
    section(&mut payload, &scene.triangle_ring);
    payload.extend_from_slice(&(scene.texture_data.len() as u64).to_le_bytes());
    for t in &scene.texture_data {
        section(&mut payload, t);
    }
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&scene.meta.input_hash.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// Parse a cache; `expected_hash` (the hash of the scene about to run) refuses stale ones.
pub fn from_bytes(
    file: &str,
    bytes: &[u8],
    expected_hash: Option<u64>,
) -> Result<BakedScene, CacheError> {
    let corrupt = |msg: &str| CacheError::Corrupt {
        file: file.to_string(),
        msg: msg.to_string(),
    };
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(CacheError::NotACache {
            file: file.to_string(),
        });
    }
    if bytes.len() < HEADER {
        return Err(corrupt("truncated header"));
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(CacheError::Version {
            file: file.to_string(),
            found: version,
        });
    }
    let hash = u64_at(16);
    let len = u64_at(24) as usize;
    let crc = u32_at(32);
    let payload = &bytes[HEADER..];
    if payload.len() != len {
        return Err(corrupt(&format!(
            "payload is {} bytes, header says {len} (truncated or appended to)",
            payload.len()
        )));
    }
    if crc32fast::hash(payload) != crc {
        return Err(corrupt("checksum mismatch"));
    }
    if let Some(e) = expected_hash
        && e != hash
    {
        return Err(CacheError::Stale {
            file: file.to_string(),
            found: hash,
            expected: e,
        });
    }
    let mut at = 0usize;
    let mut next = |what: &str| -> Result<&[u8], CacheError> {
        let n = payload
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
            .ok_or_else(|| corrupt(&format!("missing section {what}")))?;
        let s = payload
            .get(at + 8..at + 8 + n)
            .ok_or_else(|| corrupt(&format!("section {what} overruns the file")))?;
        at += 8 + n;
        Ok(s)
    };
    let meta: SceneMeta =
        serde_json::from_slice(next("meta")?).map_err(|e| corrupt(&format!("meta: {e}")))?;
    let cast_err = |what: &str| {
        corrupt(&format!(
            "section {what} has a size that is not a whole number of records"
        ))
    };
    let vb = next("vertices")?;
    if vb.len() % std::mem::size_of::<BakedVertex>() != 0 {
        return Err(cast_err("vertices"));
    }
    let vertices: Vec<BakedVertex> = bytemuck::pod_collect_to_vec(vb);
    let tb = next("triangles")?;
    if tb.len() % 12 != 0 {
        return Err(cast_err("triangles"));
    }
    let triangles: Vec<[u32; 3]> = bytemuck::pod_collect_to_vec(tb);
    let pb = next("triangle_patch")?;
    if pb.len() % 4 != 0 {
        return Err(cast_err("triangle_patch"));
    }
    let triangle_patch: Vec<u32> = bytemuck::pod_collect_to_vec(pb);
    let triangle_ring = next("triangle_ring")?.to_vec();
    drop(next);
    let ntex = payload
        .get(at..at + 8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
        .ok_or_else(|| corrupt("missing texture count"))?;
    at += 8;
    let mut texture_data = Vec::with_capacity(ntex.min(64));
    for i in 0..ntex {
        let n = payload
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
            .ok_or_else(|| corrupt(&format!("missing texture {i}")))?;
        let s = payload
            .get(at + 8..at + 8 + n)
            .ok_or_else(|| corrupt(&format!("texture {i} overruns the file")))?;
        texture_data.push(s.to_vec());
        at += 8 + n;
    }
    let nv = vertices.len() as u32;
    if triangles.iter().flatten().any(|&i| i >= nv)
        || triangle_patch.len() != triangles.len()
        || triangle_ring.len() != triangles.len()
        || texture_data.len() != meta.textures.len()
    {
        return Err(corrupt("sections disagree with each other"));
    }
    Ok(BakedScene {
        meta,
        vertices,
        triangles,
        triangle_patch,
        triangle_ring,
        texture_data,
    })
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CacheError> {
    let file = path.display().to_string();
    let io = |source| CacheError::Io {
        file: file.clone(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(io)?;
    tmp.write_all(bytes).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

pub fn save(path: &Path, scene: &BakedScene) -> Result<(), CacheError> {
    write_atomic(path, &to_bytes(scene))
}

pub fn load(path: &Path, expected_hash: Option<u64>) -> Result<BakedScene, CacheError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CacheError::Io {
        file: file.clone(),
        source,
    })?;
    from_bytes(&file, &bytes, expected_hash)
}
