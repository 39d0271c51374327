//! numpy arrays in and out: every input is checked for dtype, shape and finiteness before any
//! Rust code sees it, and every failure names the argument.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{error, Kind};

/// A checked float array: its numbers in C (row-major) order and its shape.
pub struct Floats {
    /// The values, row-major.
    pub values: Vec<f64>,
    /// The shape.
    pub shape: Vec<usize>,
}

/// A shape as Python prints it: `(2,)`, `(25, 256, 6)`.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reads `obj` as an array of floats named `arg`: a numpy array of dtype float32 or float64
/// (any memory layout), or a (nested) sequence of numbers. Other dtypes raise `DtypeError`,
/// NaN or infinities `NonFiniteError`.
pub fn floats(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Floats> {
    let py = obj.py();
    let array = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => {
            // A list or tuple: numpy reads it as float64, or says why it cannot.
            let numpy = py.import("numpy")?;
            let converted = numpy
                .call_method1("asarray", (obj, numpy.getattr("float64")?))
                .map_err(|e| {
                    error(
                        Kind::Dtype,
                        format!(
                            "{arg}: expected an array of floats, got {} ({})",
                            obj.get_type()
                                .name()
                                .map_or_else(|_| "?".into(), |n| n.to_string()),
                            e.value(py)
                        ),
                    )
                })?;
            converted.cast_into::<PyUntypedArray>()?
        }
    };
    let dtype = array.dtype();
    let shape = array.shape().to_vec();
    let values: Vec<f64> = if let Ok(a) = array.cast::<PyArrayDyn<f64>>() {
        a.try_readonly()
            .map_err(|e| error(Kind::Argument, format!("{arg}: {e}")))?
            .as_array()
            .iter()
            .copied()
            .collect()
    } else if let Ok(a) = array.cast::<PyArrayDyn<f32>>() {
        a.try_readonly()
            .map_err(|e| error(Kind::Argument, format!("{arg}: {e}")))?
            .as_array()
            .iter()
            .map(|v| f64::from(*v))
            .collect()
    } else {
        let name = dtype.str().map_or_else(|_| "?".into(), |s| s.to_string());
        return Err(error(
            Kind::Dtype,
            format!("{arg}: expected dtype float32 or float64, got {name}"),
        ));
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(error(
            Kind::NonFinite,
            format!(
                "{arg}: {} at flat index {i} (every value must be finite)",
                values[i]
            ),
        ));
    }
    Ok(Floats { values, shape })
}

/// `floats` of exactly one dimension of length `len` (any length when `None`).
pub fn vector(obj: &Bound<'_, PyAny>, arg: &str, len: Option<usize>) -> PyResult<Vec<f64>> {
    let f = floats(obj, arg)?;
    let ok = f.shape.len() == 1 && len.is_none_or(|n| f.shape[0] == n);
    if !ok {
        let want = len.map_or_else(|| "(n,)".to_string(), |n| format!("({n},)"));
        return Err(shape_error(arg, &want, &f.shape));
    }
    Ok(f.values)
}

/// A `ShapeError` naming `arg`, the shape wanted and the shape given.
pub fn shape_error(arg: &str, want: &str, got: &[usize]) -> PyErr {
    error(
        Kind::Shape,
        format!("{arg}: expected shape {want}, got {}", shape_text(got)),
    )
}

/// Motions `[n, L, 3d]` (or one motion `[L, 3d]`, read as `n = 1`) as `f32` rows of `L·3d`,
/// with `L`, `d` and whether a single motion was given.
pub struct Motions {
    /// One flat motion per row.
    pub rows: Vec<Vec<f32>>,
    /// Horizon `L`.
    pub len: usize,
    /// Degrees of freedom `d`.
    pub dof: usize,
    /// The argument was one motion `[L, 3d]`.
    pub single: bool,
}

/// Reads motions `[n, L, 3d]` or `[L, 3d]` (channels last: `q`, `q̇`, `q̈`, `d` each), `L ≥ 2`.
/// `dof`, when given, is the `d` they must have.
pub fn motions(obj: &Bound<'_, PyAny>, arg: &str, dof: Option<usize>) -> PyResult<Motions> {
    let f = floats(obj, arg)?;
    let want = dof.map_or_else(|| "3·d".to_string(), |d| (3 * d).to_string());
    let (n, len, width, single) = match f.shape[..] {
        [n, l, w] => (n, l, w, false),
        [l, w] => (1, l, w, true),
        _ => {
            return Err(shape_error(
                arg,
                &format!("(n, L, {want}) or (L, {want})"),
                &f.shape,
            ))
        }
    };
    let fits = width > 0 && width % 3 == 0 && dof.is_none_or(|d| width == 3 * d);
    if !fits || len < 2 || n == 0 {
        return Err(shape_error(
            arg,
            &format!("(n ≥ 1, L ≥ 2, {want}) or (L ≥ 2, {want}) with channels q, q̇, q̈"),
            &f.shape,
        ));
    }
    if let Some(i) = f.values.iter().position(|v| !(*v as f32).is_finite()) {
        return Err(error(
            Kind::NonFinite,
            format!(
                "{arg}: {} at flat index {i} is outside the float32 range of motions",
                f.values[i]
            ),
        ));
    }
    let w = len * width;
    let rows = f
        .values
        .chunks_exact(w)
        .map(|m| m.iter().map(|v| *v as f32).collect())
        .collect();
    Ok(Motions {
        rows,
        len,
        dof: width / 3,
        single,
    })
}

/// Reads `obj` as an integer named `arg` in `0..=max`: a Python or numpy integer. Other types
/// raise `DtypeError`, values out of range `ArgumentError`, both naming the argument.
pub fn count(obj: &Bound<'_, PyAny>, arg: &str, max: u64) -> PyResult<u64> {
    let value: i128 = obj.extract().map_err(|_| {
        error(
            Kind::Dtype,
            format!(
                "{arg}: expected an integer, got {}",
                obj.get_type()
                    .name()
                    .map_or_else(|_| "?".into(), |n| n.to_string())
            ),
        )
    })?;
    u64::try_from(value)
        .ok()
        .filter(|v| *v <= max)
        .ok_or_else(|| {
            error(
                Kind::Argument,
                format!("{arg}: {value} is outside 0..={max}"),
            )
        })
}
