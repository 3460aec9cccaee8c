//! Measures the instruction counter and the runtime's matrix-vector kernels on the emulated
//! M7.
//!
//! The kernels are the runtime's own (`vxs_runtime::dsp`, public through the runtime's
//! `kernels` feature), so what is measured here is what every policy step runs. Prints one
//! `kernel:` line per measurement (instructions per multiply-accumulate) and checks every
//! kernel against a plain loop written here, failing the run on a mismatch.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use vxs_mcu_demo::{counter, fail, hprintln};
use vxs_runtime::dsp;

const ROWS: usize = 256;
/// The GRU's input-to-hidden width plus `h` would be 290; 288 keeps the int kernels'
/// multiple-of-32 columns, f32 runs both.
const COLS_F: usize = 290;
const COLS: usize = 288;
const BIG_ROWS: usize = 16;
const BIG_COLS: usize = 11520;

static mut WF: [f32; ROWS * COLS_F] = [0.0; ROWS * COLS_F];
static mut W8: [i8; BIG_ROWS * BIG_COLS] = [0; BIG_ROWS * BIG_COLS];

/// xorshift32: deterministic test data without any crate.
struct Rng(u32);
impl Rng {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
    }
}

fn report(name: &str, instructions: u64, macs: usize) {
    let per = instructions as f32 / macs as f32;
    // Two decimals without float formatting surprises.
    let centi = (per * 100.0 + 0.5) as u32;
    hprintln!(
        "kernel: {} macs={} instructions={} instr_per_mac={}.{:02}",
        name,
        macs,
        instructions,
        centi / 100,
        centi % 100
    );
}

#[entry]
fn main() -> ! {
    let cp = cortex_m::Peripherals::take().unwrap_or_else(|| fail("peripherals"));
    counter::start(cp.SYST);

    // Calibration: 2,000,000 iterations of a 2-instruction loop = 4,000,000 instructions.
    let (_, n) = counter::measure(|| counter::counted_loop(2_000_000));
    hprintln!(
        "calibration: counted_loop instructions=4000000 ticks={} measured_instructions={}",
        n / counter::INSTRUCTIONS_PER_TICK,
        n
    );
    let (_, empty) = counter::measure(|| ());
    hprintln!("calibration: empty measurement instructions={}", empty);

    let mut rng = Rng(0x1234_5678);
    // SAFETY: single-threaded firmware, no interrupt touches these buffers; each is
    // borrowed once for the whole of main.
    let (wf, w8) = unsafe {
        (
            &mut *core::ptr::addr_of_mut!(WF),
            &mut *core::ptr::addr_of_mut!(W8),
        )
    };
    for v in wf.iter_mut() {
        *v = rng.unit();
    }
    for v in w8.iter_mut() {
        *v = ((rng.next() % 255) as i32 - 127) as i8;
    }
    let mut xf = [0.0f32; COLS_F];
    for v in xf.iter_mut() {
        *v = rng.unit();
    }
    let mut yf = [0.0f32; ROWS];
    let mut yf2 = [0.0f32; ROWS];

    // faer's matrix-vector product (scalar fallback on the M7), 256 x 290 as in docs/design.md §9.
    {
        use faer::{linalg::matmul::matmul, Accum, ColMut, ColRef, MatRef, Par};
        let a = MatRef::from_row_major_slice(&wf[..], ROWS, COLS_F);
        let x = ColRef::from_slice(&xf[..]);
        let (_, n) = counter::measure(|| {
            let y = ColMut::from_slice_mut(&mut yf[..]);
            matmul(
                y.as_mat_mut(),
                Accum::Replace,
                a,
                x.as_mat(),
                1.0f32,
                Par::Seq,
            );
        });
        report("faer_matmul_f32_256x290", n, ROWS * COLS_F);
    }
    let (_, n) = counter::measure(|| matvec_f32_plain(&wf[..], &xf, &mut yf2));
    report("f32_plain_256x290", n, ROWS * COLS_F);
    check_f32(&yf, &yf2, "f32_plain vs faer");

    // The runtime's f32 kernel (`lanes::matvec_f32`: VFMA.F32 assembly in the order every
    // host kernel sums in), bit for bit against its plain-Rust statement (libm's fmaf).
    let zero = [0.0f32; ROWS];
    let (ok, n) = counter::measure(|| vxs_runtime::lanes::matvec_f32(&wf[..], &xf, &zero, &mut yf));
    if !ok {
        fail("lanes::matvec_f32 refused the shape");
    }
    report("f32_runtime_256x290", n, ROWS * COLS_F);
    for (i, y) in yf.iter().enumerate() {
        let row = wf.get(i * COLS_F..(i + 1) * COLS_F).unwrap_or(&[]);
        let want = vxs_runtime::lanes::dot_f32_loop(row, &xf) + 0.0;
        if y.to_bits() != want.to_bits() {
            fail("lanes::matvec_f32 (FPU assembly) differs from lanes::dot_f32_loop");
        }
    }
    // Conv windows shorter than a block of 16 (conv0: 3 channels x 5 taps) are all tail.
    let (ok, n) = counter::measure(|| {
        vxs_runtime::lanes::matvec_f32(&wf[..ROWS * 15], &xf[..15], &zero, &mut yf)
    });
    if !ok {
        fail("lanes::matvec_f32 refused the 15-column shape");
    }
    report("f32_runtime_256x15", n, ROWS * 15);
    for (i, y) in yf.iter().enumerate() {
        let row = wf.get(i * 15..(i + 1) * 15).unwrap_or(&[]);
        if y.to_bits() != (vxs_runtime::lanes::dot_f32_loop(row, &xf[..15]) + 0.0).to_bits() {
            fail("lanes::matvec_f32 (FPU assembly, tail only) differs from lanes::dot_f32_loop");
        }
    }

    // int8 weights through the runtime's kernel (`dsp::matvec_packed`, including packing the
    // input), 256 x 288 (a head layer's size) and 16 rows of the 11520-wide encoder fc.
    for &(rows, cols, label_plain, label_fast) in &[
        (ROWS, COLS, "i8_plain_256x288", "i8_runtime_256x288"),
        (
            BIG_ROWS,
            BIG_COLS,
            "i8_plain_16x11520",
            "i8_runtime_16x11520",
        ),
    ] {
        let w = &w8[..rows * cols];
        let mut x8 = [0i8; BIG_COLS];
        for v in x8[..cols].iter_mut() {
            *v = ((rng.next() % 255) as i32 - 127) as i8;
        }
        let mut xp = [0u32; BIG_COLS / 2];
        let mut y1 = [0i32; ROWS];
        let mut y2 = [0.0f32; ROWS];
        let (_, n) = counter::measure(|| matvec_i8_plain(w, &x8[..cols], &mut y1[..rows]));
        report(label_plain, n, rows * cols);
        let (ok, n) = counter::measure(|| {
            dsp::pack_pairs(&x8[..cols], &mut xp[..cols / 2]);
            dsp::matvec_packed(w, cols, &xp[..cols / 2], &mut y2[..rows])
        });
        report(label_fast, n, rows * cols);
        if !ok
            || y1[..rows]
                .iter()
                .zip(&y2[..rows])
                .any(|(a, b)| *a as f32 != *b)
        {
            fail("dsp::matvec_packed differs from i8_plain");
        }
    }

    // int4 weights, 256 x 288 (the actor's first layer: 9 blocks of 32, so groups of 64 end
    // with a partial group), through the runtime's kernel (`dsp::matvec_i4`, including
    // packing the input), checked against a plain grouped loop. Groups of 32 and of 64.
    {
        const COLS4: usize = 288;
        let cols = COLS4;
        let mut x8 = [0i8; COLS4];
        for v in x8.iter_mut() {
            *v = ((rng.next() % 255) as i32 - 127) as i8;
        }
        let mut w4 = [0u8; ROWS * 320 / 2];
        let mut scales = [0.0f32; ROWS * COLS4 / 32];
        for group in [32usize, 64] {
            let groups = cols.div_ceil(group);
            let row_bytes = groups * group / 2;
            for b in w4[..ROWS * row_bytes].iter_mut() {
                *b = rng.next() as u8;
            }
            for v in scales[..ROWS * groups].iter_mut() {
                *v = 0.001 + 0.001 * rng.unit().abs();
            }
            let (w4, scales) = (&w4[..ROWS * row_bytes], &scales[..ROWS * groups]);
            let mut want = [0.0f32; ROWS];
            for (r, y) in want.iter_mut().enumerate() {
                for g in 0..groups {
                    let mut acc = 0i32;
                    for c in group * g..(group * (g + 1)).min(cols) {
                        let byte = w4[r * row_bytes + c / 2];
                        let nib = if c % 2 == 0 { byte << 4 } else { byte & 0xF0 };
                        acc += ((nib as i8) >> 4) as i32 * i32::from(x8[c]);
                    }
                    *y += acc as f32 * scales[r * groups + g];
                }
            }
            let mut xp = [0u32; COLS4 / 2];
            let mut got = [0.0f32; ROWS];
            let (ok, n) = counter::measure(|| {
                dsp::pack_i4(&x8, &mut xp);
                dsp::matvec_i4(w4, scales, |v| v, group, cols, &xp, &mut got)
            });
            let label = if group == 32 {
                "i4_runtime_g32_256x288"
            } else {
                "i4_runtime_g64_256x288"
            };
            report(label, n, ROWS * cols);
            if !ok || got != want {
                fail("dsp::matvec_i4 differs from the plain grouped loop");
            }
        }
    }

    // The second encoder convolution as the runtime runs it: 90 output positions, each a
    // 64 x 160 product over a window of the padded channels-last input (stride 2 x 32).
    {
        const C_IN: usize = 32;
        const WIN: usize = 5 * C_IN;
        const C_OUT: usize = 64;
        const L_OUT: usize = 90;
        const PADDED: usize = (180 + 4) * C_IN;
        let w = &w8[..C_OUT * WIN];
        let mut x8 = [0i8; PADDED];
        for a in x8.iter_mut() {
            *a = ((rng.next() % 255) as i32 - 127) as i8;
        }
        let mut xp = [0u32; PADDED / 2];
        let mut y1 = [0i32; L_OUT * C_OUT];
        let mut y2 = [0.0f32; L_OUT * C_OUT];
        let step = 2 * C_IN;
        for j in 0..L_OUT {
            let x = &x8[j * step..j * step + WIN];
            matvec_i8_plain(w, x, &mut y1[j * C_OUT..(j + 1) * C_OUT]);
        }
        let (ok, n) = counter::measure(|| {
            dsp::pack_pairs(&x8, &mut xp);
            let mut ok = true;
            for j in 0..L_OUT {
                let x = &xp[j * step / 2..(j * step + WIN) / 2];
                ok &= dsp::matvec_packed(w, WIN, x, &mut y2[j * C_OUT..(j + 1) * C_OUT]);
            }
            ok
        });
        report("i8_runtime_conv1_90x64x160", n, L_OUT * C_OUT * WIN);
        if !ok || y1.iter().zip(&y2).any(|(a, b)| *a as f32 != *b) {
            fail("dsp::matvec_packed conv differs from i8_plain");
        }
    }

    // Activations: the encoder applies ELU to 5760 + 5760 + 11520 + 256 values per step.
    {
        let mut v = [0.0f32; 1024];
        for x in v.iter_mut() {
            *x = rng.unit() * 4.0;
        }
        let (_, n) = counter::measure(|| {
            for x in v.iter_mut() {
                let neg = libm::expm1f(x.min(0.0));
                *x = if *x > 0.0 { *x } else { neg };
            }
        });
        report_per("elu_expm1f_1024", n, v.len());
        let (_, n) = counter::measure(|| {
            for x in v.iter_mut() {
                *x = libm::tanhf(*x);
            }
        });
        report_per("tanhf_1024", n, v.len());
    }

    hprintln!("kernels: ok");
    vxs_mcu_demo::exit(true)
}

/// `out[r] = sum_c w[r, c] * x[c]` in f32, plain loops (what the compiler makes of them).
fn matvec_f32_plain(w: &[f32], x: &[f32], out: &mut [f32]) {
    let cols = x.len();
    for (o, row) in out.iter_mut().zip(w.chunks_exact(cols)) {
        let mut acc = 0.0f32;
        for (a, b) in row.iter().zip(x) {
            acc += a * b;
        }
        *o = acc;
    }
}

/// int8 weights times int8 inputs, i32 accumulation, plain loops: the reference.
fn matvec_i8_plain(w: &[i8], x: &[i8], out: &mut [i32]) {
    let cols = x.len();
    for (o, row) in out.iter_mut().zip(w.chunks_exact(cols)) {
        let mut acc = 0i32;
        for (a, b) in row.iter().zip(x) {
            acc += i32::from(*a) * i32::from(*b);
        }
        *o = acc;
    }
}

fn report_per(name: &str, instructions: u64, elements: usize) {
    hprintln!(
        "kernel: {} elements={} instructions={} instr_per_element={}",
        name,
        elements,
        instructions,
        instructions / elements as u64
    );
}

fn check_f32(a: &[f32], b: &[f32], what: &str) {
    for (x, y) in a.iter().zip(b) {
        let tol = 1e-4 * (1.0 + x.abs());
        if (x - y).abs() > tol {
            fail(what);
        }
    }
}
