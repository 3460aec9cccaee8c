//! How a step's workspace is carved up; all sizes follow from the [`Arch`].

use crate::arch::{Arch, ENC_LAYERS};

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// Sizes (in f32) of every region of the workspace, in the order they are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub deter: usize,
    pub stoch: usize,
    pub padded: [usize; ENC_LAYERS],
    pub flat: usize,
    pub embed: usize,
    pub cat: usize,
    pub hidden: usize,
    pub out: usize,
    pub gate: usize,
    /// f32 slots reserved for the int8 activation buffer (4 int8 values per slot).
    pub q_slots: usize,
    /// Length of the int8 activation buffer.
    pub q_len: usize,
    /// f32 slots reserved for the packed 16-bit activation pairs (one pair per slot).
    pub p_slots: usize,
    /// Map models only: the mapper's features (`2 * beams`) and a resampled scan (`beams`).
    pub map_obs: usize,
    /// Map models only: f32 slots holding the mapper's [`crate::mapper::MEM_BYTES`] bytes.
    pub map_slots: usize,
    /// Shielded models only: the scan channel gathered for the shield (`beams`).
    pub shield: usize,
    pub total: usize,
}

impl Layout {
    pub const fn new(a: &Arch) -> Layout {
        let deter = a.deter as usize;
        let stoch = a.stoch as usize;
        let embed = a.embed as usize;
        let action = a.action as usize;
        let mut padded = [0usize; ENC_LAYERS];
        let mut i = 0;
        let mut qmax = 0;
        while i < ENC_LAYERS {
            let pad = a.enc_kernels[i] as usize / 2;
            padded[i] = (a.enc_len_in(i) + 2 * pad) * a.enc_in_channels(i);
            qmax = max(qmax, padded[i]);
            i += 1;
        }
        let flat = a.enc_flat();
        let cat = max(max(deter + embed, a.state()), stoch + action);
        let hidden = max(a.latent_hidden as usize, a.head_hidden as usize);
        let out = max(2 * stoch, 2 * action);
        let gate = 3 * deter;
        qmax = max(max(qmax, flat), max(max(cat, hidden), deter));
        let q_slots = qmax.div_ceil(4);
        // Pairs (int8): 2 words per 4 values; quads (int4): 4 words per 8, the last 8 padded.
        let p_slots = 4 * qmax.div_ceil(8);
        let shield = if a.shield { a.beams as usize } else { 0 };
        let (map_obs, map_slots) = if a.inputs.needs_pose() {
            (3 * a.beams as usize, crate::mapper::MEM_BYTES.div_ceil(4))
        } else {
            (0, 0)
        };
        // h, z, imagined h, imagined z, three padded inputs, flat, e, cat, two hidden, out,
        // posterior stats, prior stats, two gate vectors, int8 activations, packed pairs.
        let total = 2 * (deter + stoch)
            + padded[0]
            + padded[1]
            + padded[2]
            + flat
            + embed
            + cat
            + 2 * hidden
            + out
            + 4 * stoch
            + 2 * gate
            + q_slots
            + p_slots
            + map_obs
            + map_slots
            + shield;
        Layout {
            deter,
            stoch,
            padded,
            flat,
            embed,
            cat,
            hidden,
            out,
            gate,
            q_slots,
            q_len: q_slots * 4,
            p_slots,
            map_obs,
            map_slots,
            shield,
            total,
        }
    }
}

/// Number of f32 values of workspace a [`crate::Policy`] for `arch` needs.
///
/// `const` so firmware can size a static buffer:
/// `static mut WS: [f32; workspace_len(&Arch::PAPER)] = [0.0; workspace_len(&Arch::PAPER)];`
pub const fn workspace_len(arch: &Arch) -> usize {
    Layout::new(arch).total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_workspace_matches_docs() {
        // docs/runtime.md: 576 + 364 + 5888 + 5888 + 11520 + 256 + 512 + 512 + 64 + 128
        // + 1536 + 2880 + 5760 = 35,884 f32.
        assert_eq!(workspace_len(&Arch::PAPER), 35_884);
    }
}
