//! The model file's structured parts (byte layout in `docs/model-format.md`).
//!
//! Everything here is `no_std` and shared by the loader ([`crate::Model`]) and the writer,
//! so the two cannot disagree about names, shapes or sizes.

use serde::{Deserialize, Serialize};

use crate::arch::{Arch, Inputs, ENC_LAYERS};

/// First eight bytes of every model file.
pub const MAGIC: [u8; 8] = *b"VXSMODEL";

/// Format version written after the magic (little-endian u32) by files that use only
/// version-1 features: every such file is byte-identical to what earlier runtimes wrote.
pub const FORMAT_VERSION: u32 = 1;

/// Newest format version this runtime reads and writes. Version 2 adds
/// [`Precision::Int4G64`]; version 3 adds [`Arch::inputs`] to the header (a map-reading
/// model). The writer puts the oldest version that holds the file's contents, and the loader
/// reads versions [`FORMAT_VERSION`] to `LATEST_FORMAT_VERSION`; files of versions 1 and 2
/// load as scan-only models.
pub const LATEST_FORMAT_VERSION: u32 = 3;

/// The first format version whose header records [`Arch::inputs`].
pub const INPUTS_VERSION: u32 = 3;

/// Bytes before the header: magic, version, header length.
pub const PREAMBLE_LEN: usize = 16;

/// Alignment (bytes) of the payload start and of every tensor block inside it.
pub const ALIGN: usize = 16;

/// Number of input values sharing one int4 scale in [`Precision::Int4`].
pub const INT4_GROUP: usize = 32;

/// Number of input values sharing one f16 scale in [`Precision::Int4G64`].
pub const INT4_G64_GROUP: usize = 64;

/// Largest number of tensors a header may list.
pub const MAX_TENSORS: usize = 96;

/// Storage precision of a weight matrix. Biases and scales are always f32.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Precision {
    /// IEEE 754 single precision, little-endian.
    F32,
    /// Signed 8-bit, symmetric, one f32 scale per output row: `w = q * scale[row]`.
    Int8,
    /// Signed 4-bit in `-7..=7`, two per byte (low nibble first), groups of
    /// [`INT4_GROUP`] inputs with one f32 scale each; rows padded to whole groups.
    Int4,
    /// Format version 2: int4 as [`Precision::Int4`] but in groups of [`INT4_G64_GROUP`]
    /// inputs with one IEEE 754 half-precision (f16) scale each: 4.25 bits per weight
    /// instead of 5, which is what lets the paper policy fit a 2 MB flash part.
    Int4G64,
}

impl Precision {
    /// The oldest format version that can hold a tensor of this precision.
    pub const fn min_version(self) -> u32 {
        match self {
            Precision::Int4G64 => 2,
            _ => FORMAT_VERSION,
        }
    }

    /// `(inputs per group, f16 scales)` for the int4 precisions, `None` otherwise.
    pub const fn int4_layout(self) -> Option<(usize, bool)> {
        match self {
            Precision::Int4 => Some((INT4_GROUP, false)),
            Precision::Int4G64 => Some((INT4_G64_GROUP, true)),
            _ => None,
        }
    }
}

/// Which optional heads a file carries (the encoder, posterior, GRU and actor are always there).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Heads {
    /// Prior `p(z | h)`: needed for surprise and look-ahead.
    pub prior: bool,
    /// Reward head on `s = [h; z]`.
    pub reward: bool,
    /// Continue (discount) head on `s`.
    pub cont: bool,
}

impl Heads {
    /// Every optional head.
    pub const ALL: Heads = Heads {
        prior: true,
        reward: true,
        cont: true,
    };
    /// Only the mandatory parts (smallest file).
    pub const NONE: Heads = Heads {
        prior: false,
        reward: false,
        cont: false,
    };
}

/// One row of the tensor table. Offsets are bytes from the payload start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TensorEntry<'a> {
    /// Name from `docs/tensor-names.md` (e.g. `enc.conv0.weight`).
    pub name: &'a str,
    /// Rows of the runtime layout (output channels for weights, length for biases).
    pub rows: u32,
    /// Columns of the runtime layout (inputs per row for weights, 1 for biases).
    pub cols: u32,
    /// Storage precision.
    pub precision: Precision,
    /// Byte offset of the values.
    pub offset: u32,
    /// Byte length of the values.
    pub len: u32,
    /// Byte offset of the scales (f32, or f16 for [`Precision::Int4G64`]; 0 for f32 tensors).
    pub scale_offset: u32,
    /// Byte length of the scales (0 for f32 tensors).
    pub scale_len: u32,
}

/// The postcard-encoded header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header<'a> {
    /// The network.
    pub arch: Arch,
    /// Optional heads present.
    pub heads: Heads,
    /// The tensor table.
    #[serde(borrow)]
    pub tensors: heapless::Vec<TensorEntry<'a>, MAX_TENSORS>,
}

/// The architecture as headers of format versions 1 and 2 store it: [`Arch`] without
/// `inputs` (always [`Inputs::Scan`]). Field order is the postcard encoding; never change it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArchV1 {
    beams: u16,
    enc_channels: [u16; ENC_LAYERS],
    enc_kernels: [u8; ENC_LAYERS],
    enc_strides: [u8; ENC_LAYERS],
    embed: u16,
    deter: u16,
    stoch: u16,
    latent_hidden: u16,
    head_hidden: u16,
    head_layers: u8,
    action: u8,
    latent_min_std: f32,
    actor_min_std: f32,
    max_range: f32,
    v_max: f32,
    w_max: f32,
}

impl From<ArchV1> for Arch {
    fn from(a: ArchV1) -> Arch {
        Arch {
            beams: a.beams,
            enc_channels: a.enc_channels,
            enc_kernels: a.enc_kernels,
            enc_strides: a.enc_strides,
            embed: a.embed,
            deter: a.deter,
            stoch: a.stoch,
            latent_hidden: a.latent_hidden,
            head_hidden: a.head_hidden,
            head_layers: a.head_layers,
            action: a.action,
            latent_min_std: a.latent_min_std,
            actor_min_std: a.actor_min_std,
            max_range: a.max_range,
            v_max: a.v_max,
            w_max: a.w_max,
            inputs: Inputs::Scan,
            shield: false,
        }
    }
}

impl ArchV1 {
    /// The old encoding of `a`, or `None` when `a` reads more than the scan or has the
    /// shield.
    pub fn of(a: &Arch) -> Option<ArchV1> {
        (a.inputs == Inputs::Scan && !a.shield).then_some(ArchV1 {
            beams: a.beams,
            enc_channels: a.enc_channels,
            enc_kernels: a.enc_kernels,
            enc_strides: a.enc_strides,
            embed: a.embed,
            deter: a.deter,
            stoch: a.stoch,
            latent_hidden: a.latent_hidden,
            head_hidden: a.head_hidden,
            head_layers: a.head_layers,
            action: a.action,
            latent_min_std: a.latent_min_std,
            actor_min_std: a.actor_min_std,
            max_range: a.max_range,
            v_max: a.v_max,
            w_max: a.w_max,
        })
    }
}

/// The header of format versions 1 and 2 (see [`ArchV1`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeaderV1<'a> {
    /// The network.
    pub arch: ArchV1,
    /// Optional heads present.
    pub heads: Heads,
    /// The tensor table.
    #[serde(borrow)]
    pub tensors: heapless::Vec<TensorEntry<'a>, MAX_TENSORS>,
}

impl<'a> From<HeaderV1<'a>> for Header<'a> {
    fn from(h: HeaderV1<'a>) -> Header<'a> {
        Header {
            arch: h.arch.into(),
            heads: h.heads,
            tensors: h.tensors,
        }
    }
}

/// Decodes the postcard header of a file of format `version` (versions before
/// [`INPUTS_VERSION`] store [`ArchV1`] and load as scan-only). Returns the header and the
/// bytes after it.
pub fn decode_header(version: u32, bytes: &[u8]) -> Result<(Header<'_>, &[u8]), crate::Error> {
    let bad = |_| crate::Error::Header;
    if version >= INPUTS_VERSION {
        postcard::take_from_bytes(bytes).map_err(bad)
    } else {
        let (h, rest): (HeaderV1<'_>, _) = postcard::take_from_bytes(bytes).map_err(bad)?;
        Ok((h.into(), rest))
    }
}

/// Bytes one weight matrix takes in the payload.
pub const fn data_len(p: Precision, rows: usize, cols: usize) -> usize {
    match p {
        Precision::F32 => rows * cols * 4,
        Precision::Int8 => rows * cols,
        Precision::Int4 => rows * int4_groups(cols) * (INT4_GROUP / 2),
        Precision::Int4G64 => rows * cols.div_ceil(INT4_G64_GROUP) * (INT4_G64_GROUP / 2),
    }
}

/// Bytes of scales one weight matrix carries.
pub const fn scale_len(p: Precision, rows: usize, cols: usize) -> usize {
    match p {
        Precision::F32 => 0,
        Precision::Int8 => rows * 4,
        Precision::Int4 => rows * int4_groups(cols) * 4,
        Precision::Int4G64 => rows * cols.div_ceil(INT4_G64_GROUP) * 2,
    }
}

/// Number of [`Precision::Int4`] groups per row.
pub const fn int4_groups(cols: usize) -> usize {
    cols.div_ceil(INT4_GROUP)
}

/// The optional / mandatory MLP heads read from `s = [h; z]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Head {
    Actor,
    Reward,
    Cont,
}

impl Head {
    pub(crate) const ALL: [Head; 3] = [Head::Actor, Head::Reward, Head::Cont];

    pub(crate) const fn prefix(self) -> &'static str {
        match self {
            Head::Actor => "actor",
            Head::Reward => "reward",
            Head::Cont => "cont",
        }
    }

    const fn index(self) -> usize {
        match self {
            Head::Actor => 0,
            Head::Reward => 1,
            Head::Cont => 2,
        }
    }

    pub(crate) const fn out_rows(self, arch: &Arch) -> usize {
        match self {
            Head::Actor => 2 * arch.action as usize,
            _ => 1,
        }
    }

    pub(crate) const fn present(self, heads: &Heads) -> bool {
        match self {
            Head::Actor => true,
            Head::Reward => heads.reward,
            Head::Cont => heads.cont,
        }
    }
}

/// Largest `head_layers` the runtime accepts (hidden layers per head).
pub const MAX_HEAD_LAYERS: usize = 8;

/// Index of a tensor in the loader's fixed slot table.
///
/// Slots: 0..6 encoder convs (weight, bias), 6..8 `enc.fc`, 8..12 posterior, 12..16 prior,
/// 16..20 GRU, then per head `(MAX_HEAD_LAYERS + 1)` layers of (weight, bias).
pub(crate) const HEAD_BASE: usize = 20;
pub(crate) const HEAD_SLOTS: usize = 2 * (MAX_HEAD_LAYERS + 1);
pub(crate) const SLOTS: usize = HEAD_BASE + 3 * HEAD_SLOTS;

/// Slot of head `head`, layer `layer` (`head_layers` is the `out` layer), weight or bias.
pub(crate) const fn head_slot(head: Head, layer: usize, bias: bool) -> usize {
    HEAD_BASE + head.index() * HEAD_SLOTS + 2 * layer + bias as usize
}

/// Maps a tensor name to its slot. `None` for names the runtime does not know.
pub(crate) fn slot_of(name: &str, arch: &Arch) -> Option<usize> {
    let (stem, bias) = if let Some(s) = name.strip_suffix(".weight") {
        (s, false)
    } else if let Some(s) = name.strip_suffix(".bias") {
        (s, true)
    } else {
        return match name {
            "gru.weight_ih" => Some(16),
            "gru.weight_hh" => Some(17),
            "gru.bias_ih" => Some(18),
            "gru.bias_hh" => Some(19),
            _ => None,
        };
    };
    let fixed = match stem {
        "enc.conv0" => Some(0),
        "enc.conv1" => Some(2),
        "enc.conv2" => Some(4),
        "enc.fc" => Some(6),
        "post.fc0" => Some(8),
        "post.out" => Some(10),
        "prior.fc0" => Some(12),
        "prior.out" => Some(14),
        _ => None,
    };
    if let Some(s) = fixed {
        return Some(s + bias as usize);
    }
    let layers = arch.head_layers as usize;
    for head in Head::ALL {
        let Some(rest) = stem
            .strip_prefix(head.prefix())
            .and_then(|r| r.strip_prefix('.'))
        else {
            continue;
        };
        if rest == "out" {
            return Some(head_slot(head, layers, bias));
        }
        let i = rest.strip_prefix("fc")?;
        // Only canonical decimal ("fc10", never "fc010" or "fc+1").
        if i.is_empty()
            || i.len() > 1 && i.starts_with('0')
            || !i.bytes().all(|b| b.is_ascii_digit())
        {
            return None;
        }
        let i: usize = i.parse().ok()?;
        return (i < layers).then(|| head_slot(head, i, bias));
    }
    None
}

/// What the slot must hold: `(rows, cols, is_weight, needed)` in the runtime layout.
pub(crate) fn slot_spec(slot: usize, arch: &Arch, heads: &Heads) -> (usize, usize, bool, bool) {
    let a = arch;
    let d = a.deter as usize;
    let st = a.stoch as usize;
    let lh = a.latent_hidden as usize;
    let hh = a.head_hidden as usize;
    let is_w = slot & 1 == 0;
    let (rows, cols, needed) = match slot {
        0..=5 => {
            let i = slot / 2;
            let k = a.enc_kernels[i] as usize;
            (a.enc_channels[i] as usize, k * a.enc_in_channels(i), true)
        }
        6 | 7 => (a.embed as usize, a.enc_flat(), true),
        8 | 9 => (lh, d + a.embed as usize, true),
        10 | 11 => (2 * st, lh, true),
        12 | 13 => (lh, d, heads.prior),
        14 | 15 => (2 * st, lh, heads.prior),
        16 => (3 * d, st + a.action as usize, true),
        17 => (3 * d, d, true),
        18 | 19 => (3 * d, 1, true),
        _ => {
            let rel = slot.saturating_sub(HEAD_BASE);
            let head = Head::ALL
                .get(rel / HEAD_SLOTS)
                .copied()
                .unwrap_or(Head::Actor);
            let layer = (rel % HEAD_SLOTS) / 2;
            let layers = a.head_layers as usize;
            let needed = head.present(heads) && layer <= layers && rel / HEAD_SLOTS < 3;
            let cols = if layer == 0 { a.state() } else { hh };
            let rows = if layer == layers {
                head.out_rows(a)
            } else {
                hh
            };
            (rows, cols, needed)
        }
    };
    // GRU biases are slots 18/19 (even/odd both biases); fix the weight flag for them.
    let is_w = match slot {
        16 | 17 => true,
        18 | 19 => false,
        _ => is_w,
    };
    if is_w {
        (rows, cols, true, needed)
    } else {
        (rows, 1, false, needed)
    }
}
