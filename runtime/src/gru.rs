//! GRU cell in PyTorch's gate order (r, u, n).

use crate::activation::{sigmoid, tanh};
use crate::linear::Linear;
use crate::scratch::QScratch;

/// `h <- GRU(h, x)` with `gi = W_ih x + b_ih`, `gh = W_hh h + b_hh`:
/// `r = sig(gi_r + gh_r)`, `u = sig(gi_u + gh_u)`, `n = tanh(gi_n + r * gh_n)`,
/// `h' = (1 - u) * n + u * h`. `gi` and `gh` are `3 * deter` scratch values.
pub(crate) fn gru_step(
    ih: &Linear<'_>,
    hh: &Linear<'_>,
    h: &mut [f32],
    x: &[f32],
    gi: &mut [f32],
    gh: &mut [f32],
    qs: &mut QScratch<'_>,
) -> usize {
    let done = ih.forward(x, gi, qs) + hh.forward(h, gh, qs);
    let d = h.len();
    let (gi_r, gi_rest) = gi.split_at(d.min(gi.len()));
    let (gi_u, gi_n) = gi_rest.split_at(d.min(gi_rest.len()));
    let (gh_r, gh_rest) = gh.split_at(d.min(gh.len()));
    let (gh_u, gh_n) = gh_rest.split_at(d.min(gh_rest.len()));
    let gates = gi_r
        .iter()
        .zip(gi_u)
        .zip(gi_n)
        .zip(gh_r.iter().zip(gh_u).zip(gh_n));
    for (hv, (((&ir, &iu), &in_), ((&hr, &hu), &hn))) in h.iter_mut().zip(gates) {
        let r = sigmoid(ir + hr);
        let u = sigmoid(iu + hu);
        let n = tanh(in_ + r * hn);
        *hv = (1.0 - u) * n + u * *hv;
    }
    done
}
