//! He initialisation from our seeded RNG (paper: He init, small constant biases).

use crate::rng::Rng;
use candle_core::{Result, Tensor};
use candle_nn::VarMap;
use rand_distr::{Distribution, Normal};

/// Fills every parameter of `varmap`: tensors whose name contains `weight` get He-normal
/// values (`std = sqrt(2 / fan_in)`, `fan_in` = product of all but the first dimension), all
/// others (biases) are set to zero.
///
/// Names are visited in sorted order, so the same seed gives the same weights whatever order
/// the layers were registered in.
pub fn he_init(varmap: &VarMap, rng: &mut Rng) -> Result<()> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let shape = var.shape().clone();
        let dims = shape.dims();
        let leaf = name.rsplit('.').next().unwrap_or(name);
        let t = if leaf.starts_with("weight") && dims.len() >= 2 {
            let fan_in: usize = dims[1..].iter().product();
            let std = (2.0 / fan_in.max(1) as f64).sqrt() as f32;
            let normal = Normal::new(0.0f32, std).map_err(candle_core::Error::wrap)?;
            let v: Vec<f32> = (0..shape.elem_count())
                .map(|_| normal.sample(rng))
                .collect();
            Tensor::from_vec(v, shape, var.device())?.to_dtype(var.dtype())?
        } else {
            var.zeros_like()?
        };
        var.set(&t)?;
    }
    Ok(())
}
