//! YCB-Video `NNNNNN-meta.mat` (MATLAB v5) through the `matfile` crate.
//!
//! Variables read: `poses` 3×4×N `[R|t]` object→camera (metres, frame Y; stored column-major, so element
//! (r, c, n) is at `r + 3c + 12n`; N = 1 may be stored as plain 3×4), `cls_indexes` (N×1 or 1×N, 1-based class
//! ids), `intrinsic_matrix` 3×3, `factor_depth`, `center` N×2 (optional), `rotation_translation_matrix` 3×4
//! (optional, absent in `data_syn`). Any of them may be double, single or an integer type: all are read.
//! `vertmap` is not read (it is large and the tracker does not use it). Checked: the file's framing (a file cut
//! short is named as truncated), each pose finite, its rotation orthonormal with det +1 (to 1e-3, as `gt.json`'s)
//! and its origin in front of the camera.

use crate::error::{DatasetError, Result};
use geometry::{pose_from_rt, pose_is_finite, Pose};
use nalgebra::{Matrix3, Matrix3x4, Vector3};
use std::path::Path;

/// The parsed content of one `-meta.mat`.
#[derive(Debug, Clone)]
pub struct Meta {
    /// `T_cam_obj` per object, in the order of `cls_indexes`.
    pub poses: Vec<Pose>,
    /// 1-based class index per object (= BOP ycbv obj id = line of `classes.txt`).
    pub cls_indexes: Vec<u32>,
    /// The camera matrix `K` (OpenCV).
    pub intrinsic_matrix: Matrix3<f64>,
    /// Depth PNG scale: metres = value / factor_depth.
    pub factor_depth: f64,
    /// Projected object centres, pixels, one per object (empty when absent).
    pub center: Vec<[f64; 2]>,
    /// Camera-to-world `[R|t]` of this frame, when present.
    pub rotation_translation_matrix: Option<Matrix3x4<f64>>,
}

struct MatVar<'a> {
    size: &'a [usize],
    values: Vec<f64>,
}

fn numeric_values(data: &matfile::NumericData) -> Vec<f64> {
    use matfile::NumericData as N;
    match data {
        N::Double { real, .. } => real.clone(),
        N::Single { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::Int8 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::UInt8 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::Int16 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::UInt16 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::Int32 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::UInt32 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::Int64 { real, .. } => real.iter().map(|v| *v as f64).collect(),
        N::UInt64 { real, .. } => real.iter().map(|v| *v as f64).collect(),
    }
}

fn var<'a>(mat: &'a matfile::MatFile, name: &str) -> Option<MatVar<'a>> {
    mat.find_by_name(name).map(|a| MatVar {
        size: a.size().as_slice(),
        values: numeric_values(a.data()),
    })
}

fn required<'a>(mat: &'a matfile::MatFile, path: &Path, name: &str) -> Result<MatVar<'a>> {
    var(mat, name).ok_or_else(|| DatasetError::invalid(path, name, "variable missing"))
}

fn shape_str(size: &[usize]) -> String {
    size.iter().map(|s| s.to_string()).collect::<Vec<_>>().join("×")
}

/// Checks the MAT v5 framing: the 128-byte header, then data elements whose tags (type, byte count) must fit in
/// the file. A file cut short (a copy that stopped, a full disk) is named as such instead of as a missing
/// variable.
fn check_framing(path: &Path, bytes: &[u8]) -> Result<()> {
    if bytes.len() < 128 {
        return Err(DatasetError::invalid(
            path,
            "MAT-file",
            format!("truncated: {} bytes, shorter than the 128-byte header", bytes.len()),
        ));
    }
    let little = match &bytes[126..128] {
        b"IM" => true,
        b"MI" => false,
        _ => {
            return Err(DatasetError::invalid(
                path,
                "MAT-file",
                "not a MATLAB v5 file (no endian mark at byte 126)",
            ))
        }
    };
    let u32_at = |i: usize| {
        let b: [u8; 4] = bytes[i..i + 4].try_into().unwrap_or([0; 4]);
        if little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }
    };
    let mut pos = 128usize;
    while bytes.len() - pos >= 8 {
        let (ty, n) = (u32_at(pos), u32_at(pos + 4) as usize);
        if ty >> 16 != 0 {
            // small data element: 4 bytes of data inside its 8-byte tag
            pos += 8;
            continue;
        }
        let end = pos + 8 + n;
        if end > bytes.len() {
            return Err(DatasetError::invalid(
                path,
                "MAT-file",
                format!(
                    "truncated: the data element at byte {pos} declares {n} bytes, the file ends {} bytes after its \
                     tag ({} bytes in all)",
                    bytes.len() - pos - 8,
                    bytes.len()
                ),
            ));
        }
        // uncompressed elements are padded to 8 bytes, compressed ones (type 15) are not
        pos = if ty == 15 { end } else { end.div_ceil(8) * 8 };
    }
    Ok(())
}

/// Reads a `-meta.mat` file.
pub fn read_meta(path: &Path) -> Result<Meta> {
    let bytes = crate::error::read_bytes(path)?;
    check_framing(path, &bytes)?;
    let mat = matfile::MatFile::parse(bytes.as_slice())
        .map_err(|e| DatasetError::invalid(path, "MAT-file", format!("cannot parse: {e:?}")))?;

    // poses: 3×4×N (or 3×4 for one object).
    let poses_var = required(&mat, path, "poses")?;
    let n = match poses_var.size {
        [3, 4] => 1,
        [3, 4, n] => *n,
        other => {
            return Err(DatasetError::invalid(
                path,
                "poses",
                format!("expected 3×4×N, got {}", shape_str(other)),
            ))
        }
    };
    if poses_var.values.len() != 12 * n {
        return Err(DatasetError::invalid(
            path,
            "poses",
            "data length does not match its shape",
        ));
    }
    let mut poses = Vec::with_capacity(n);
    for k in 0..n {
        let at = |r: usize, c: usize| poses_var.values[r + 3 * c + 12 * k];
        let r = Matrix3::from_fn(at);
        let t = Vector3::new(at(0, 3), at(1, 3), at(2, 3));
        let pose = pose_from_rt(r, t);
        if !pose_is_finite(&pose) {
            return Err(DatasetError::invalid(
                path,
                format!("poses[:,:,{k}]"),
                "contains NaN or infinity",
            ));
        }
        // the same test as gt.json's: orthonormal to 1e-3 with det +1
        let ortho = (r.transpose() * r - Matrix3::identity()).amax();
        if ortho > 1e-3 || r.determinant() < 0.0 {
            return Err(DatasetError::invalid(
                path,
                format!("poses[:,:,{k}]"),
                format!(
                    "rotation is not orthonormal with det +1 (|RᵀR − I| = {ortho:.2e}, det {:.3})",
                    r.determinant()
                ),
            ));
        }
        if t.z <= 0.0 {
            return Err(DatasetError::invalid(
                path,
                format!("poses[:,:,{k}]"),
                format!("the object's origin is behind the camera (z = {} m)", t.z),
            ));
        }
        poses.push(pose);
    }

    // cls_indexes: N×1 or 1×N, any numeric type, 1-based.
    let cls = required(&mat, path, "cls_indexes")?;
    if cls.size.iter().filter(|&&s| s != 1).count() > 1 || cls.values.len() != n {
        return Err(DatasetError::invalid(
            path,
            "cls_indexes",
            format!("expected {n}×1 or 1×{n} to match poses, got {}", shape_str(cls.size)),
        ));
    }
    let mut cls_indexes = Vec::with_capacity(n);
    for v in &cls.values {
        if !(v.is_finite() && *v >= 1.0 && v.fract() == 0.0) {
            return Err(DatasetError::invalid(
                path,
                "cls_indexes",
                format!("not a 1-based class index: {v}"),
            ));
        }
        cls_indexes.push(*v as u32);
    }

    let k = required(&mat, path, "intrinsic_matrix")?;
    if k.size != [3, 3] {
        return Err(DatasetError::invalid(
            path,
            "intrinsic_matrix",
            format!("expected 3×3, got {}", shape_str(k.size)),
        ));
    }
    let intrinsic_matrix = Matrix3::from_fn(|r, c| k.values[r + 3 * c]);
    if !intrinsic_matrix.iter().all(|v| v.is_finite())
        || intrinsic_matrix[(0, 0)] <= 0.0
        || intrinsic_matrix[(1, 1)] <= 0.0
    {
        return Err(DatasetError::invalid(
            path,
            "intrinsic_matrix",
            "not a valid camera matrix",
        ));
    }

    let fd = required(&mat, path, "factor_depth")?;
    let factor_depth = match fd.values.as_slice() {
        [v] if v.is_finite() && *v > 0.0 => *v,
        other => {
            return Err(DatasetError::invalid(
                path,
                "factor_depth",
                format!("expected one positive number, got {other:?}"),
            ))
        }
    };

    let center = match var(&mat, "center") {
        None => Vec::new(),
        Some(c) => {
            if c.values.len() != 2 * n {
                return Err(DatasetError::invalid(
                    path,
                    "center",
                    format!("expected {n}×2, got {}", shape_str(c.size)),
                ));
            }
            (0..n).map(|i| [c.values[i], c.values[i + n]]).collect()
        }
    };

    let rotation_translation_matrix = match var(&mat, "rotation_translation_matrix") {
        None => None,
        Some(m) if m.size == [3, 4] => Some(Matrix3x4::from_fn(|r, c| m.values[r + 3 * c])),
        Some(m) => {
            return Err(DatasetError::invalid(
                path,
                "rotation_translation_matrix",
                format!("expected 3×4, got {}", shape_str(m.size)),
            ))
        }
    };

    Ok(Meta {
        poses,
        cls_indexes,
        intrinsic_matrix,
        factor_depth,
        center,
        rotation_translation_matrix,
    })
}
