//! 1-D convolution over channels-last `(B, L, C)` as im2col + one gemm.
//!
//! `y[b, o, co] = bias[co] + Σ_{κ, ci} x[b, o·stride + κ − pad, ci] · W[κ·C_in + ci, co]`
//! (zero padding), i.e. `Y = cols(X) · W + 1 biasᵀ` with the im2col matrix
//! `cols[(b,o), κ·C_in + ci] = x[b, o·stride + κ − pad, ci]` of shape `(B·L_out) × (K·C_in)`.
//! Backward: `∂W += colsᵀ ∂Y`, `∂bias += 1ᵀ ∂Y`, `∂cols = ∂Y Wᵀ`, and col2im scatters (adds)
//! `∂cols` back into `∂X`. Hand-written because dfdx 0.13 has no Conv1D on stable and building
//! one from overlapping slices gets the input gradient wrong (design §5).

use super::matmul::{matmul, View};
use super::Par;
use crate::Real;

/// Geometry of one convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvGeom {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size K.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding on both sides.
    pub pad: usize,
}

impl ConvGeom {
    /// Output length `⌊(L_in + 2·pad − K)/stride⌋ + 1`.
    pub fn out_len(&self, l_in: usize) -> usize {
        (l_in + 2 * self.pad - self.k) / self.stride + 1
    }
    /// Width `K·C_in` of the im2col matrix.
    pub fn kc(&self) -> usize {
        self.k * self.cin
    }
    /// Whether the convolution is a plain per-position matmul (K = 1, stride 1, no pad).
    pub fn pointwise(&self) -> bool {
        self.k == 1 && self.stride == 1 && self.pad == 0
    }
    /// Multiply-adds of a forward pass on `nb` samples of length `l_in`.
    pub fn macs(&self, nb: usize, l_in: usize) -> usize {
        nb * self.out_len(l_in) * self.kc() * self.cout
    }
}

/// Fills `cols` (`(nb·L_out) × (K·C_in)`) from `x` (`nb × L_in × C_in`).
///
/// Channels last makes the `K` input rows of an interior output position one contiguous run of
/// `K·C_in` values, copied at once; only the padded border rows are assembled piecewise.
pub fn im2col<E: Real>(x: &[E], nb: usize, l_in: usize, g: &ConvGeom, cols: &mut [E]) {
    let l_out = g.out_len(l_in);
    let (cin, kc) = (g.cin, g.kc());
    for b in 0..nb {
        let xb = &x[b * l_in * cin..(b + 1) * l_in * cin];
        for o in 0..l_out {
            let row = &mut cols[(b * l_out + o) * kc..(b * l_out + o + 1) * kc];
            let first = (o * g.stride) as isize - g.pad as isize;
            if first >= 0 && first as usize + g.k <= l_in {
                let f = first as usize;
                row.copy_from_slice(&xb[f * cin..(f + g.k) * cin]);
                continue;
            }
            for kk in 0..g.k {
                let li = first + kk as isize;
                let dst = &mut row[kk * cin..(kk + 1) * cin];
                if li >= 0 && (li as usize) < l_in {
                    let li = li as usize;
                    dst.copy_from_slice(&xb[li * cin..(li + 1) * cin]);
                } else {
                    dst.fill(E::ZERO);
                }
            }
        }
    }
}

/// Adds the im2col-shaped gradient `dcols` back into `dx` (the adjoint of [`im2col`]).
pub fn col2im_add<E: Real>(dcols: &[E], nb: usize, l_in: usize, g: &ConvGeom, dx: &mut [E]) {
    let l_out = g.out_len(l_in);
    let (cin, kc) = (g.cin, g.kc());
    for b in 0..nb {
        let dxb = &mut dx[b * l_in * cin..(b + 1) * l_in * cin];
        for o in 0..l_out {
            let row = &dcols[(b * l_out + o) * kc..(b * l_out + o + 1) * kc];
            for kk in 0..g.k {
                let li = (o * g.stride + kk) as isize - g.pad as isize;
                if li >= 0 && (li as usize) < l_in {
                    let li = li as usize;
                    for (d, s) in dxb[li * cin..(li + 1) * cin]
                        .iter_mut()
                        .zip(&row[kk * cin..(kk + 1) * cin])
                    {
                        *d += *s;
                    }
                }
            }
        }
    }
}

/// Forward: `out (nb × L_out × C_out) = cols(x) · W + bias`; `cols` is scratch of at least
/// `nb·L_out·K·C_in` (unused for pointwise convolutions).
#[allow(clippy::too_many_arguments)]
pub fn forward<E: Real>(
    x: &[E],
    nb: usize,
    l_in: usize,
    g: &ConvGeom,
    w: &[E],
    bias: &[E],
    out: &mut [E],
    cols: &mut [E],
    par: Par,
) {
    let l_out = g.out_len(l_in);
    let rows = nb * l_out;
    for r in 0..rows {
        out[r * g.cout..(r + 1) * g.cout].copy_from_slice(bias);
    }
    let lhs = if g.pointwise() {
        View::rm(&x[..rows * g.cin], g.cin)
    } else {
        im2col(x, nb, l_in, g, &mut cols[..rows * g.kc()]);
        View::rm(&cols[..rows * g.kc()], g.kc())
    };
    matmul(
        rows,
        g.cout,
        g.kc(),
        out,
        g.cout,
        true,
        lhs,
        View::rm(w, g.cout),
        par,
    );
}

/// Backward of [`forward`]: adds into `dx`, `dw`, `db`. `cols` and `dcols` are scratch of
/// `nb·L_out·K·C_in` each (unused for pointwise convolutions).
#[allow(clippy::too_many_arguments)]
pub fn backward<E: Real>(
    x: &[E],
    nb: usize,
    l_in: usize,
    g: &ConvGeom,
    w: &[E],
    dy: &[E],
    dx: Option<&mut [E]>,
    dw: &mut [E],
    db: &mut [E],
    cols: &mut [E],
    dcols: &mut [E],
    par: Par,
) {
    let l_out = g.out_len(l_in);
    let rows = nb * l_out;
    let kc = g.kc();
    for r in 0..rows {
        for (d, s) in db.iter_mut().zip(&dy[r * g.cout..(r + 1) * g.cout]) {
            *d += *s;
        }
    }
    let colsv = if g.pointwise() {
        View::rm_t(&x[..rows * g.cin], g.cin)
    } else {
        im2col(x, nb, l_in, g, &mut cols[..rows * kc]);
        View::rm_t(&cols[..rows * kc], kc)
    };
    // ∂W (K·C_in × C_out) += colsᵀ · ∂Y
    matmul(
        kc,
        g.cout,
        rows,
        dw,
        g.cout,
        true,
        colsv,
        View::rm(dy, g.cout),
        par,
    );
    if let Some(dx) = dx {
        // ∂cols = ∂Y · Wᵀ
        let wt = View::rm_t(w, g.cout);
        if g.pointwise() {
            matmul(
                rows,
                kc,
                g.cout,
                dx,
                kc,
                true,
                View::rm(dy, g.cout),
                wt,
                par,
            );
        } else {
            let dc = &mut dcols[..rows * kc];
            matmul(
                rows,
                kc,
                g.cout,
                dc,
                kc,
                false,
                View::rm(dy, g.cout),
                wt,
                par,
            );
            col2im_add(dc, nb, l_in, g, dx);
        }
    }
}

/// Forward on one sample without materialising im2col: in channels-last layout the im2col
/// matrix of a zero-padded input `x̃` (`(L_in + 2·pad) × C_in`) is the overlapping-row view
/// `cols[o, j] = x̃[o·stride·C_in + j]` (row stride `stride·C_in`, `K·C_in` contiguous columns),
/// so one gemm reads it in place. `padded` is scratch of `(L_in + 2·pad)·C_in` values.
#[allow(clippy::too_many_arguments)]
pub fn forward_view<E: Real>(
    x: &[E],
    l_in: usize,
    g: &ConvGeom,
    w: &[E],
    bias: &[E],
    out: &mut [E],
    padded: &mut [E],
    par: Par,
) {
    let l_out = g.out_len(l_in);
    for r in 0..l_out {
        out[r * g.cout..(r + 1) * g.cout].copy_from_slice(bias);
    }
    let cin = g.cin;
    let data: &[E] = if g.pad == 0 {
        &x[..l_in * cin]
    } else {
        let lp = l_in + 2 * g.pad;
        let xp = &mut padded[..lp * cin];
        xp[..g.pad * cin].fill(E::ZERO);
        xp[g.pad * cin..(g.pad + l_in) * cin].copy_from_slice(&x[..l_in * cin]);
        xp[(g.pad + l_in) * cin..].fill(E::ZERO);
        xp
    };
    let lhs = View {
        data,
        rs: g.stride * cin,
        cs: 1,
    };
    matmul(
        l_out,
        g.cout,
        g.kc(),
        out,
        g.cout,
        true,
        lhs,
        View::rm(w, g.cout),
        par,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_forward_equals_im2col_forward() {
        for (cin, cout, k, stride, l) in [(3, 4, 5, 1, 9), (2, 3, 3, 2, 8), (4, 2, 1, 1, 5)] {
            let g = ConvGeom {
                cin,
                cout,
                k,
                stride,
                pad: (k - 1) / 2,
            };
            let x: Vec<f64> = (0..l * cin).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
            let w: Vec<f64> = (0..k * cin * cout)
                .map(|i| ((i * 13) % 7) as f64 - 3.0)
                .collect();
            let b: Vec<f64> = (0..cout).map(|i| i as f64).collect();
            let lo = g.out_len(l);
            let (mut o1, mut o2) = (vec![0.0; lo * cout], vec![0.0; lo * cout]);
            let mut cols = vec![0.0; lo * g.kc()];
            forward(&x, 1, l, &g, &w, &b, &mut o1, &mut cols, Par::Seq);
            let mut pad = vec![0.0; (l + 2 * g.pad) * cin];
            forward_view(&x, l, &g, &w, &b, &mut o2, &mut pad, Par::Seq);
            assert_eq!(o1, o2);
            // hand check of one interior output: y[1, 0] = b0 + Σ_κ,ci x[1·s + κ − pad, ci] W[κ·cin + ci, 0]
            let mut y = b[0];
            for kk in 0..k {
                let li = (stride + kk) as isize - g.pad as isize;
                if li >= 0 && (li as usize) < l {
                    for ci in 0..cin {
                        y += x[li as usize * cin + ci] * w[(kk * cin + ci) * cout];
                    }
                }
            }
            assert_eq!(o1[cout], y);
        }
    }
}
