//! World-model layers: shapes, circular padding, KL closed form, and every layer's gradients
//! against central finite differences (in f64, so the comparison is tight).

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use rand::Rng as _;
use vxs_runtime::Arch;
use vxs_trainer::nn::{conv1d_circular, he_init, Gru, Linear, Mlp};
use vxs_trainer::rng::seeded;
use vxs_trainer::wm::dist::{bce_with_logits, gaussian_kl, softplus};
use vxs_trainer::wm::{Decoder, Encoder};

fn var(shape: &[usize], seed: u64) -> Result<Var> {
    let mut rng = seeded(seed);
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    Var::from_vec(v, shape, &Device::Cpu)
}

/// Compares autograd with central differences on up to `probes` coordinates of each var.
fn grad_check(vars: &[&Var], f: &dyn Fn() -> Result<Tensor>, probes: usize) -> Result<()> {
    let loss = f()?;
    let grads = loss.backward()?;
    let h = 1e-6;
    for (vi, v) in vars.iter().enumerate() {
        let g = grads
            .get(v.as_tensor())
            .expect("gradient present")
            .flatten_all()?
            .to_vec1::<f64>()?;
        let base = v.as_tensor().flatten_all()?.to_vec1::<f64>()?;
        let step = (base.len() / probes).max(1);
        for i in (0..base.len()).step_by(step) {
            let mut p = base.clone();
            p[i] += h;
            v.set(&Tensor::from_vec(p.clone(), v.shape(), &Device::Cpu)?)?;
            let up = f()?.to_scalar::<f64>()?;
            p[i] -= 2.0 * h;
            v.set(&Tensor::from_vec(p, v.shape(), &Device::Cpu)?)?;
            let down = f()?.to_scalar::<f64>()?;
            v.set(&Tensor::from_vec(base.clone(), v.shape(), &Device::Cpu)?)?;
            let fd = (up - down) / (2.0 * h);
            let tol = 1e-5 * (1.0 + fd.abs().max(g[i].abs()));
            assert!(
                (fd - g[i]).abs() < tol,
                "var {vi} index {i}: autograd {} vs finite difference {fd}",
                g[i]
            );
        }
    }
    Ok(())
}

/// A fixed random projection, so the checked loss depends on every output element.
fn project(y: &Tensor, seed: u64) -> Result<Tensor> {
    let w = var(y.dims(), seed)?;
    (y * w.as_tensor())?.sum_all()
}

#[test]
fn linear_gradients() -> Result<()> {
    let (x, w, b) = (var(&[3, 5], 1)?, var(&[4, 5], 2)?, var(&[4], 3)?);
    let l = Linear::new(w.as_tensor().clone(), b.as_tensor().clone());
    grad_check(
        &[&x, &w, &b],
        &|| project(&l.forward(x.as_tensor())?, 9),
        20,
    )
}

#[test]
fn conv1d_circular_gradients_stride_1_and_2() -> Result<()> {
    for (stride, k) in [(1, 3), (2, 5)] {
        let (x, w, b) = (var(&[2, 3, 12], 4)?, var(&[4, 3, k], 5)?, var(&[4], 6)?);
        let f = || {
            project(
                &conv1d_circular(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), stride)?,
                10,
            )
        };
        grad_check(&[&x, &w, &b], &f, 30)?;
    }
    Ok(())
}

#[test]
fn upsample_then_conv_gradients() -> Result<()> {
    // The decoder's building block (candle's conv_transpose1d has no backward).
    let (x, w) = (var(&[2, 3, 6], 7)?, var(&[2, 3, 5], 8)?);
    let f = || {
        project(
            &conv1d_circular(
                &x.as_tensor().upsample_nearest1d(12)?,
                w.as_tensor(),
                None,
                1,
            )?,
            11,
        )
    };
    grad_check(&[&x, &w], &f, 20)
}

#[test]
fn gru_gradients() -> Result<()> {
    let (h, i) = (4, 3);
    let (x, s) = (var(&[2, i], 12)?, var(&[2, h], 13)?);
    let (wi, wh, bi, bh) = (
        var(&[3 * h, i], 14)?,
        var(&[3 * h, h], 15)?,
        var(&[3 * h], 16)?,
        var(&[3 * h], 17)?,
    );
    let g = Gru::new(
        wi.as_tensor().clone(),
        wh.as_tensor().clone(),
        bi.as_tensor().clone(),
        bh.as_tensor().clone(),
    )?;
    grad_check(
        &[&x, &s, &wi, &wh, &bi, &bh],
        &|| project(&g.forward(x.as_tensor(), s.as_tensor())?, 18),
        12,
    )
}

#[test]
fn gru_matches_pytorch_gate_order() -> Result<()> {
    // Reference by hand for hidden 1, input 1: weights [r, u, n] = [0.5, -1, 2] on x, [1, 0.5, -0.5]
    // on h, biases zero, x = 1, h = 0.5:
    // r = s(0.5 + 0.5) = 0.7310586, u = s(-1 + 0.25) = 0.3208213,
    // n = tanh(2 + r * -0.25) = 0.9456251, h' = (1 - u) n + u h = 0.8026563.
    let d = Device::Cpu;
    let g = Gru::new(
        Tensor::new(&[[0.5f64], [-1.0], [2.0]], &d)?,
        Tensor::new(&[[1.0f64], [0.5], [-0.5]], &d)?,
        Tensor::zeros(3, DType::F64, &d)?,
        Tensor::zeros(3, DType::F64, &d)?,
    )?;
    let out = g.forward(
        &Tensor::new(&[[1.0f64]], &d)?,
        &Tensor::new(&[[0.5f64]], &d)?,
    )?;
    let v = out.flatten_all()?.to_vec1::<f64>()?[0];
    let r = 1.0 / (1.0 + (-1.0f64).exp());
    let u = 1.0 / (1.0 + (0.75f64).exp());
    let n = (2.0 - 0.5 * r * 0.5).tanh();
    assert!((v - ((1.0 - u) * n + u * 0.5)).abs() < 1e-12, "{v}");
    Ok(())
}

#[test]
fn mlp_and_distribution_gradients() -> Result<()> {
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F64, &Device::Cpu);
    let m: Mlp = vxs_trainer::nn::mlp(5, 6, 2, 3, vb.pp("m"))?;
    he_init(&vm, &mut seeded(1))?;
    let vars = vm.all_vars();
    let x = var(&[4, 5], 20)?;
    let mut all: Vec<&Var> = vars.iter().collect();
    all.push(&x);
    grad_check(&all, &|| project(&m.forward(x.as_tensor())?, 21), 10)?;

    let (a, b, c, d) = (
        var(&[3, 4], 22)?,
        var(&[3, 4], 23)?,
        var(&[3, 4], 24)?,
        var(&[3, 4], 25)?,
    );
    let kl = || {
        let sq = (softplus(b.as_tensor())? + 0.1)?;
        let sp = (softplus(d.as_tensor())? + 0.1)?;
        gaussian_kl(a.as_tensor(), &sq, c.as_tensor(), &sp)?.sum_all()
    };
    grad_check(&[&a, &b, &c, &d], &kl, 12)?;
    let t = Tensor::new(
        &[
            [1.0f64, 0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0, 1.0],
            [1.0, 1.0, 0.0, 0.0],
        ],
        &Device::Cpu,
    )?;
    grad_check(&[&a], &|| bce_with_logits(a.as_tensor(), &t)?.sum_all(), 12)
}

#[test]
fn encoder_decoder_shapes_and_gradients() -> Result<()> {
    let arch = Arch::TINY;
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F64, &Device::Cpu);
    let op = vxs_trainer::wm::conv_op(vxs_trainer::config::ConvOp::Plain);
    let enc = Encoder::new(&arch, op, vb.pp("enc"))?;
    let dec = Decoder::new(&arch, op, vb.pp("dec"))?;
    he_init(&vm, &mut seeded(2))?;
    let obs = Tensor::from_vec(
        (0..2 * 360)
            .map(|i| ((i as f64) * 0.05).sin() * 0.5 + 0.5)
            .collect::<Vec<_>>(),
        (2, 360),
        &Device::Cpu,
    )?;
    let e = enc.forward(&obs)?;
    assert_eq!(e.dims(), &[2, arch.embed as usize]);
    let s = var(&[2, arch.state()], 30)?;
    let o = dec.forward(s.as_tensor())?;
    assert_eq!(o.dims(), &[2, 360]);
    let ov: Vec<f64> = o.flatten_all()?.to_vec1()?;
    assert!(ov.iter().all(|&v| v > 0.0 && v < 1.0), "sigmoid output");
    let named = |prefix: &str| -> Vec<Var> {
        let data = vm.data().lock().unwrap();
        let mut v: Vec<(String, Var)> = data
            .iter()
            .filter(|(k, _)| k.starts_with(prefix))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v.into_iter().map(|(_, v)| v).collect()
    };
    let ev = named("enc.");
    grad_check(
        &ev.iter().collect::<Vec<_>>(),
        &|| project(&enc.forward(&obs)?, 31),
        6,
    )?;
    let dv = named("dec.");
    let mut refs: Vec<&Var> = dv.iter().collect();
    refs.push(&s);
    grad_check(&refs, &|| project(&dec.forward(s.as_tensor())?, 32), 6)
}

#[test]
fn kl_matches_closed_form() -> Result<()> {
    // KL(N(1, 0.5^2) || N(0, 2^2)) = ln(2 / 0.5) + (0.25 + 1) / 8 - 0.5 = 1.0425306
    // plus KL(N(0, 1) || N(0, 1)) = 0 in the second dimension.
    let d = Device::Cpu;
    let kl = gaussian_kl(
        &Tensor::new(&[[1.0f64, 0.0]], &d)?,
        &Tensor::new(&[[0.5f64, 1.0]], &d)?,
        &Tensor::new(&[[0.0f64, 0.0]], &d)?,
        &Tensor::new(&[[2.0f64, 1.0]], &d)?,
    )?;
    let v = kl.to_vec1::<f64>()?[0];
    assert!((v - (4f64.ln() + 1.25 / 8.0 - 0.5)).abs() < 1e-12, "{v}");
    Ok(())
}

#[test]
fn circular_padding_sees_across_the_seam() -> Result<()> {
    // A scan with one short beam at 359 degrees must change the encoder conv output at 0.
    let d = Device::Cpu;
    let mut x = vec![0f32; 360];
    x[359] = 1.0;
    let x = Tensor::from_vec(x, (1, 1, 360), &d)?;
    let w = Tensor::ones((1, 1, 5), DType::F32, &d)?;
    let y: Vec<f32> = conv1d_circular(&x, &w, None, 2)?.flatten_all()?.to_vec1()?;
    assert_eq!(y.len(), 180);
    // Output 0 reads inputs -2..=2 (mod 360) = 358, 359, 0, 1, 2; output 179 reads 356..=360.
    assert_eq!((y[0], y[1], y[179], y[178]), (1.0, 0.0, 1.0, 0.0));
    Ok(())
}
