//! numpy arrays in and out: every input is checked for its dtype, shape and C-contiguity before its buffer is
//! read (a `ValueError` naming the argument, what it must be and what it is), and outputs are new arrays that
//! own their data.

use geometry::{pose_from_rt, Intrinsics, Pose};
use nalgebra::{Matrix3, Point3, Vector3};
use numpy::{Element, PyArray1, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// `obj` as a C-contiguous array of `T` with `ndim` dimensions whose sizes match `shape` (`None` = any), or a
/// `ValueError` saying what `name` must be and what it is.
pub fn checked<'py, T: Element>(
    name: &str,
    obj: &Bound<'py, PyAny>,
    shape: &[Option<usize>],
    expected: &str,
) -> PyResult<Bound<'py, numpy::PyArrayDyn<T>>> {
    let py = obj.py();
    let Ok(arr) = obj.cast::<PyUntypedArray>() else {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a numpy array ({expected}), got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "an object".into())
        )));
    };
    let dtype = arr.dtype();
    let dims: Vec<String> = arr.shape().iter().map(|d| d.to_string()).collect();
    let dims = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let got = format!(
        "{} array of shape {dims}",
        dtype.str().map(|s| s.to_string()).unwrap_or_default()
    );
    if !dtype.is_equiv_to(&numpy::dtype::<T>(py)) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {expected}, got a {got}"
        )));
    }
    let dims = arr.shape();
    if dims.len() != shape.len() || dims.iter().zip(shape).any(|(d, s)| s.is_some_and(|s| s != *d)) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {expected}, got a {got}"
        )));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name}: the array is not C-contiguous (a slice or a transpose); pass np.ascontiguousarray({name})"
        )));
    }
    Ok(arr.cast::<numpy::PyArrayDyn<T>>()?.clone())
}

/// The values of a checked array, row-major.
pub fn values<T: Element + Copy>(arr: &Bound<'_, numpy::PyArrayDyn<T>>) -> PyResult<Vec<T>> {
    Ok(arr.readonly().as_slice()?.to_vec())
}

/// A 3×3 float64 `K` and an image size as [`Intrinsics`]; a skewed or non-pinhole `K` is refused.
pub fn intrinsics(name: &str, obj: &Bound<'_, PyAny>, width: u32, height: u32) -> PyResult<Intrinsics> {
    let v = values(&checked::<f64>(
        name,
        obj,
        &[Some(3), Some(3)],
        "a float64 array of shape (3, 3)",
    )?)?;
    let k = Matrix3::from_row_slice(&v);
    if k[(0, 1)] != 0.0 || k[(1, 0)] != 0.0 || k[(2, 0)] != 0.0 || k[(2, 1)] != 0.0 || k[(2, 2)] != 1.0 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a pinhole K [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {:?}",
            k.transpose().as_slice()
        )));
    }
    if !(k[(0, 0)] > 0.0 && k[(1, 1)] > 0.0) {
        return Err(PyValueError::new_err(format!("{name}: fx and fy must be positive")));
    }
    Ok(Intrinsics::from_matrix(&k, width, height))
}

/// A 4×4 float64 rigid transform (`T_cam_obj`, metres) as a [`Pose`], its matrix kept exactly; refused when the
/// last row is not `[0, 0, 0, 1]` or the rotation is not orthonormal within 1e-4 (dataset poses are stored to about 1e-6).
pub fn pose(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let v = values(&checked::<f64>(
        name,
        obj,
        &[Some(4), Some(4)],
        "a float64 array of shape (4, 4)",
    )?)?;
    if v[12..] != [0.0, 0.0, 0.0, 1.0] {
        return Err(PyValueError::new_err(format!(
            "{name}: the last row must be [0, 0, 0, 1], got {:?}",
            &v[12..]
        )));
    }
    let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let off = (r.transpose() * r - Matrix3::identity()).norm();
    if !(off < 1e-4 && r.determinant() > 0.0) || v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: the rotation block is not a rotation (|RᵀR − I| = {off:.2e}, det = {:.6})",
            r.determinant()
        )));
    }
    Ok(pose_from_rt(r, Vector3::new(v[3], v[7], v[11])))
}

/// An (N, 3) float64 array of points (metres).
pub fn points(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Point3<f64>>> {
    let v = values(&checked::<f64>(
        name,
        obj,
        &[None, Some(3)],
        "a float64 array of shape (N, 3)",
    )?)?;
    if v.is_empty() {
        return Err(PyValueError::new_err(format!("{name}: no points")));
    }
    Ok(v.chunks_exact(3).map(|p| Point3::new(p[0], p[1], p[2])).collect())
}

/// `values` as a new array of `shape`.
pub fn array<'py, T: Element>(py: Python<'py>, values: Vec<T>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, values).reshape(shape)?.into_any())
}

/// A pose as a new (4, 4) float64 array.
pub fn pose_array<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyAny>> {
    array(py, p.to_homogeneous().transpose().as_slice().to_vec(), &[4, 4])
}

/// `K` as a new (3, 3) float64 array.
pub fn k_array<'py>(py: Python<'py>, k: &Intrinsics) -> PyResult<Bound<'py, PyAny>> {
    array(py, k.matrix().transpose().as_slice().to_vec(), &[3, 3])
}
