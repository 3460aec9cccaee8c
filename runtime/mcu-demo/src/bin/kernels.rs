//! Measures the instruction counter and candidate matrix-vector kernels on the emulated M7.
//!
//! Prints one `kernel:` line per measurement (instructions per multiply-accumulate) and
//! checks every fast kernel against its plain twin, failing the run on a mismatch.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use vxs_mcu_demo::{counter, fail, hprintln, kernels};

const ROWS: usize = 256;
/// The GRU's input-to-hidden width plus `h` would be 290; 288 keeps the int kernels'
/// multiple-of-8 columns, f32 runs both.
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

    // faer's matrix-vector product (scalar fallback on the M7), 256 x 290 as in SPEC 6.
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
    let (_, n) = counter::measure(|| kernels::matvec_f32_plain(&wf[..], &xf, &mut yf2));
    report("f32_plain_256x290", n, ROWS * COLS_F);
    check_f32(&yf, &yf2, "f32_plain vs faer");
    let (_, n) = counter::measure(|| kernels::matvec_f32_rows4(&wf[..], &xf, &mut yf2));
    report("f32_rows4_256x290", n, ROWS * COLS_F);
    check_f32(&yf, &yf2, "f32_rows4 vs faer");

    // int8 weights: 256 x 288 (a head layer's size) and 16 rows of the 11520-wide encoder fc.
    for &(rows, cols, label_plain, label_fast, label_asm) in &[
        (
            ROWS,
            COLS,
            "i8_plain_256x288",
            "i8_smlad_rows4_256x288",
            "i8_asm_rows2_256x288",
        ),
        (
            BIG_ROWS,
            BIG_COLS,
            "i8_plain_16x11520",
            "i8_smlad_rows4_16x11520",
            "i8_asm_rows2_16x11520",
        ),
    ] {
        let w = &w8[..rows * cols];
        let mut x8 = [0i8; BIG_COLS];
        let mut x16 = [0i16; BIG_COLS];
        for c in 0..cols {
            let v = (rng.next() % 255) as i32 - 127;
            x8[c] = v as i8;
            x16[c] = v as i16;
        }
        let mut xp = [0u32; BIG_COLS / 2];
        let mut y1 = [0i32; ROWS];
        let mut y2 = [0i32; ROWS];
        let (_, n) = counter::measure(|| kernels::matvec_i8_plain(w, &x8[..cols], &mut y1[..rows]));
        report(label_plain, n, rows * cols);
        let (_, n) = counter::measure(|| {
            kernels::pack_x_i16(&x16[..cols], &mut xp[..cols / 2]);
            kernels::matvec_i8_smlad(w, &xp[..cols / 2], &mut y2[..rows]);
        });
        report(label_fast, n, rows * cols);
        if y1[..rows] != y2[..rows] {
            fail("i8_smlad differs from i8_plain");
        }
        y2 = [0; ROWS];
        let (_, n) = counter::measure(|| {
            kernels::pack_x_i16(&x16[..cols], &mut xp[..cols / 2]);
            kernels::matvec_i8_asm(w, &xp[..cols / 2], &mut y2[..rows]);
        });
        report(label_asm, n, rows * cols);
        if y1[..rows] != y2[..rows] {
            fail("i8_asm differs from i8_plain");
        }
    }

    // int4 weights, 256 x 288: two per byte, checked against the plain int8 kernel on the
    // same (unpacked) values.
    {
        let cols = COLS;
        let mut w4 = [0u8; ROWS * COLS / 2];
        let mut w4x8 = [0i8; ROWS * COLS];
        for (i, b) in w4.iter_mut().enumerate() {
            let lo = (rng.next() % 15) as i32 - 7;
            let hi = (rng.next() % 15) as i32 - 7;
            *b = (lo as u8 & 0xF) | ((hi as u8 & 0xF) << 4);
            w4x8[2 * i] = lo as i8;
            w4x8[2 * i + 1] = hi as i8;
        }
        let mut x8 = [0i8; COLS];
        for v in x8.iter_mut() {
            *v = ((rng.next() % 255) as i32 - 127) as i8;
        }
        // Per 8 inputs the words the kernel expects: (x0,x4) (x2,x6) (x1,x5) (x3,x7).
        let mut xp = [0u32; COLS / 2];
        let pair = |a: i8, b: i8| (a as i16 as u16 as u32) | ((b as i16 as u16 as u32) << 16);
        let (_, pack_n) = counter::measure(|| {
            for g in 0..cols / 8 {
                let x = &x8[8 * g..8 * g + 8];
                xp[4 * g] = pair(x[0], x[4]);
                xp[4 * g + 1] = pair(x[2], x[6]);
                xp[4 * g + 2] = pair(x[1], x[5]);
                xp[4 * g + 3] = pair(x[3], x[7]);
            }
        });
        let mut y1 = [0i32; ROWS];
        let mut y2 = [0i32; ROWS];
        kernels::matvec_i8_plain(&w4x8, &x8, &mut y1);
        let (_, n) = counter::measure(|| kernels::matvec_i4_smlad(&w4, &xp, &mut y2));
        report("i4_smlad_rows4_256x288", n + pack_n, ROWS * cols);
        if y1.iter().zip(&y2).any(|(a, b)| a * 16 != *b) {
            fail("i4_smlad differs from i8_plain");
        }
        // Grouped scales (32 columns each) as the runtime's int4 files carry them.
        let groups = cols / 32;
        let mut scales = [0.0f32; ROWS * COLS / 32];
        for v in scales.iter_mut() {
            *v = 0.001 + 0.001 * rng.unit().abs();
        }
        let mut ref_y = [0.0f32; ROWS];
        for (r, y) in ref_y.iter_mut().enumerate() {
            for g in 0..groups {
                let mut acc = 0i32;
                for c in 32 * g..32 * (g + 1) {
                    acc += i32::from(w4x8[r * cols + c]) * i32::from(x8[c]);
                }
                *y += (16 * acc) as f32 * scales[r * groups + g];
            }
        }
        let mut yf = [0.0f32; ROWS];
        let (_, n) = counter::measure(|| kernels::matvec_i4_asm(&w4, &scales, &xp, &mut yf));
        report("i4_asm_rows2_grouped32_256x288", n + pack_n, ROWS * cols);
        if ref_y != yf {
            fail("i4_asm differs from the grouped reference");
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
        let mut x16 = [0i16; PADDED];
        for (a, b) in x8.iter_mut().zip(x16.iter_mut()) {
            let v = (rng.next() % 255) as i32 - 127;
            *a = v as i8;
            *b = v as i16;
        }
        let mut xp = [0u32; PADDED / 2];
        let mut y1 = [0i32; L_OUT * C_OUT];
        let mut y2 = [0i32; L_OUT * C_OUT];
        let step = 2 * C_IN;
        for j in 0..L_OUT {
            let x = &x8[j * step..j * step + WIN];
            kernels::matvec_i8_plain(w, x, &mut y1[j * C_OUT..(j + 1) * C_OUT]);
        }
        let (_, n) = counter::measure(|| {
            kernels::pack_x_i16(&x16, &mut xp);
            for j in 0..L_OUT {
                let x = &xp[j * step / 2..(j * step + WIN) / 2];
                kernels::matvec_i8_asm(w, x, &mut y2[j * C_OUT..(j + 1) * C_OUT]);
            }
        });
        report("i8_asm_conv1_90x64x160", n, L_OUT * C_OUT * WIN);
        if y1 != y2 {
            fail("i8_asm conv differs from i8_plain");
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
