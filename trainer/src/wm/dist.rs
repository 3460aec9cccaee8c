//! Numerically stable pieces of the loss: softplus, diagonal-Gaussian KL, BCE with logits.
//! All are built from candle ops that have a backward pass.

use candle_core::{Result, Tensor, D};

/// `log(1 + exp(x))`, computed as `relu(x) + log(1 + exp(-|x|))` so it never overflows.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + x.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?
}

/// `KL(N(mq, sq^2) || N(mp, sp^2))` summed over the last dimension:
/// `sum log(sp / sq) + (sq^2 + (mq - mp)^2) / (2 sp^2) - 1/2`.
pub fn gaussian_kl(mq: &Tensor, sq: &Tensor, mp: &Tensor, sp: &Tensor) -> Result<Tensor> {
    let log_ratio = (sp.log()? - sq.log()?)?;
    let num = (sq.sqr()? + (mq - mp)?.sqr()?)?;
    let frac = (num / (sp.sqr()? * 2.0)?)?;
    ((log_ratio + frac)? - 0.5)?.sum(D::Minus1)
}

/// Element-wise binary cross-entropy of `target` in [0, 1] against `logits`:
/// `max(x, 0) - x y + log(1 + exp(-|x|))`.
pub fn bce_with_logits(logits: &Tensor, target: &Tensor) -> Result<Tensor> {
    let soft = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    (logits.relu()? - (logits * target)?)? + soft
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn softplus_is_stable_and_exact() -> Result<()> {
        let x = Tensor::new(&[-100f32, -1.0, 0.0, 2.0, 100.0], &Device::Cpu)?;
        let y: Vec<f32> = softplus(&x)?.to_vec1()?;
        let r = [
            0.0f32,
            0.313_261_7,
            std::f32::consts::LN_2,
            2.126_928,
            100.0,
        ];
        for (a, b) in y.iter().zip(r) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        Ok(())
    }

    #[test]
    fn bce_matches_definition() -> Result<()> {
        let x = Tensor::new(&[-3f32, 0.5, 40.0], &Device::Cpu)?;
        let y = Tensor::new(&[1f32, 0.0, 1.0], &Device::Cpu)?;
        let l: Vec<f32> = bce_with_logits(&x, &y)?.to_vec1()?;
        let sig = |v: f32| 1.0 / (1.0 + (-v).exp());
        let r = [-(sig(-3.0)).ln(), -(1.0 - sig(0.5)).ln(), 0.0];
        for (a, b) in l.iter().zip(r) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        Ok(())
    }
}
