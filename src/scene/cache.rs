//! The baked-scene cache (what ESFF was for in the thesis, §A.2): a versioned, checksummed
//! binary file that loads in milliseconds. Written atomically (temporary file in the same
//! folder, then rename), so a crash or a bad input never leaves a half-written cache.
//!
//! Layout, little-endian:
//! ```text
//! magic "EBSCENE\0" | format u32 | 0 u32 | input_hash u64 | payload_len u64 | crc32 u32 | 0 u32
//! payload: meta JSON, vertices, triangles, triangle_patch, triangle_ring, triangle_region,
//!          vertex_fold_mm, textures,
//!          visibility (empty: none), each as (byte length u64, bytes)
//! ```
//! The CRC-32 (IEEE, crc32fast) covers header bytes 8 to 31 and 36 to 39 (everything but the
//! magic and the CRC itself) and then the payload, so no flipped bit anywhere loads. A cache whose `input_hash` differs from
//! that of the scene being run is stale and is refused with a message saying to re-bake.
//!
//! The temporary file of an atomic write is named `.<file>.tmp-<pid>-<6 random>` beside its
//! target. A writer killed (`kill -9`, power loss) before its rename leaves it behind; the
//! next load or write of the same file removes such leftovers when their writer process is
//! gone or they have not been written to for a minute ([`remove_stale_temporaries`]). Files
//! of other programs are never touched: only names of that exact form for that file, and
//! `.tmpXXXXXX` files (the name older builds used) that begin with this format's magic.

use super::{BakedScene, BakedVertex, SceneMeta};
use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"EBSCENE\0";
/// Bump when the layout or the meaning of any baked value changes.
/// 2: the centre line carries its branch points (`Centerline::branches`); the mucous weight
/// is smooth across patch borders and the Z-line coordinate serrated (issue 11).
/// 3: a last section holds the potentially visible sets (`scene::visibility`, issue 12).
/// 4: the triangles' regions after their rings; the lesions, junction and stiffness in the
/// meta; the checksum covers the header too (issue 13).
pub const FORMAT_VERSION: u32 = 4;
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
    section(&mut payload, &scene.triangle_region);
    section(&mut payload, bytemuck::cast_slice(&scene.vertex_fold_mm));
    payload.extend_from_slice(&(scene.texture_data.len() as u64).to_le_bytes());
    for t in &scene.texture_data {
        section(&mut payload, t);
    }
    section(
        &mut payload,
        &scene
            .visibility
            .as_ref()
            .map(|v| v.to_bytes())
            .unwrap_or_default(),
    );
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&scene.meta.input_hash.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = checksum(&out);
    out[32..36].copy_from_slice(&crc.to_le_bytes());
    out
}

/// The CRC of a whole cache file: header bytes 8..32 and 36..40, then the payload.
fn checksum(file: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&file[8..32]);
    h.update(&file[36..HEADER]);
    h.update(&file[HEADER..]);
    h.finalize()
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
    if checksum(bytes) != crc {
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
    let mut sections = Sections { payload, at: 0 };
    let mut next = |what: &str| {
        sections
            .take(&format!("section {what}"))
            .map_err(|e| corrupt(&e))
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
    let triangle_region = next("triangle_region")?.to_vec();
    let fb = next("vertex_fold_mm")?;
    if fb.len() % 4 != 0 {
        return Err(cast_err("vertex_fold_mm"));
    }
    let vertex_fold_mm: Vec<f32> = bytemuck::pod_collect_to_vec(fb);
    let ntex = sections.len("texture count").map_err(|e| corrupt(&e))?;
    let mut texture_data = Vec::with_capacity(ntex.min(64));
    for i in 0..ntex {
        let s = sections
            .take(&format!("texture {i}"))
            .map_err(|e| corrupt(&e))?;
        texture_data.push(s.to_vec());
    }
    let visibility = sections
        .take("visibility section")
        .map_err(|e| corrupt(&e))
        .and_then(|s| super::visibility::Visibility::from_bytes(s).map_err(|e| corrupt(&e)))?;
    if sections.at != payload.len() {
        return Err(corrupt("bytes after the last section"));
    }
    let nv = vertices.len() as u32;
    if triangles.iter().flatten().any(|&i| i >= nv)
        || triangle_patch.len() != triangles.len()
        || triangle_ring.len() != triangles.len()
        || triangle_region.len() != triangles.len()
        || !(vertex_fold_mm.is_empty() || vertex_fold_mm.len() == vertices.len())
        || triangle_region
            .iter()
            .any(|&r| super::regions::Region::from_code(r).is_none())
        || texture_data.len() != meta.textures.len()
        || visibility
            .as_ref()
            .is_some_and(|v| v.triangles != triangles.len())
    {
        return Err(corrupt("sections disagree with each other"));
    }
    Ok(BakedScene {
        meta,
        vertices,
        triangles,
        triangle_patch,
        triangle_ring,
        triangle_region,
        vertex_fold_mm,
        texture_data,
        visibility,
    })
}

/// A temporary this long untouched is stale even if a process with its writer's pid lives
/// (a pid can be reused; a live writer keeps writing, so its file stays fresh).
pub const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(60);

fn dir_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

fn temp_prefix(path: &Path) -> Option<String> {
    Some(format!(".{}.tmp-", path.file_name()?.to_str()?))
}

/// The writer's pid, if `name` is one of our temporaries for the file whose prefix is given.
fn our_temporary(name: &str, prefix: &str) -> Option<u32> {
    let rest = name.strip_prefix(prefix)?;
    let (pid, rand) = rest.split_once('-')?;
    let pid_ok = !pid.is_empty() && pid.len() <= 10 && pid.bytes().all(|b| b.is_ascii_digit());
    let rand_ok = rand.len() == 6 && rand.bytes().all(|b| b.is_ascii_alphanumeric());
    if pid_ok && rand_ok {
        pid.parse().ok()
    } else {
        None
    }
}

/// A `.tmpXXXXXX` name, the one `tempfile`'s default gives (and older builds used).
fn legacy_temporary(name: &str) -> bool {
    name.strip_prefix(".tmp")
        .is_some_and(|r| r.len() == 6 && r.bytes().all(|b| b.is_ascii_alphanumeric()))
}

/// Is there a process with this pid? (Unknown counts as alive: the age rule decides.)
fn process_alive(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return true;
    };
    if p <= 0 {
        return true;
    }
    // SAFETY: signal 0 sends nothing; it only asks whether the pid exists. p > 0, so it
    // names one process, never a process group.
    let r = unsafe { libc::kill(p, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Remove the temporaries that interrupted atomic writes of `path` left beside it (see the
/// module's docs for which); returns what was removed. Errors (a folder that cannot be
/// listed, a file that vanished meanwhile) are not errors of the load or write that asks.
pub fn remove_stale_temporaries(path: &Path) -> Vec<std::path::PathBuf> {
    let mut removed = Vec::new();
    let Some(prefix) = temp_prefix(path) else {
        return removed;
    };
    let Ok(entries) = std::fs::read_dir(dir_of(path)) else {
        return removed;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        let ours = our_temporary(name, &prefix);
        let legacy = ours.is_none() && legacy_temporary(name);
        if ours.is_none() && !legacy {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        if !meta.is_file() {
            continue;
        }
        let old = meta
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= STALE_AFTER);
        let stale = match ours {
            Some(pid) => old || (pid != std::process::id() && !process_alive(pid)),
            // a legacy name is only ours if the file holds a cache's start
            None => old && starts_with_magic(&e.path()),
        };
        if stale && std::fs::remove_file(e.path()).is_ok() {
            tracing::info!(
                "removed {}, left by an interrupted write of {}",
                e.path().display(),
                path.display()
            );
            removed.push(e.path());
        }
    }
    removed
}

fn starts_with_magic(p: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 8];
    std::fs::File::open(p)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == MAGIC
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then a rename. Stale
/// temporaries of earlier, interrupted writes of `path` are removed first.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CacheError> {
    let file = path.display().to_string();
    let io = |source| CacheError::Io {
        file: file.clone(),
        source,
    };
    remove_stale_temporaries(path);
    let prefix = format!(
        "{}{}-",
        temp_prefix(path).unwrap_or_else(|| ".tmp-".into()),
        std::process::id()
    );
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .rand_bytes(6)
        .tempfile_in(dir_of(path))
        .map_err(io)?;
    tmp.write_all(bytes).map_err(io)?;
    // the mode a plain create gives (0666 less the umask), not the temporary file's 0600; a
    // file replaced keeps its own
    let mode = std::fs::metadata(path)
        .map(|m| m.permissions())
        .unwrap_or_else(|_| std::fs::Permissions::from_mode(0o666 & !umask()));
    tmp.as_file().set_permissions(mode).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// The process's file-creation mask (read by setting it and putting it back).
fn umask() -> u32 {
    // SAFETY: umask only swaps the process's mask, and the old one is restored at once
    unsafe {
        let m = libc::umask(0o022);
        libc::umask(m);
        m as u32
    }
}

pub fn save(path: &Path, scene: &BakedScene) -> Result<(), CacheError> {
    write_atomic(path, &to_bytes(scene))
}

/// Read a cache (and remove stale temporaries of interrupted writes beside it).
pub fn load(path: &Path, expected_hash: Option<u64>) -> Result<BakedScene, CacheError> {
    remove_stale_temporaries(path);
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CacheError::Io {
        file: file.clone(),
        source,
    })?;
    from_bytes(&file, &bytes, expected_hash)
}

/// The cache's payload read front to back: each piece a little-endian u64 length, a section
/// that many bytes long after it.
struct Sections<'a> {
    payload: &'a [u8],
    at: usize,
}

impl<'a> Sections<'a> {
    /// The next u64 (a length or a count); what is missing is named `what`.
    fn len(&mut self, what: &str) -> Result<usize, String> {
        let n = self
            .payload
            .get(self.at..self.at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
            .ok_or_else(|| format!("missing {what}"))?;
        self.at += 8;
        Ok(n)
    }

    /// The next length-prefixed section, named `what` where it is missing or overruns.
    fn take(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.len(what)?;
        let s = self
            .payload
            .get(self.at..self.at.saturating_add(n))
            .ok_or_else(|| format!("{what} overruns the file"))?;
        self.at += n;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    fn touch(p: &Path, bytes: &[u8], age: Duration) {
        std::fs::write(p, bytes).unwrap();
        let f = std::fs::File::options().write(true).open(p).unwrap();
        f.set_modified(SystemTime::now() - age).unwrap();
    }

    /// A pid that no process has now: a child that has exited and been reaped.
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("true").spawn().unwrap();
        let pid = c.id();
        c.wait().unwrap();
        assert!(!process_alive(pid), "pid {pid} was reused at once");
        pid
    }

    #[test]
    fn only_our_stale_temporaries_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("c.ebscene");
        let me = std::process::id();
        let dead = dead_pid();
        let fresh = Duration::ZERO;
        let old = Duration::from_secs(120);
        let p = |n: &str| dir.path().join(n);
        // (name, contents, age, removed?)
        let cases: [(String, &[u8], Duration, bool); 10] = [
            (format!(".c.ebscene.tmp-{dead}-aB3xY9"), b"", fresh, true),
            (
                format!(".c.ebscene.tmp-{me}-aB3xY9"),
                b"EBSCENE\0..",
                fresh,
                false,
            ),
            (
                format!(".c.ebscene.tmp-{me}-Qw2e4R"),
                b"EBSCENE\0..",
                old,
                true,
            ),
            (format!(".other.ebscene.tmp-{dead}-aB3xY9"), b"", old, false),
            (format!(".c.ebscene.tmp-{dead}-aB3xY9.txt"), b"", old, false),
            (".tmpAb12Cd".into(), b"EBSCENE\0 an old build's", old, true),
            (
                ".tmpZz99Yy".into(),
                b"EBSCENE\0 being written",
                fresh,
                false,
            ),
            (".tmpQq11Ww".into(), b"another program's", old, false),
            (".tmpshort".into(), b"EBSCENE\0", old, false),
            ("notes.txt".into(), b"EBSCENE\0", old, false),
        ];
        for (name, bytes, age, _) in &cases {
            touch(&p(name), bytes, *age);
        }
        let removed = remove_stale_temporaries(&cache);
        for (name, _, _, gone) in &cases {
            assert_eq!(!p(name).exists(), *gone, "{name}");
        }
        assert_eq!(removed.len(), cases.iter().filter(|c| c.3).count());
        // and a load (of a cache that is not there) or a write does the same
        touch(&p(&format!(".c.ebscene.tmp-{dead}-zzzzzz")), b"", fresh);
        assert!(load(&cache, None).is_err());
        assert!(!p(&format!(".c.ebscene.tmp-{dead}-zzzzzz")).exists());
        touch(&p(&format!(".c.ebscene.tmp-{dead}-yyyyyy")), b"", fresh);
        write_atomic(&cache, b"x").unwrap();
        assert!(!p(&format!(".c.ebscene.tmp-{dead}-yyyyyy")).exists());
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| our_temporary(n, ".c.ebscene.tmp-").is_some())
            .collect();
        assert_eq!(
            left,
            vec![format!(".c.ebscene.tmp-{me}-aB3xY9")],
            "the write's own temporary was renamed"
        );
    }

    #[test]
    fn a_write_names_its_temporary_by_file_and_pid() {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("x.ebscene");
        let prefix = temp_prefix(&cache).unwrap();
        assert_eq!(prefix, ".x.ebscene.tmp-");
        let me = std::process::id();
        assert_eq!(
            our_temporary(&format!(".x.ebscene.tmp-{me}-a1B2c3"), &prefix),
            Some(me)
        );
        assert_eq!(our_temporary(".x.ebscene.tmp--a1B2c3", &prefix), None);
        assert_eq!(our_temporary(".x.ebscene.tmp-12-a1B2c", &prefix), None);
        assert_eq!(our_temporary(".y.ebscene.tmp-12-a1B2c3", &prefix), None);
        // a write in progress has exactly that name: hold one open and look
        let tmp = tempfile::Builder::new()
            .prefix(&format!("{prefix}{me}-"))
            .rand_bytes(6)
            .tempfile_in(dir.path())
            .unwrap();
        let name = tmp
            .path()
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .to_string();
        assert_eq!(our_temporary(&name, &prefix), Some(me), "{name}");
        assert!(
            remove_stale_temporaries(&cache).is_empty(),
            "a live write is left alone"
        );
        assert!(tmp.path().exists());
    }
}
