//! A head: hidden linear layers with ELU, then an output layer without activation.

use crate::format::MAX_HEAD_LAYERS;
use crate::linear::Linear;
use crate::scratch::QScratch;

/// Layers in order; the last one is the `out` layer.
#[derive(Clone, Debug)]
pub(crate) struct Mlp<'a> {
    pub layers: heapless::Vec<Linear<'a>, { MAX_HEAD_LAYERS + 1 }>,
}

impl Mlp<'_> {
    /// `out = out_layer(elu(...elu(fc0(x))))`. `a` and `b` are scratch of at least the
    /// hidden width; `out` receives the output layer's rows.
    pub fn forward(
        &self,
        x: &[f32],
        a: &mut [f32],
        b: &mut [f32],
        out: &mut [f32],
        qs: &mut QScratch<'_>,
    ) -> usize {
        let Some((last, hidden)) = self.layers.split_last() else {
            return 0;
        };
        let mut done = 0;
        let mut src: &mut [f32] = a;
        let mut dst: &mut [f32] = b;
        for (i, l) in hidden.iter().enumerate() {
            let y = prefix_mut(dst, l.rows);
            if i == 0 {
                done += l.forward(x, y, qs);
            } else {
                done += l.forward(prefix(src, l.cols), y, qs);
            }
            qs.elu(y);
            core::mem::swap(&mut src, &mut dst);
        }
        let input = if hidden.is_empty() {
            x
        } else {
            prefix(src, last.cols)
        };
        done + last.forward(input, prefix_mut(out, last.rows), qs)
    }
}

/// The first `n` values (all of them if shorter: the kernel then sees a shape mismatch and
/// leaves its output alone instead of panicking; sizes are validated at load).
pub(crate) fn prefix(s: &[f32], n: usize) -> &[f32] {
    s.get(..n).unwrap_or(s)
}

/// Mutable twin of [`prefix`].
pub(crate) fn prefix_mut(s: &mut [f32], n: usize) -> &mut [f32] {
    let len = s.len();
    &mut s[..n.min(len)]
}
