//! Linear layers `y = W x + b` over weights borrowed from the model file.
//!
//! One matrix-vector product per call: f32 in the summation order of `lanes` (SIMD where
//! the CPU has it), int8 / int4 through hand-written integer loops.

use crate::dsp::{dot2_packed, I4_BLOCK};
use crate::kernels::Choice;
#[cfg(any(
    all(feature = "std", target_arch = "x86_64"),
    target_arch = "aarch64",
    test
))]
use crate::kernels::Kernels;
use crate::scales::Scales;
use crate::scratch::{Packing, QScratch};

/// A weight matrix in one of the file's precisions, rows contiguous.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Weights<'a> {
    /// `rows * cols` values.
    F32(&'a [f32]),
    /// `rows * cols` values and one scale per row.
    Int8 { q: &'a [i8], scales: &'a [f32] },
    /// `rows * groups * group / 2` bytes and `rows * groups` scales, `group` a multiple of 32.
    Int4 {
        q: &'a [u8],
        scales: Scales<'a>,
        group: usize,
    },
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
            Weights::Int4 { q, scales, .. } => q.len() + scales.bytes(),
        }
    }

    /// This layer's copy for the tiled AVX2 int4 kernel (`None` unless the weights are
    /// int4 in a layout that kernel takes).
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    pub fn tiled(&self) -> Option<crate::tiled_i4::TiledI4> {
        match self.w {
            Weights::Int4 { q, scales, group } => {
                crate::tiled_i4::TiledI4::new(q, scales, group, self.rows, self.cols)
            }
            _ => None,
        }
    }

    /// How the quantised input must be packed for this layer's integer kernel.
    pub fn packing(&self) -> Packing {
        match self.w {
            Weights::F32(_) => Packing::None,
            Weights::Int8 { .. } => Packing::Pairs,
            Weights::Int4 { .. } => Packing::Quads,
        }
    }

    /// `y = W x + b` for f32 `x`; quantises `x` into `qs` first when the weights are integer.
    ///
    /// `x.len() == cols`, `y.len() == rows`, `qs` holds at least `cols` values (guaranteed by the callers,
    /// which size every buffer from the same `Arch`).
    /// Returns the multiply-accumulates done (for the fixed-work tests).
    pub fn forward(&self, x: &[f32], y: &mut [f32], qs: &mut QScratch<'_>) -> usize {
        match self.w {
            Weights::F32(w) => self.forward_f32(w, x, y, qs.k),
            _ => {
                #[cfg(all(feature = "std", target_arch = "x86_64"))]
                if let Some(done) = self.forward_tiled(x, y, qs) {
                    return done;
                }
                let k = qs.k;
                let (q, p, sx) = qs.load(x, self.packing());
                self.forward_q(q, p, sx, y, k)
            }
        }
    }

    /// f32 product: the SIMD kernels of `k` (AVX2 + FMA, NEON), else `lanes::matvec_f32`
    /// (the Cortex-M FPU assembly, or the plain loop); all in one order, so bit-identical.
    pub fn forward_f32(&self, w: &[f32], x: &[f32], y: &mut [f32], k: Choice) -> usize {
        if w.len() != self.rows * self.cols
            || x.len() != self.cols
            || y.len() != self.rows
            || self.b.len() != self.rows
        {
            debug_assert!(false, "linear shape mismatch");
            return 0;
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let Kernels::Avx2 | Kernels::Avx512Vnni = k.get() {
            // SAFETY: these kernels are only chosen when the CPU has AVX2 and FMA
            // (`Choice` holds supported kernels only).
            if unsafe { crate::avx2::matvec_f32(w, x, self.b, y) } {
                return self.rows * self.cols;
            }
        }
        #[cfg(target_arch = "aarch64")]
        if let Kernels::Neon | Kernels::NeonDot = k.get() {
            if crate::neon::matvec_f32(w, x, self.b, y) {
                return self.rows * self.cols;
            }
        }
        let _ = k;
        if !crate::lanes::matvec_f32(w, x, self.b, y) {
            return 0;
        }
        self.rows * self.cols
    }

    /// Integer product on an already quantised input `xq` (scale `sx`); `xp` is its SMLAD
    /// packing in this layer's [`Linear::packing`] (int8: used when it covers every whole
    /// group of four inputs; int4: every group of eight, the last zero-padded; else empty).
    /// `k` picks the SIMD kernels (integer sums are exact, so every choice gives the same
    /// result).
    pub fn forward_q(&self, xq: &[i8], xp: &[u32], sx: f32, y: &mut [f32], k: Choice) -> usize {
        if xq.len() == self.cols && y.len() == self.rows && self.simd_q(xq, y, k) {
            self.finish_q(sx, y);
            return self.rows * self.cols;
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let Kernels::Avx2 | Kernels::Avx512Vnni = k.get() {
            // SAFETY: these kernels are only chosen when the CPU has AVX2.
            return unsafe { self.forward_q_avx2(xq, xp, sx, y) };
        }
        self.forward_q_impl(xq, xp, sx, y)
    }

    /// The integer dots (int8: `w_r . x`; int4: the scaled group sums) from the SIMD
    /// kernels of `k` into `y`; `false` (and `y` untouched) where `k` has none for this
    /// layer.
    #[allow(unused_variables)]
    fn simd_q(&self, xq: &[i8], y: &mut [f32], k: Choice) -> bool {
        let k = k.get();
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        match (k, self.w) {
            // SAFETY: `Avx512Vnni` is only chosen when the CPU has AVX-512 F/BW/VNNI.
            (Kernels::Avx512Vnni, Weights::Int8 { q, .. }) => unsafe {
                crate::vnni::matvec_i8(q, xq, y)
            },
            // SAFETY: `Avx2` is only chosen when the CPU has AVX2 and FMA.
            (Kernels::Avx2, Weights::Int8 { q, .. }) => unsafe { crate::avx2::matvec_i8(q, xq, y) },
            // SAFETY: `Avx512Vnni` is only chosen when the CPU has AVX-512 F/BW/VNNI.
            (Kernels::Avx512Vnni, Weights::Int4 { q, scales, group }) => unsafe {
                crate::vnni::matvec_i4(q, scales, group, xq, y)
            },
            // SAFETY: `Avx2` is only chosen when the CPU has AVX2 and FMA.
            (Kernels::Avx2, Weights::Int4 { q, scales, group }) => unsafe {
                crate::avx2::matvec_i4(q, scales, group, xq, y)
            },
            _ => false,
        }
        #[cfg(target_arch = "aarch64")]
        match (k, self.w) {
            (Kernels::Neon, Weights::Int8 { q, .. }) => crate::neon::matvec_i8(q, xq, y),
            // SAFETY: `NeonDot` is only chosen when the CPU has SDOT.
            (Kernels::NeonDot, Weights::Int8 { q, .. }) => unsafe {
                crate::neon::matvec_i8_dot(q, xq, y)
            },
            // SAFETY: as above for `NeonDot`; plain NEON is always present.
            (Kernels::Neon | Kernels::NeonDot, Weights::Int4 { q, scales, group }) => unsafe {
                crate::neon::matvec_i4(q, scales, group, xq, y, k == Kernels::NeonDot)
            },
            _ => false,
        }
        #[cfg(not(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64")))]
        false
    }

    /// Scales the integer results of [`Linear::simd_q`] and adds the bias, with the same f32
    /// operations as the portable loops.
    fn finish_q(&self, sx: f32, y: &mut [f32]) {
        match self.w {
            Weights::Int8 { scales, .. } => {
                for ((yo, &s), &b) in y.iter_mut().zip(scales).zip(self.b) {
                    *yo = *yo * (s * sx) + b;
                }
            }
            Weights::Int4 { .. } => {
                for (yo, &b) in y.iter_mut().zip(self.b) {
                    *yo = *yo * sx + b;
                }
            }
            Weights::F32(_) => {}
        }
    }

    /// int4 through the layer's tiled copy (`tiled_i4`), then the same `y * sx + b` as
    /// [`Linear::forward_q`]; `None` (nothing quantised, unless the copy then refuses)
    /// where the layer has no copy or the shapes do not match.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    fn forward_tiled(&self, x: &[f32], y: &mut [f32], qs: &mut QScratch<'_>) -> Option<usize> {
        let Weights::Int4 { q, .. } = self.w else {
            return None;
        };
        if qs.k.get() != Kernels::Avx2
            || x.len() != self.cols
            || y.len() != self.rows
            || qs.tiles.find(q).is_none()
        {
            return None;
        }
        let (xq, sx, tiles) = qs.load_tiled(x);
        // SAFETY: `Kernels::Avx2` is only chosen when the CPU has AVX2 (`Choice` holds
        // supported kernels only).
        if !unsafe { tiles.find(q)?.matvec(xq, y) } {
            return None;
        }
        self.finish_q(sx, y);
        Some(self.rows * self.cols)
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
                let cols = self.cols;
                let n4 = cols / 4 * 4;
                let packed = xp.len() == n4 / 2 && n4 > 0;
                if packed && crate::dsp::matvec_packed(q, cols, xp, y) {
                    // `y` holds the integer dots; the same f32 operations as below.
                    for ((yo, &s), &b) in y.iter_mut().zip(scales).zip(self.b) {
                        *yo = *yo * (s * sx) + b;
                    }
                    return self.rows * cols;
                }
                if !packed {
                    // No packing (conv0's 5-input windows, hosts): one row at a time.
                    let rows = y
                        .iter_mut()
                        .zip(q.chunks_exact(cols.max(1)))
                        .zip(scales.iter().zip(self.b));
                    for ((yo, row), (&s, &b)) in rows {
                        *yo = dot_i8(row, xq) as f32 * (s * sx) + b;
                        done += cols;
                    }
                    return done;
                }
                let xtail = xq.get(n4..).unwrap_or(&[]);
                let pairs = y
                    .chunks_mut(2)
                    .zip(q.chunks(2 * cols.max(1)))
                    .zip(scales.chunks(2))
                    .zip(self.b.chunks(2));
                for (((yc, wc), sc), bc) in pairs {
                    let (r0, r1) = wc.split_at(cols.min(wc.len()));
                    match (&mut *yc, sc, bc) {
                        ([y0, y1], [s0, s1], [b0, b1]) if packed && r1.len() == cols => {
                            let (h0, t0) = r0.split_at(n4);
                            let (h1, t1) = r1.split_at(n4);
                            let (mut d0, mut d1) = dot2_packed(h0, h1, xp);
                            if !xtail.is_empty() {
                                d0 = d0.wrapping_add(dot_i8(t0, xtail));
                                d1 = d1.wrapping_add(dot_i8(t1, xtail));
                            }
                            *y0 = d0 as f32 * (s0 * sx) + b0;
                            *y1 = d1 as f32 * (s1 * sx) + b1;
                            done += 2 * cols;
                        }
                        _ => {
                            for ((yo, row), (&s, &b)) in yc
                                .iter_mut()
                                .zip(wc.chunks_exact(cols.max(1)))
                                .zip(sc.iter().zip(bc))
                            {
                                let dot = if packed {
                                    let (wh, wt) = row.split_at(n4.min(row.len()));
                                    crate::dsp::dot_packed(wh, xp).wrapping_add(dot_i8(wt, xtail))
                                } else {
                                    dot_i8(row, xq)
                                };
                                *yo = dot as f32 * (s * sx) + b;
                                done += cols;
                            }
                        }
                    }
                }
            }
            Weights::Int4 { q, scales, group } => {
                let cols = self.cols;
                let group = group.max(I4_BLOCK);
                let groups = cols.div_ceil(group);
                let row_bytes = groups * group / 2;
                let packed = xp.len() == cols.div_ceil(8) * 4 && !xp.is_empty();
                if packed {
                    let done = match scales {
                        Scales::F32(s) => crate::dsp::matvec_i4(q, s, |v| v, group, cols, xp, y),
                        Scales::F16(s) => {
                            crate::dsp::matvec_i4(q, s, crate::half::f16_to_f32, group, cols, xp, y)
                        }
                    };
                    if done {
                        for (yo, &b) in y.iter_mut().zip(self.b) {
                            *yo = *yo * sx + b;
                        }
                        return self.rows * cols;
                    }
                }
                let rows = y
                    .iter_mut()
                    .zip(q.chunks_exact(row_bytes.max(1)))
                    .zip(self.b)
                    .enumerate();
                for (i, ((yo, row), &b)) in rows {
                    let s = scales.range(i * groups, groups);
                    *yo = dot_i4(row, s, xq, group) * sx + b;
                    done += cols;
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
    if w.len() < 32 {
        // Short rows and tails (conv0's 5 inputs, the GRU input's last 2): a plain loop;
        // the 16 lanes below would cost more than the products.
        return w.iter().zip(x).map(|(&a, &b)| a as i32 * b as i32).sum();
    }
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

/// Grouped int4 dot product: integer sum per group, then one f32 multiply per group.
#[inline(always)]
fn dot_i4(w: &[u8], scales: Scales<'_>, x: &[i8], group: usize) -> f32 {
    let mut total = 0.0f32;
    let mut xg = x.chunks(group.max(1));
    for (g, wg) in w.chunks_exact((group / 2).max(1)).enumerate() {
        let Some(xgv) = xg.next() else { break };
        let mut acc = 0i32;
        for (wb, xb) in wg.chunks_exact(I4_BLOCK / 2).zip(xgv.chunks(I4_BLOCK)) {
            acc = acc.wrapping_add(block_i4(wb, xb));
        }
        total += acc as f32 * scales.get(g);
    }
    total
}

/// One block of up to 32 int4 weights (16 bytes) times int8 inputs.
#[inline(always)]
fn block_i4(wb: &[u8], xb: &[i8]) -> i32 {
    if xb.len() == I4_BLOCK {
        let mut lanes = [0i32; 16];
        for ((l, &byte), xp) in lanes.iter_mut().zip(wb).zip(xb.chunks_exact(2)) {
            let (lo, hi) = nibbles(byte);
            if let [x0, x1] = *xp {
                *l = (lo as i16 as i32) * (x0 as i16 as i32)
                    + (hi as i16 as i32) * (x1 as i16 as i32);
            }
        }
        lanes.iter().sum()
    } else {
        let mut acc = 0i32;
        for (i, &xi) in xb.iter().enumerate() {
            let byte = wb.get(i / 2).copied().unwrap_or(0);
            let (lo, hi) = nibbles(byte);
            acc += if i % 2 == 0 { lo } else { hi } * xi as i32;
        }
        acc
    }
}

/// Sign-extends the two 4-bit values of a byte (low nibble first).
#[inline(always)]
fn nibbles(b: u8) -> (i32, i32) {
    (((b << 4) as i8 >> 4) as i32, ((b as i8) >> 4) as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: u32) -> impl FnMut() -> u32 {
        let mut next = crate::lcg::lcg(seed);
        move || next() >> 8
    }

    /// The packed two-row int8 and int4 paths (the ones ARM runs) give exactly the portable
    /// per-row paths' outputs, for odd row counts and ragged columns too.
    #[test]
    fn packed_layers_equal_portable() {
        let mut r = rng(9);
        for (rows, cols) in [
            (1usize, 8usize),
            (3, 12),
            (4, 32),
            (5, 40),
            (6, 96),
            (7, 100),
            (2, 7),
            (768, 34),
            (32, 5),
            (4, 288),
            (2, 512),
        ] {
            let x: Vec<f32> = (0..cols).map(|_| r() as f32 / 8_388_608.0 - 1.0).collect();
            let b: Vec<f32> = (0..rows).map(|_| r() as f32 / 8_388_608.0 - 1.0).collect();
            let q8: Vec<i8> = (0..rows * cols)
                .map(|_| (r() % 255) as i32 as u8 as i8)
                .collect();
            let s8: Vec<f32> = (0..rows)
                .map(|_| 0.001 + (r() % 100) as f32 * 1e-4)
                .collect();
            let mut layers = vec![Weights::Int8 {
                q: &q8,
                scales: &s8,
            }];
            let mut store = Vec::new();
            for group in [32usize, 64] {
                let groups = cols.div_ceil(group);
                let q4: Vec<u8> = (0..rows * groups * group / 2).map(|_| r() as u8).collect();
                let s4: Vec<f32> = (0..rows * groups)
                    .map(|_| 0.01 + (r() % 100) as f32 * 1e-3)
                    .collect();
                let h4: Vec<u16> = s4.iter().map(|&v| crate::half::f32_to_f16(v)).collect();
                store.push((q4, s4, h4, group));
            }
            for (q4, s4, h4, group) in &store {
                layers.push(Weights::Int4 {
                    q: q4,
                    scales: Scales::F32(s4),
                    group: *group,
                });
                layers.push(Weights::Int4 {
                    q: q4,
                    scales: Scales::F16(h4),
                    group: *group,
                });
            }
            for w in layers {
                let lin = Linear {
                    rows,
                    cols,
                    w,
                    b: &b,
                };
                let (mut q1, mut p1) = (vec![0i8; cols], vec![0u32; cols.div_ceil(8) * 4]);
                let (mut q2, mut p2) = (vec![0i8; cols], Vec::<u32>::new());
                let (mut y1, mut y2) = (vec![0.0; rows], vec![0.0; rows]);
                let m1 = lin.forward(
                    &x,
                    &mut y1,
                    &mut QScratch::new(Choice::new(Kernels::Portable), &mut q1, &mut p1),
                );
                let m2 = lin.forward(
                    &x,
                    &mut y2,
                    &mut QScratch::new(Choice::new(Kernels::detect()), &mut q2, &mut p2),
                );
                assert_eq!(y1, y2, "{rows} x {cols} {w:?}");
                assert_eq!((m1, m2), (rows * cols, rows * cols));
                // The int4 layers' tiled copy (what a policy on `Kernels::Avx2` runs).
                #[cfg(all(feature = "std", target_arch = "x86_64"))]
                if Kernels::Avx2.supported() {
                    let mut qs = QScratch::new(Choice::new(Kernels::Avx2), &mut q2, &mut p2);
                    qs.tiles = crate::tiled_i4::Tiles::new(lin.tiled().into_iter());
                    let tiled = matches!(w, Weights::Int4 { q, .. } if qs.tiles.find(q).is_some());
                    assert_eq!(tiled, matches!(w, Weights::Int4 { .. }));
                    let mut y5 = vec![0.0; rows];
                    assert_eq!(lin.forward(&x, &mut y5, &mut qs), rows * cols);
                    assert_eq!(y1, y5, "tiled, {rows} x {cols} {w:?}");
                }
                // And against a plain dequantised dot product (loose: activation rounding).
                let (_, _, sx) = QScratch::new(Choice::new(Kernels::Portable), &mut q1, &mut p1)
                    .load(&x, Packing::None);
                // The dispatched kernels (AVX-512 VNNI / AVX2 on x86 hosts, DSP on ARM) give
                // exactly the portable per-row loops' outputs.
                let mut y3 = vec![0.0; rows];
                lin.forward_q_impl(&q1, &[], sx, &mut y3);
                assert_eq!(y1, y3, "dispatched vs portable, {rows} x {cols} {w:?}");
                for (ro, (yv, bv)) in y1.iter().zip(&b).enumerate() {
                    let mut want = *bv;
                    for (c, xv) in q1.iter().enumerate() {
                        let wv = match w {
                            Weights::Int8 { q, scales } => q[ro * cols + c] as f32 * scales[ro],
                            Weights::Int4 { q, scales, group } => {
                                let groups = cols.div_ceil(group);
                                let byte = q[ro * groups * group / 2 + c / 2];
                                let (lo, hi) = nibbles(byte);
                                let n = if c % 2 == 0 { lo } else { hi };
                                n as f32 * scales.get(ro * groups + c / group)
                            }
                            Weights::F32(_) => unreachable!(),
                        };
                        want += wv * (*xv as f32 * sx);
                    }
                    assert!(
                        (yv - want).abs() <= 1e-4 * (1.0 + want.abs()),
                        "{yv} vs {want}"
                    );
                }
            }
        }
    }
}
