//! Linear layers `y = W x + b` over weights borrowed from the model file.
//!
//! One matrix-vector product per call: f32 through faer's row-major matvec (which does not
//! allocate), int8 / int4 through hand-written integer loops.

use faer::linalg::matmul::matmul;
use faer::{Accum, ColMut, ColRef, MatRef, Par};

use crate::format::INT4_GROUP;
use crate::quant::QScratch;

/// A weight matrix in one of the file's precisions, rows contiguous.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Weights<'a> {
    /// `rows * cols` values.
    F32(&'a [f32]),
    /// `rows * cols` values and one scale per row.
    Int8 { q: &'a [i8], scales: &'a [f32] },
    /// `rows * groups * 16` bytes and `rows * groups` scales.
    Int4 { q: &'a [u8], scales: &'a [f32] },
}

/// A dense layer; shapes were checked against the [`crate::Arch`] when the model loaded.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Linear<'a> {
    pub rows: usize,
    pub cols: usize,
    pub w: Weights<'a>,
    pub b: &'a [f32],
}

impl<'a> Linear<'a> {
    /// Bytes of weights (and scales) one forward pass reads.
    pub fn weight_bytes(&self) -> usize {
        let b = self.b.len() * 4;
        b + match self.w {
            Weights::F32(w) => w.len() * 4,
            Weights::Int8 { q, scales } => q.len() + scales.len() * 4,
            Weights::Int4 { q, scales } => q.len() + scales.len() * 4,
        }
    }

    /// `y = W x + b` for f32 `x`; quantises `x` into `qs` first when the weights are integer.
    ///
    /// `x.len() == cols`, `y.len() == rows`, `qs` holds at least `cols` values (guaranteed by the callers,
    /// which size every buffer from the same `Arch`).
    /// Returns the multiply-accumulates done (for the fixed-work tests).
    pub fn forward(&self, x: &[f32], y: &mut [f32], qs: &mut QScratch<'_>) -> usize {
        match self.w {
            Weights::F32(w) => self.forward_f32(w, x, y),
            _ => {
                let (q, p, sx) = qs.load(x);
                self.forward_q(q, p, sx, y)
            }
        }
    }

    /// f32 product through faer: row-major `W` times a contiguous column is faer's
    /// `matvec_rowmajor` path (dot products, no allocation, sequential).
    pub fn forward_f32(&self, w: &[f32], x: &[f32], y: &mut [f32]) -> usize {
        if w.len() != self.rows * self.cols
            || x.len() != self.cols
            || y.len() != self.rows
            || self.b.len() != self.rows
        {
            debug_assert!(false, "linear shape mismatch");
            return 0;
        }
        y.copy_from_slice(self.b);
        let lhs = MatRef::from_row_major_slice(w, self.rows, self.cols);
        let rhs = ColRef::from_slice(x);
        let dst = ColMut::from_slice_mut(y);
        matmul(
            dst.as_mat_mut(),
            Accum::Add,
            lhs,
            rhs.as_mat(),
            1.0f32,
            Par::Seq,
        );
        self.rows * self.cols
    }

    /// Integer product on an already quantised input `xq` (scale `sx`); `xp` is its SMLAD
    /// packing (used on ARM when it covers every whole group of four inputs, else empty).
    pub fn forward_q(&self, xq: &[i8], xp: &[u32], sx: f32, y: &mut [f32]) -> usize {
        // Hosts built with `std` pick an AVX2 copy of the same loops at run time (integer
        // sums are exact, so the result is bit-identical).
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { self.forward_q_avx2(xq, xp, sx, y) };
        }
        self.forward_q_impl(xq, xp, sx, y)
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_q_avx2(&self, xq: &[i8], xp: &[u32], sx: f32, y: &mut [f32]) -> usize {
        self.forward_q_impl(xq, xp, sx, y)
    }

    #[inline(always)]
    fn forward_q_impl(&self, xq: &[i8], xp: &[u32], sx: f32, y: &mut [f32]) -> usize {
        if xq.len() != self.cols || y.len() != self.rows {
            debug_assert!(false, "linear shape mismatch");
            return 0;
        }
        let mut done = 0;
        match self.w {
            Weights::F32(_) => {}
            Weights::Int8 { q, scales } => {
                let rows = q.chunks_exact(self.cols.max(1));
                let n4 = self.cols / 4 * 4;
                let packed = xp.len() == n4 / 2 && n4 > 0;
                let (_, xtail) = xq.split_at(n4.min(xq.len()));
                for (((yo, row), &s), &b) in y.iter_mut().zip(rows).zip(scales).zip(self.b) {
                    let dot = if packed {
                        let (wh, wt) = row.split_at(n4.min(row.len()));
                        crate::dsp::dot_packed(wh, xp) + dot_i8(wt, xtail)
                    } else {
                        dot_i8(row, xq)
                    };
                    *yo = dot as f32 * (s * sx) + b;
                    done += self.cols;
                }
            }
            Weights::Int4 { q, scales } => {
                let groups = self.cols.div_ceil(INT4_GROUP);
                let row_bytes = groups * (INT4_GROUP / 2);
                let rows = q.chunks_exact(row_bytes.max(1));
                let srows = scales.chunks_exact(groups.max(1));
                for (((yo, row), srow), &b) in y.iter_mut().zip(rows).zip(srows).zip(self.b) {
                    *yo = dot_i4(row, srow, xq) * sx + b;
                    done += self.cols;
                }
            }
        }
        done
    }
}

/// Integer dot product. Adjacent products are summed in pairs before widening into 16 i32
/// lanes, the shape x86's `pmaddwd` computes, so LLVM vectorises it well on the host.
#[inline(always)]
fn dot_i8(w: &[i8], x: &[i8]) -> i32 {
    let mut acc = [0i32; 16];
    let wc = w.chunks_exact(32);
    let xc = x.chunks_exact(32);
    let (wr, xr) = (wc.remainder(), xc.remainder());
    for (wb, xb) in wc.zip(xc) {
        for ((a, wp), xp) in acc
            .iter_mut()
            .zip(wb.chunks_exact(2))
            .zip(xb.chunks_exact(2))
        {
            if let ([w0, w1], [x0, x1]) = (wp, xp) {
                *a += (*w0 as i16 as i32) * (*x0 as i16 as i32)
                    + (*w1 as i16 as i32) * (*x1 as i16 as i32);
            }
        }
    }
    let mut tail = 0i32;
    for (&wi, &xi) in wr.iter().zip(xr) {
        tail += wi as i32 * xi as i32;
    }
    acc.iter().sum::<i32>() + tail
}

/// Grouped int4 dot product: integer sum per group of 32, then one f32 multiply per group.
#[inline(always)]
fn dot_i4(w: &[u8], scales: &[f32], x: &[i8]) -> f32 {
    let mut total = 0.0f32;
    let half = INT4_GROUP / 2;
    let wg = w.chunks_exact(half);
    let mut xg = x.chunks(INT4_GROUP);
    for (wb, &s) in wg.zip(scales) {
        let Some(xb) = xg.next() else { break };
        let mut acc = 0i32;
        if xb.len() == INT4_GROUP {
            let mut lanes = [0i32; 16];
            for ((l, &byte), xp) in lanes.iter_mut().zip(wb).zip(xb.chunks_exact(2)) {
                let (lo, hi) = nibbles(byte);
                if let [x0, x1] = *xp {
                    *l = (lo as i16 as i32) * (x0 as i16 as i32)
                        + (hi as i16 as i32) * (x1 as i16 as i32);
                }
            }
            acc = lanes.iter().sum();
        } else {
            for (i, &xi) in xb.iter().enumerate() {
                let byte = wb.get(i / 2).copied().unwrap_or(0);
                let (lo, hi) = nibbles(byte);
                acc += if i % 2 == 0 { lo } else { hi } * xi as i32;
            }
        }
        total += acc as f32 * s;
    }
    total
}

/// Sign-extends the two 4-bit values of a byte (low nibble first).
#[inline(always)]
fn nibbles(b: u8) -> (i32, i32) {
    (((b << 4) as i8 >> 4) as i32, ((b as i8) >> 4) as i32)
}
