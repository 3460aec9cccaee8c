//! int4 matrices copied, once per [`crate::Policy`], into the layout the AVX2 kernel reads
//! fastest: tiles of eight rows with the rows in the vector lanes.
//!
//! The file's layout (rows one after another, two nibbles per byte) makes an AVX2 kernel
//! reduce every row's lanes once per group (`avx2::matvec_i4`). Here each 32-byte chunk
//! holds eight columns of eight rows: lane `r` (4 bytes) has row `r`'s columns `c .. c + 4`
//! in its low nibbles and `c + 4 .. c + 8` in its high ones, each stored as `q + 8` (in
//! `[0, 15]`). The inputs are broadcast four at a time, so one `VPMADDUBSW` per nibble
//! plane leaves each row's products in that row's lane and a group's sum needs no
//! reduction across lanes: per 64 MACs one load, `VPAND`, `VPSRLW` + `VPAND`, two
//! `VPMADDUBSW` and two `VPADDW`; per group of 32 columns one `VPMADDWD`, the excess
//! `8 sum(x)` off, and the reference's `y += sum as f32 * scale` per lane (the scales are
//! kept as f32, rows in lanes; f16 scales converted exactly, as `half::f16_to_f32`).
//! Integer sums are exact and the f32 steps are the reference's, so the results are the
//! portable kernel's bits.
//!
//! The copy holds the weights once more (the same size as in the file, plus f32 scales),
//! on the heap: it exists only on x86-64 hosts with `std`, is made when the policy is
//! created, and steps allocate nothing.

use core::arch::x86_64::{
    __m256, _mm256_add_epi16, _mm256_add_epi32, _mm256_add_ps, _mm256_and_si256,
    _mm256_cvtepi32_ps, _mm256_load_ps, _mm256_load_si256, _mm256_loadu_si256, _mm256_madd_epi16,
    _mm256_maddubs_epi16, _mm256_mul_ps, _mm256_set1_epi16, _mm256_set1_epi32, _mm256_set1_epi8,
    _mm256_setzero_ps, _mm256_setzero_si256, _mm256_srli_epi16, _mm256_storeu_ps, _mm256_sub_epi32,
};
use std::vec::Vec;

use crate::avx2::Align32;
use crate::scales::{i4_layout, Scales};

/// Rows per tile (the f32 lanes of one vector).
const TILE: usize = 8;
/// Groups per row the kernel takes (their `8 sum(x)` live on the stack).
const MAX_GROUPS: usize = 1024;
/// Columns of an input the kernel zero-pads to whole groups on the stack.
const MAX_PAD: usize = 4096;
/// The same two limits for narrow inputs (conv windows, small layers).
const SMALL_GROUPS: usize = 16;
const SMALL_PAD: usize = 512;

/// Eight columns of a tile's eight rows (see the module docs).
#[repr(C, align(32))]
#[derive(Clone, Copy)]
struct Chunk([u8; 32]);

/// Eight f32, one per row of a tile.
#[repr(C, align(32))]
#[derive(Clone, Copy)]
struct Lanes([f32; TILE]);

/// One int4 matrix in tiles of eight rows (the last tile zero-padded).
pub(crate) struct TiledI4 {
    /// Address of the file's weights this copy was made from (how layers find it).
    key: usize,
    rows: usize,
    cols: usize,
    group: usize,
    groups: usize,
    /// Tile `t`, group `g`, chunk `k` at `(t * groups + g) * group / 8 + k`.
    w: Vec<Chunk>,
    /// Tile `t`, group `g` at `t * groups + g`.
    s: Vec<Lanes>,
}

impl TiledI4 {
    /// The tiled copy of `rows` rows of `cols` int4 weights `q` (the file's layout, groups
    /// of `group` columns with `scales`); `None` where the layout does not hold (the
    /// layer then runs the row-major kernel).
    pub(crate) fn new(
        q: &[u8],
        scales: Scales<'_>,
        group: usize,
        rows: usize,
        cols: usize,
    ) -> Option<TiledI4> {
        let l = i4_layout(q.len(), scales.len(), group, rows, cols)?;
        if rows == 0 || l.groups > MAX_GROUPS {
            return None;
        }
        let groups = l.groups;
        let tiles = rows.div_ceil(TILE);
        let per = group / 8;
        // The stored nibble `q + 8`: a two's complement nibble `u` gives `u ^ 8`; padding
        // (rows past the last, columns past the end) is a zero weight, 8.
        let nib = |r: usize, c: usize| -> u8 {
            if r >= rows || c >= cols {
                return 8;
            }
            let b = q.get(r * l.row_bytes + c / 2).copied().unwrap_or(0);
            let u = if c.is_multiple_of(2) {
                b & 0x0F
            } else {
                b >> 4
            };
            u ^ 8
        };
        let mut w = Vec::with_capacity(tiles * groups * per);
        let mut s = Vec::with_capacity(tiles * groups);
        for t in 0..tiles {
            for g in 0..groups {
                for k in 0..per {
                    let mut ch = [0u8; 32];
                    for (i, b) in ch.iter_mut().enumerate() {
                        let (r, j) = (t * TILE + i / 4, i % 4);
                        let c = g * group + 8 * k + j;
                        *b = nib(r, c) | nib(r, c + 4) << 4;
                    }
                    w.push(Chunk(ch));
                }
                let sc = |i: usize| {
                    let r = t * TILE + i;
                    if r < rows {
                        scales.get(r * groups + g)
                    } else {
                        0.0
                    }
                };
                s.push(Lanes(core::array::from_fn(sc)));
            }
        }
        Some(TiledI4 {
            key: q.as_ptr() as usize,
            rows,
            cols,
            group,
            groups,
            w,
            s,
        })
    }

    /// `y[r] = sum_g scale(r, g) * (w_r . x over group g)`, what `avx2::matvec_i4` gives
    /// for the file's layout (the same bits). `false` (nothing written) unless
    /// `x.len() == cols` and `y.len() == rows`, or where the input would need more than
    /// `MAX_PAD` columns of zero padding.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn matvec(&self, x: &[i8], y: &mut [f32]) -> bool {
        // Stack buffers sized for the input: zeroing the large ones costs more than a
        // conv window's products.
        // SAFETY: AVX2 (the caller vouches).
        unsafe {
            if self.groups <= SMALL_GROUPS && self.groups * self.group <= SMALL_PAD {
                self.matvec_in::<SMALL_GROUPS, SMALL_PAD>(x, y)
            } else {
                self.matvec_in::<MAX_GROUPS, MAX_PAD>(x, y)
            }
        }
    }

    /// [`TiledI4::matvec`] with room for `G` groups and `P` padded columns.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    unsafe fn matvec_in<const G: usize, const P: usize>(&self, x: &[i8], y: &mut [f32]) -> bool {
        if x.len() != self.cols || y.len() != self.rows {
            return false;
        }
        let span = self.groups * self.group;
        let mut pad = Align32([0i8; P]);
        let xs: &[i8] = if span == x.len() {
            x
        } else {
            let Some(p) = pad.0.get_mut(..span) else {
                return false;
            };
            if let Some(head) = p.get_mut(..x.len()) {
                head.copy_from_slice(x);
            }
            p
        };
        let mut excess = [0i32; G];
        let Some(excess) = excess.get_mut(..self.groups) else {
            return false;
        };
        group_excess(xs, self.group, excess);
        let tiles = self.rows.div_ceil(TILE);
        if self.w.len() != tiles * self.groups * self.group / 8
            || self.s.len() != tiles * self.groups
        {
            return false;
        }
        // Two tiles at a time share every input broadcast; an odd last one alone.
        let mut t = 0;
        let mut out = y.chunks_mut(TILE);
        while t < tiles {
            let two = t + 1 < tiles;
            // SAFETY: AVX2; tiles t (and t + 1) exist, `xs` holds `span` columns.
            let tot = unsafe {
                if two {
                    self.dots::<2>(t, xs, excess)
                } else {
                    let [a] = self.dots::<1>(t, xs, excess);
                    [a, a]
                }
            };
            for v in tot.iter().take(if two { 2 } else { 1 }) {
                let mut lanes = [0.0f32; TILE];
                // SAFETY: `lanes` holds eight f32.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), *v) };
                if let Some(yt) = out.next() {
                    for (yo, l) in yt.iter_mut().zip(lanes) {
                        *yo = l;
                    }
                }
            }
            t += if two { 2 } else { 1 };
        }
        true
    }

    /// The eight row totals of tiles `t0 .. t0 + T`, the reference's f32 steps per group.
    ///
    /// # Safety
    /// AVX2; tiles `t0 .. t0 + T` exist (`w` and `s` hold them: checked by the caller),
    /// `xs` holds `groups * group` columns and `excess` one value per group.
    #[inline(always)]
    unsafe fn dots<const T: usize>(&self, t0: usize, xs: &[i8], excess: &[i32]) -> [__m256; T] {
        let per = self.group / 8;
        let m = _mm256_set1_epi8(0x0F);
        let ones = _mm256_set1_epi16(1);
        let xp = xs.as_ptr();
        let tile_chunks = self.groups * per;
        let wp: [*const Chunk; T] =
            core::array::from_fn(|u| self.w.as_ptr().wrapping_add((t0 + u) * tile_chunks));
        let sp: [*const Lanes; T] =
            core::array::from_fn(|u| self.s.as_ptr().wrapping_add((t0 + u) * self.groups));
        let mut tot = [_mm256_setzero_ps(); T];
        for (g, &ex) in excess.iter().enumerate().take(self.groups) {
            let mut acc = [_mm256_setzero_si256(); T];
            for b in 0..per / 4 {
                let mut a16 = [_mm256_setzero_si256(); T];
                for k in 0..4 {
                    let c = g * self.group + 32 * b + 8 * k;
                    // SAFETY: `c + 8 <= groups * group` columns of `xs` exist.
                    let (xa, xb) = unsafe {
                        (
                            _mm256_set1_epi32(xp.add(c).cast::<i32>().read_unaligned()),
                            _mm256_set1_epi32(xp.add(c + 4).cast::<i32>().read_unaligned()),
                        )
                    };
                    for u in 0..T {
                        // SAFETY: chunk `g per + 4 b + k < tile_chunks` of tile `t0 + u`
                        // exists; chunks are 32-byte aligned.
                        let w = unsafe { _mm256_load_si256(wp[u].add(g * per + 4 * b + k).cast()) };
                        let lo = _mm256_and_si256(w, m);
                        let hi = _mm256_and_si256(_mm256_srli_epi16::<4>(w), m);
                        // Pairs of at most 2 * 15 * 128; sixteen products per lane over
                        // 32 columns, at most 30,720: no 16-bit overflow.
                        a16[u] = _mm256_add_epi16(
                            a16[u],
                            _mm256_add_epi16(
                                _mm256_maddubs_epi16(lo, xa),
                                _mm256_maddubs_epi16(hi, xb),
                            ),
                        );
                    }
                }
                for u in 0..T {
                    acc[u] = _mm256_add_epi32(acc[u], _mm256_madd_epi16(a16[u], ones));
                }
            }
            let e = _mm256_set1_epi32(ex);
            for u in 0..T {
                let v = _mm256_sub_epi32(acc[u], e);
                // SAFETY: group `g` of tile `t0 + u` exists; 32-byte aligned, eight f32.
                let s = unsafe { _mm256_load_ps(sp[u].add(g).cast()) };
                tot[u] = _mm256_add_ps(tot[u], _mm256_mul_ps(_mm256_cvtepi32_ps(v), s));
            }
        }
        tot
    }

    /// A convolution over the quantised padded input `x`: for every position `j <
    /// len_out`, `out[j rows .. (j + 1) rows]` = [`TiledI4::matvec`] of the window
    /// `x[j step .. j step + cols]`. `false` (possibly with some positions written) where a
    /// window or `out` is too short or a call refuses.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn conv(
        &self,
        x: &[i8],
        step: usize,
        len_out: usize,
        out: &mut [f32],
    ) -> bool {
        let Some(out) = len_out
            .checked_mul(self.rows)
            .and_then(|n| out.get_mut(..n))
        else {
            return false;
        };
        for (j, y) in out.chunks_exact_mut(self.rows).enumerate() {
            let Some(xw) = x.get(j * step..j * step + self.cols) else {
                return false;
            };
            // SAFETY: AVX2 (the caller vouches).
            if !unsafe { self.matvec(xw, y) } {
                return false;
            }
        }
        true
    }
}

/// `8 sum(x)` per group of `group` columns (`x` a whole number of groups of a multiple of
/// 32 columns).
#[inline]
#[target_feature(enable = "avx2")]
fn group_excess(x: &[i8], group: usize, out: &mut [i32]) {
    let ones8 = _mm256_set1_epi8(1);
    let ones16 = _mm256_set1_epi16(1);
    for (e, xg) in out.iter_mut().zip(x.chunks_exact(group.max(32))) {
        let mut acc = _mm256_setzero_si256();
        for c in xg.chunks_exact(32) {
            // SAFETY: `c` holds 32 bytes.
            let v = unsafe { _mm256_loadu_si256(c.as_ptr().cast()) };
            // Pairs of at most 2 * 128 in 16 bits, then i32 lanes.
            acc = _mm256_add_epi32(
                acc,
                _mm256_madd_epi16(_mm256_maddubs_epi16(ones8, v), ones16),
            );
        }
        *e = 8 * crate::avx2::hsum(acc);
    }
}

/// The tiled copies of a model's int4 layers (empty unless the policy runs
/// `Kernels::Avx2`), found by the address of the file's weights.
#[derive(Default)]
pub(crate) struct Tiles {
    list: Vec<TiledI4>,
}

impl Tiles {
    /// The given copies (`Linear::tiled` of a model's layers).
    pub(crate) fn new(copies: impl Iterator<Item = TiledI4>) -> Tiles {
        Tiles {
            list: copies.collect(),
        }
    }

    /// The copy of the layer whose file weights are `q`, if there is one.
    #[inline]
    pub(crate) fn find(&self, q: &[u8]) -> Option<&TiledI4> {
        let key = q.as_ptr() as usize;
        self.list.iter().find(|t| t.key == key)
    }

    /// Bytes the copies take.
    pub(crate) fn bytes(&self) -> usize {
        self.list
            .iter()
            .map(|t| t.w.len() * 32 + t.s.len() * 32)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiled_equals_reference() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        crate::kernels::check_matvec_i4(&|q, scales, group, x, y| {
            let Some(groups) = (group > 0).then(|| x.len().div_ceil(group)) else {
                return false;
            };
            // The tests' refusals: short weights or scales, or a group that is not a
            // multiple of 32, make no copy.
            let Some(t) = TiledI4::new(q, scales, group, y.len(), x.len()) else {
                return false;
            };
            assert_eq!(t.groups, groups);
            // SAFETY: AVX2 checked above.
            unsafe { t.matvec(x, y) }
        });
    }

    #[test]
    fn refuses_wrong_shapes() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let q = [0x77u8; 8 * 16];
        let s = [1.0f32; 8];
        let t = TiledI4::new(&q, Scales::F32(&s), 32, 8, 32).expect("layout holds");
        let mut y = [5.0f32; 8];
        // SAFETY: AVX2 checked above.
        unsafe {
            assert!(!t.matvec(&[1i8; 31], &mut y));
            assert!(!t.matvec(&[1i8; 32], &mut y[..7]));
            assert!(t.matvec(&[1i8; 32], &mut y));
            // Every weight 7, every input 1: 32 * 7 per row.
            assert!(y.iter().all(|&v| v == 224.0));
            assert!(!t.conv(&[1i8; 40], 8, 3, &mut [0.0; 24]));
            let mut out = [0.0f32; 16];
            assert!(t.conv(&[1i8; 40], 8, 2, &mut out));
            assert!(out.iter().all(|&v| v == 224.0));
        }
        assert!(TiledI4::new(&q[1..], Scales::F32(&s), 32, 8, 32).is_none());
        assert!(TiledI4::new(&q, Scales::F32(&s[1..]), 32, 8, 32).is_none());
        assert!(TiledI4::new(&q, Scales::F32(&s), 48, 8, 32).is_none());
    }
}
