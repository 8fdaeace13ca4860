//! The binary container of the asset's large arrays.
//!
//! Layout (little-endian): magic (8 bytes) · kind (8 bytes, NUL-padded) · `u64` header length · header (JSON) ·
//! `u64` array count · per array: `u64` byte length, bytes · `u64` checksum over every preceding byte. The magic
//! names the checksum: `b"PXTNRF2\0"` (written now) uses [`lanes_fnv1a64`] (four interleaved FNV-1a lanes over
//! 8-byte words, ~10× faster than byte-wise), `b"PXTNERF\0"` (asset format 1, still read) uses [`fnv1a64`] byte
//! by byte. A reader checks the magic, kind, lengths and checksum before it parses anything, so truncation and
//! bit flips are reported as [`NerfError::Corrupt`] with the file and the failing part. Arrays are handed out as
//! slices of the one buffer the file was read into (no per-array copy).

use super::NerfError;
use std::path::Path;

/// Magic of blobs checksummed with [`lanes_fnv1a64`] (written by this build).
const MAGIC: &[u8; 8] = b"PXTNRF2\0";
/// Magic of blobs checksummed byte-wise with [`fnv1a64`] (asset format 1).
const MAGIC_V1: &[u8; 8] = b"PXTNERF\0";

/// FNV-1a 64 over `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// FNV-1a 64 run as four independent lanes over the little-endian 8-byte words of `bytes` (word `i` goes to
/// lane `i mod 4`, each word folded in as one 64-bit value), the trailing `len mod 32` bytes byte-wise into
/// lane 0, then the 32 bytes of the four lane states byte-wise through [`fnv1a64`].
pub fn lanes_fnv1a64(bytes: &[u8]) -> u64 {
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut lanes = [
        0xcbf2_9ce4_8422_2325u64 ^ 1,
        0xcbf2_9ce4_8422_2325 ^ 2,
        0xcbf2_9ce4_8422_2325 ^ 3,
        0xcbf2_9ce4_8422_2325 ^ 4,
    ];
    let blocks = bytes.chunks_exact(32);
    let tail = blocks.remainder();
    for block in blocks {
        for (l, w) in lanes.iter_mut().zip(block.chunks_exact(8)) {
            *l ^= u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
            *l = l.wrapping_mul(PRIME);
        }
    }
    for b in tail {
        lanes[0] ^= *b as u64;
        lanes[0] = lanes[0].wrapping_mul(PRIME);
    }
    let mut all = [0u8; 32];
    for (d, l) in all.chunks_exact_mut(8).zip(lanes) {
        d.copy_from_slice(&l.to_le_bytes());
    }
    fnv1a64(&all)
}

/// A blob read from disk: its JSON header and its arrays (slices of one buffer).
#[derive(Debug)]
pub struct Blob {
    /// The JSON header.
    pub header: serde_json::Value,
    buf: Vec<u8>,
    ranges: Vec<std::ops::Range<usize>>,
}

impl Blob {
    /// Number of arrays.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }
    /// True when the blob holds no array.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }
    /// Array `i` (panics when `i ≥ len()`).
    pub fn array(&self, i: usize) -> &[u8] {
        &self.buf[self.ranges[i].clone()]
    }
}

/// Writes a blob of `kind` (≤ 8 bytes) with a JSON `header` and raw `arrays`.
pub fn write(path: &Path, kind: &str, header: &serde_json::Value, arrays: &[&[u8]]) -> Result<(), NerfError> {
    let head = serde_json::to_vec(header).map_err(|e| NerfError::corrupt(path, "header", e.to_string()))?;
    let total: usize = arrays.iter().map(|a| a.len() + 8).sum::<usize>() + head.len() + 40;
    let mut buf = Vec::with_capacity(total);
    buf.extend_from_slice(MAGIC);
    let mut k = [0u8; 8];
    for (d, s) in k.iter_mut().zip(kind.bytes()) {
        *d = s;
    }
    buf.extend_from_slice(&k);
    buf.extend_from_slice(&(head.len() as u64).to_le_bytes());
    buf.extend_from_slice(&head);
    buf.extend_from_slice(&(arrays.len() as u64).to_le_bytes());
    for a in arrays {
        buf.extend_from_slice(&(a.len() as u64).to_le_bytes());
        buf.extend_from_slice(a);
    }
    let sum = lanes_fnv1a64(&buf);
    buf.extend_from_slice(&sum.to_le_bytes());
    std::fs::write(path, &buf).map_err(|e| NerfError::io(path, e))
}

/// Reads a blob of `kind` (either magic): its JSON header and arrays.
pub fn read(path: &Path, kind: &str) -> Result<Blob, NerfError> {
    let buf = read_regular(path)?;
    let bad = |field: &str, msg: String| NerfError::corrupt(path, field, msg);
    if buf.len() < 40 || (&buf[..8] != MAGIC && &buf[..8] != MAGIC_V1) {
        return Err(bad("magic", "not a PixTrack NeRF blob (or truncated)".into()));
    }
    let body = buf.len() - 8;
    let stored = u64::from_le_bytes(buf[body..].try_into().unwrap_or([0; 8]));
    let sum = if &buf[..8] == MAGIC {
        lanes_fnv1a64(&buf[..body])
    } else {
        fnv1a64(&buf[..body])
    };
    if sum != stored {
        return Err(bad(
            "checksum",
            "content does not match its checksum (corrupt or truncated file)".into(),
        ));
    }
    let k: String = buf[8..16].iter().take_while(|b| **b != 0).map(|b| *b as char).collect();
    if k != kind {
        return Err(bad("kind", format!("expected {kind:?}, found {k:?}")));
    }
    let mut pos = 16usize;
    let take_u64 = |pos: &mut usize, what: &str| -> Result<u64, NerfError> {
        if *pos + 8 > body {
            return Err(bad(what, "truncated".into()));
        }
        let v = u64::from_le_bytes(buf[*pos..*pos + 8].try_into().unwrap_or([0; 8]));
        *pos += 8;
        Ok(v)
    };
    let hl = take_u64(&mut pos, "header length")? as usize;
    if hl > body - pos {
        return Err(bad("header", "truncated".into()));
    }
    let header: serde_json::Value =
        serde_json::from_slice(&buf[pos..pos + hl]).map_err(|e| bad("header", e.to_string()))?;
    pos += hl;
    let n = take_u64(&mut pos, "array count")? as usize;
    let mut ranges = Vec::with_capacity(n.min(64));
    for i in 0..n {
        let len = take_u64(&mut pos, &format!("array {i} length"))? as usize;
        if len > body - pos {
            return Err(bad(&format!("array {i}"), "truncated".into()));
        }
        ranges.push(pos..pos + len);
        pos += len;
    }
    Ok(Blob { header, buf, ranges })
}

/// Reads a whole file that must be a regular file: a FIFO or a device in an asset folder would block the read.
pub fn read_regular(path: &Path) -> Result<Vec<u8>, NerfError> {
    if let Ok(m) = std::fs::metadata(path) {
        if !m.is_file() {
            return Err(NerfError::corrupt(
                path,
                "file",
                "not a regular file (a folder, FIFO, socket or device)",
            ));
        }
    }
    std::fs::read(path).map_err(|e| NerfError::io(path, e))
}

#[cfg(test)]
/// Writes a blob with the format-1 magic and byte-wise checksum (to test that old assets still load).
pub(crate) fn write_v1(path: &Path, kind: &str, header: &serde_json::Value, arrays: &[&[u8]]) {
    write(path, kind, header, arrays).unwrap();
    let mut buf = std::fs::read(path).unwrap();
    buf[..8].copy_from_slice(MAGIC_V1);
    let body = buf.len() - 8;
    let sum = fnv1a64(&buf[..body]);
    buf[body..].copy_from_slice(&sum.to_le_bytes());
    std::fs::write(path, buf).unwrap();
}

/// `f32` values as little-endian bytes.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Little-endian bytes as `f32` values (`None` when the length is not a multiple of 4).
pub fn bytes_f32(b: &[u8]) -> Option<Vec<f32>> {
    (b.len() % 4 == 0).then(|| {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    })
}

/// `i32` values as little-endian bytes.
pub fn i32_bytes(v: &[i32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Little-endian bytes as `i32` values (`None` when the length is not a multiple of 4).
pub fn bytes_i32(b: &[u8]) -> Option<Vec<i32>> {
    (b.len() % 4 == 0).then(|| {
        b.chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    })
}
