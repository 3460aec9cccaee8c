use super::*;
use candle_core::{Device, Var};

/// Deterministic pseudo-random values in [-1, 1) (splitmix64), no RNG crate needed.
fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn var(shape: &[usize], seed: u64) -> Var {
    let n = shape.iter().product();
    Var::from_tensor(&Tensor::from_vec(rand_vec(n, seed), shape, &Device::Cpu).unwrap()).unwrap()
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

type ConvFn = fn(&Tensor, &Tensor, Option<&Tensor>, usize) -> Result<Tensor>;

/// Compares the forward pass between `fast` and `plain`, and the gradients of x, w, b on
/// `loss = sum(y * r)` for a random `r`. (The plain reference is `nn::conv1d_circular`,
/// which lays a batch end to end as one batch-1 signal because candle 0.11.1's own conv1d
/// gradients are wrong for batch > 1, see docs/training-speed.md.)
fn compare(
    fast: ConvFn,
    plain: ConvFn,
    (n, c, l, o, k): (usize, usize, usize, usize, usize),
    arg: usize,
    bias: bool,
) {
    let seed = (n * 1000 + c * 100 + l * 10 + o + k + arg) as u64;
    let x = var(&[n, c, l], seed);
    let w = var(&[o, c, k], seed + 1);
    let b = var(&[o], seed + 2);
    let bt = bias.then(|| b.as_tensor());
    let yf = fast(x.as_tensor(), w.as_tensor(), bt, arg).unwrap();
    let yp = plain(x.as_tensor(), w.as_tensor(), bt, arg).unwrap();
    let ctx = format!("n{n} c{c} l{l} o{o} k{k} arg{arg} bias{bias}");
    assert_eq!(yf.dims(), yp.dims(), "{ctx}");
    let tol = 1e-4 * (c * k) as f32;
    assert!(max_abs_diff(&yf, &yp) < tol, "forward {ctx}");
    let r = var(yf.dims(), seed + 3);
    let gf = (yf * r.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let gp = (yp * r.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let mut checked = vec![x.as_tensor(), w.as_tensor()];
    if bias {
        checked.push(b.as_tensor());
    }
    for (name, t) in ["x", "w", "b"].iter().zip(checked) {
        let (a, p) = (gf.get(t).unwrap(), gp.get(t).unwrap());
        let scale = 1.0
            + p.abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
        assert!(max_abs_diff(a, p) < tol * scale, "grad {name} {ctx}");
    }
    if !bias {
        assert!(gf.get(b.as_tensor()).is_none());
    }
}

#[test]
fn conv_matches_plain_candle() {
    // (n, c, l, o, k), stride; includes C_in 1, odd lengths, N spanning several blocks.
    let cases = [
        ((3, 1, 20, 4, 5), 2),
        ((2, 3, 17, 5, 3), 1),
        ((2, 4, 9, 3, 5), 2),
        ((37, 2, 12, 3, 3), 1),
        ((19, 1, 11, 2, 5), 2),
        ((1, 2, 7, 2, 1), 1),
        ((2, 2, 10, 3, 5), 3),
        ((1, 1, 20, 4, 5), 2),
        ((1, 3, 17, 5, 3), 1),
        ((1, 4, 9, 3, 5), 2),
        ((1, 2, 12, 3, 3), 3),
    ];
    for (shape, stride) in cases {
        for bias in [true, false] {
            compare(conv1d_circular, conv1d_circular_plain, shape, stride, bias);
        }
    }
}

#[test]
fn upsample_conv_matches_plain_candle() {
    let cases = [
        ((3, 4, 10, 2, 5), 2),
        ((2, 1, 9, 3, 3), 2),
        ((17, 3, 6, 1, 5), 2),
        ((2, 2, 5, 2, 3), 3),
        ((1, 4, 10, 2, 5), 2),
        ((1, 1, 9, 3, 3), 2),
    ];
    for (shape, up) in cases {
        for bias in [true, false] {
            compare(
                upsample_conv1d_circular,
                upsample_conv1d_circular_plain,
                shape,
                up,
                bias,
            );
        }
    }
}

#[test]
fn conv_matches_definition() {
    // Direct evaluation of the documented formula on a tiny case (independent of candle's conv).
    let (n, c, l, o, k, s) = (2, 2, 7, 3, 5, 2);
    let xv = rand_vec(n * c * l, 7);
    let wv = rand_vec(o * c * k, 8);
    let bv = rand_vec(o, 9);
    let dev = Device::Cpu;
    let x = Tensor::from_vec(xv.clone(), (n, c, l), &dev).unwrap();
    let w = Tensor::from_vec(wv.clone(), (o, c, k), &dev).unwrap();
    let b = Tensor::from_vec(bv.clone(), o, &dev).unwrap();
    let y = conv1d_circular(&x, &w, Some(&b), s).unwrap();
    let lo = l.div_ceil(s);
    assert_eq!(y.dims(), [n, o, lo]);
    let y = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for ni in 0..n {
        for oi in 0..o {
            for j in 0..lo {
                let mut acc = bv[oi];
                for ci in 0..c {
                    for i in 0..k {
                        let q = (j * s + i + l - k / 2) % l;
                        acc += wv[(oi * c + ci) * k + i] * xv[(ni * c + ci) * l + q];
                    }
                }
                let got = y[(ni * o + oi) * lo + j];
                assert!((got - acc).abs() < 1e-5, "y[{ni},{oi},{j}] {got} vs {acc}");
            }
        }
    }
}

#[test]
fn gradients_match_finite_differences() {
    // loss = sum(y * r) with a fixed r; central differences, one parameter at a time.
    let (n, c, l, o, k, s) = (2, 2, 6, 2, 3, 2);
    let x = var(&[n, c, l], 11);
    let w = var(&[o, c, k], 12);
    let b = var(&[o], 13);
    let r = var(&[n, o, l.div_ceil(s)], 14);
    let loss = |x: &Tensor, w: &Tensor, b: &Tensor| -> f32 {
        let y = conv1d_circular(x, w, Some(b), s).unwrap();
        (y * r.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    };
    let y = conv1d_circular(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), s).unwrap();
    let grads = (y * r.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let eps = 1e-2f32;
    for which in 0..3 {
        let t = [x.as_tensor(), w.as_tensor(), b.as_tensor()][which];
        let base = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let g = grads
            .get(t)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for idx in 0..base.len() {
            let eval = |d: f32| {
                let mut v = base.clone();
                v[idx] += d;
                let p = Tensor::from_vec(v, t.dims(), &Device::Cpu).unwrap();
                match which {
                    0 => loss(&p, w.as_tensor(), b.as_tensor()),
                    1 => loss(x.as_tensor(), &p, b.as_tensor()),
                    _ => loss(x.as_tensor(), w.as_tensor(), &p),
                }
            };
            let fd = (eval(eps) - eval(-eps)) / (2.0 * eps);
            assert!(
                (fd - g[idx]).abs() < 2e-3 * (1.0 + fd.abs()),
                "arg {which} idx {idx}: fd {fd} vs grad {}",
                g[idx]
            );
        }
    }
}

#[test]
fn deterministic_across_runs() {
    let x = var(&[41, 3, 30], 21);
    let w = var(&[4, 3, 5], 22);
    let b = var(&[4], 23);
    let run = || {
        let y = conv1d_circular(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), 2).unwrap();
        let g = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        [x.as_tensor(), w.as_tensor(), b.as_tensor()].map(|t| {
            g.get(t)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        })
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_arguments_are_errors() {
    let dev = Device::Cpu;
    let x = Tensor::zeros((2, 3, 10), DType::F32, &dev).unwrap();
    let w_even = Tensor::zeros((4, 3, 4), DType::F32, &dev).unwrap();
    let w_bad_c = Tensor::zeros((4, 2, 3), DType::F32, &dev).unwrap();
    let w = Tensor::zeros((4, 3, 3), DType::F32, &dev).unwrap();
    let b_bad = Tensor::zeros(5, DType::F32, &dev).unwrap();
    assert!(conv1d_circular(&x, &w_even, None, 1).is_err());
    assert!(conv1d_circular(&x, &w_bad_c, None, 1).is_err());
    assert!(conv1d_circular(&x, &w, Some(&b_bad), 1).is_err());
    assert!(conv1d_circular(&x, &w, None, 0).is_err());
    assert!(upsample_conv1d_circular(&x, &w, None, 0).is_err());
    assert!(upsample_conv1d_circular(&x, &w, Some(&b_bad), 2).is_err());
    assert!(upsample_conv1d_circular(&x, &w_even, None, 2).is_err());
    assert!(upsample_conv1d_circular(&x, &w_bad_c, None, 2).is_err());
    let x64 = x.to_dtype(DType::F64).unwrap();
    assert!(conv1d_circular(&x64, &w.to_dtype(DType::F64).unwrap(), None, 1).is_err());
    let w_long = Tensor::zeros((4, 3, 23), DType::F32, &dev).unwrap();
    assert!(conv1d_circular(&x, &w_long, None, 1).is_err());
    assert!(conv1d_circular_plain(&x, &w_long, None, 1).is_err());
}

#[test]
fn non_contiguous_input_is_handled() {
    // Channels-last storage seen through a transpose: the op must read it correctly and
    // route the gradient back through the transpose.
    let xt = var(&[3, 11, 4], 31);
    let w = var(&[2, 4, 3], 32);
    let x = xt.as_tensor().transpose(1, 2).unwrap();
    assert!(!x.is_contiguous());
    let yf = conv1d_circular(&x, w.as_tensor(), None, 2).unwrap();
    let yp = conv1d_circular_plain(&x, w.as_tensor(), None, 2).unwrap();
    assert!(max_abs_diff(&yf, &yp) < 1e-4);
    let gf = yf.sqr().unwrap().sum_all().unwrap().backward().unwrap();
    let a = gf.get(xt.as_tensor()).unwrap();
    // Batch 3: candle's own gradient is unreliable here, so compare with the definition.
    let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let x = x.contiguous().unwrap();
    let (rx, _, _) = reference_grads(
        &flat(&x),
        &flat(w.as_tensor()),
        &flat(&(yf.clone() * 2.0).unwrap()),
        (3, 4, 11, 2, 3),
        2,
        1,
    );
    // `a` is laid out [3, 11, 4] (the Var's storage); the reference is [3, 4, 11].
    let a = flat(&a.transpose(1, 2).unwrap().contiguous().unwrap());
    for (g, e) in a.iter().zip(&rx) {
        assert!((*g as f64 - e).abs() < 1e-3 * (1.0 + e.abs()), "{g} vs {e}");
    }
}

/// Gradients of `sum(y * r)` straight from the definition, in f64:
/// returns (dx, dw, db) for `y = conv(x, w, b)` with stride `s` and upsample `up`.
#[allow(clippy::too_many_arguments)]
fn reference_grads(
    x: &[f32],
    w: &[f32],
    r: &[f32],
    (n, c, l, o, k): (usize, usize, usize, usize, usize),
    s: usize,
    up: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let lu = l * up;
    let lo = lu.div_ceil(s);
    let (mut dx, mut dw, mut db) = (vec![0f64; n * c * l], vec![0f64; o * c * k], vec![0f64; o]);
    for ni in 0..n {
        for oi in 0..o {
            for j in 0..lo {
                let g = r[(ni * o + oi) * lo + j] as f64;
                db[oi] += g;
                for ci in 0..c {
                    for i in 0..k {
                        let q = ((j * s + i + lu * k) - k / 2) % lu / up;
                        let xi = (ni * c + ci) * l + q;
                        let wi = (oi * c + ci) * k + i;
                        dx[xi] += g * w[wi] as f64;
                        dw[wi] += g * x[xi] as f64;
                    }
                }
            }
        }
    }
    (dx, dw, db)
}

#[test]
fn gradients_match_definition() {
    let cases = [
        ((3, 1, 20, 4, 5), 2, 1),
        ((2, 3, 17, 5, 3), 1, 1),
        ((37, 2, 12, 3, 3), 1, 1),
        ((19, 1, 11, 2, 5), 2, 1),
        ((2, 2, 10, 3, 5), 3, 1),
        ((3, 4, 10, 2, 5), 1, 2),
        ((17, 3, 6, 1, 5), 1, 2),
        // Polyphase kernels with a zero tap (K = 3), more phases than taps, K = 1, L = 1.
        ((9, 3, 8, 2, 3), 1, 2),
        ((2, 2, 5, 2, 3), 1, 3),
        ((2, 3, 4, 2, 1), 1, 2),
        ((3, 2, 1, 2, 5), 1, 4),
    ];
    for (shape, s, up) in cases {
        let (n, c, l, o, k) = shape;
        let x = var(&[n, c, l], 41);
        let w = var(&[o, c, k], 42);
        let b = var(&[o], 43);
        let y = if up == 1 {
            conv1d_circular(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), s)
        } else {
            upsample_conv1d_circular(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), up)
        }
        .unwrap();
        let r = var(y.dims(), 44);
        let g = (y * r.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let (rx, rw, rb) = reference_grads(
            &flat(x.as_tensor()),
            &flat(w.as_tensor()),
            &flat(r.as_tensor()),
            shape,
            s,
            up,
        );
        for (name, t, want) in [("x", &x, rx), ("w", &w, rw), ("b", &b, rb)] {
            let got = flat(g.get(t.as_tensor()).unwrap());
            for (a, e) in got.iter().zip(&want) {
                assert!(
                    (*a as f64 - e).abs() < 1e-4 * (1.0 + e.abs()),
                    "grad {name} {shape:?} s{s} up{up}: {a} vs {e}"
                );
            }
        }
    }
}
