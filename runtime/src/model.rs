//! Loading and validating a model file; the weights stay borrowed from the caller's bytes.

use crate::arch::{Arch, ENC_LAYERS};
use crate::conv::Conv;
use crate::crc::crc32;
use crate::error::Error;
use crate::format::{
    data_len, decode_header, head_slot, scale_len, slot_of, slot_spec, Head, Header, Heads,
    Precision, ALIGN, FORMAT_VERSION, INT4_G64_GROUP, INT4_GROUP, LATEST_FORMAT_VERSION, MAGIC,
    MAX_HEAD_LAYERS, PREAMBLE_LEN, SLOTS,
};
use crate::layout::Layout;
use crate::linear::{Linear, Weights};
use crate::mlp::Mlp;
use crate::scales::Scales;

#[cfg(target_endian = "big")]
compile_error!(
    "vxs-runtime reads little-endian f32 in place; big-endian targets are not supported"
);

/// A validated model whose weights borrow the file's bytes (no copy).
///
/// Every shape, precision and byte range was checked against the [`Arch`] in
/// [`Model::from_bytes`], so the step's kernels never index out of bounds.
#[derive(Clone, Debug)]
pub struct Model<'a> {
    arch: Arch,
    heads: Heads,
    pub(crate) convs: [Conv<'a>; ENC_LAYERS],
    pub(crate) enc_fc: Linear<'a>,
    pub(crate) post: [Linear<'a>; 2],
    pub(crate) prior: Option<[Linear<'a>; 2]>,
    pub(crate) gru_ih: Linear<'a>,
    pub(crate) gru_hh: Linear<'a>,
    pub(crate) actor: Mlp<'a>,
    pub(crate) reward: Option<Mlp<'a>>,
    pub(crate) cont: Option<Mlp<'a>>,
}

impl<'a> Model<'a> {
    /// Parses and validates a model file: magic, version, CRC-32, header, architecture, and
    /// every tensor's name, shape, precision, byte range, alignment and finiteness.
    ///
    /// f32 blocks are read in place and must be 4-byte aligned in memory: load the file into
    /// an aligned buffer (a `Vec<f32>`-backed buffer, or [`crate::include_model!`] on an MCU);
    /// otherwise this returns [`Error::Misaligned`] (no silent copy).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, Error> {
        let pre = bytes.get(..PREAMBLE_LEN).ok_or(Error::Truncated)?;
        if pre.get(..8) != Some(&MAGIC[..]) {
            return Err(Error::BadMagic);
        }
        let version = read_u32(pre, 8)?;
        if !(FORMAT_VERSION..=LATEST_FORMAT_VERSION).contains(&version) {
            return Err(Error::Version(version));
        }
        let header_len = read_u32(pre, 12)? as usize;
        let body_len = bytes.len().checked_sub(4).ok_or(Error::Truncated)?;
        if body_len < PREAMBLE_LEN {
            return Err(Error::Truncated);
        }
        let (body, crc) = bytes.split_at(body_len);
        if crc32(body) != read_u32(crc, 0)? {
            return Err(Error::Crc);
        }
        let header_end = PREAMBLE_LEN
            .checked_add(header_len)
            .filter(|&e| e <= body_len)
            .ok_or(Error::Truncated)?;
        let header_bytes = body.get(PREAMBLE_LEN..header_end).ok_or(Error::Truncated)?;
        let (header, rest) = decode_header(version, header_bytes)?;
        if !rest.is_empty() {
            return Err(Error::Header);
        }
        let payload_start = header_end.div_ceil(ALIGN) * ALIGN;
        let payload = body.get(payload_start..).ok_or(Error::Truncated)?;
        Self::resolve(header, payload, version)
    }

    fn resolve(header: Header<'a>, payload: &'a [u8], version: u32) -> Result<Self, Error> {
        let arch = header.arch;
        let heads = header.heads;
        check_arch(&arch)?;
        let mut slots: [Option<Weights<'a>>; SLOTS] = [None; SLOTS];
        for t in &header.tensors {
            let slot = slot_of(t.name, &arch).ok_or(Error::UnexpectedTensor)?;
            let (rows, cols, is_weight, needed) = slot_spec(slot, &arch, &heads);
            let cell = slots.get_mut(slot).ok_or(Error::UnexpectedTensor)?;
            if !needed || cell.is_some() {
                return Err(Error::UnexpectedTensor);
            }
            if t.rows as usize != rows || t.cols as usize != cols {
                return Err(Error::TensorShape);
            }
            if !is_weight && t.precision != Precision::F32 || t.precision.min_version() > version {
                return Err(Error::TensorPrecision);
            }
            if t.len as usize != data_len(t.precision, rows, cols)
                || t.scale_len as usize != scale_len(t.precision, rows, cols)
            {
                return Err(Error::TensorBounds);
            }
            let data = range(payload, t.offset, t.len)?;
            let w = match t.precision {
                Precision::F32 => Weights::F32(finite(as_f32(data)?)?),
                Precision::Int8 => Weights::Int8 {
                    q: as_i8(data),
                    scales: finite(as_f32(range(payload, t.scale_offset, t.scale_len)?)?)?,
                },
                Precision::Int4 => Weights::Int4 {
                    q: data,
                    scales: Scales::F32(finite(as_f32(range(
                        payload,
                        t.scale_offset,
                        t.scale_len,
                    )?)?)?),
                    group: INT4_GROUP,
                },
                Precision::Int4G64 => Weights::Int4 {
                    q: data,
                    scales: Scales::F16(finite_f16(as_u16(range(
                        payload,
                        t.scale_offset,
                        t.scale_len,
                    )?)?)?),
                    group: INT4_G64_GROUP,
                },
            };
            *cell = Some(w);
        }
        for (slot, cell) in slots.iter().enumerate() {
            let (_, _, _, needed) = slot_spec(slot, &arch, &heads);
            if needed && cell.is_none() {
                return Err(Error::MissingTensor);
            }
        }
        let lin = |w: usize, b: usize| -> Result<Linear<'a>, Error> {
            let (rows, cols, _, _) = slot_spec(w, &arch, &heads);
            let wt = slots
                .get(w)
                .copied()
                .flatten()
                .ok_or(Error::MissingTensor)?;
            let bias = match slots.get(b).copied().flatten() {
                Some(Weights::F32(b)) => b,
                _ => return Err(Error::MissingTensor),
            };
            Ok(Linear {
                rows,
                cols,
                w: wt,
                b: bias,
            })
        };
        let conv = |i: usize| -> Result<Conv<'a>, Error> {
            Ok(Conv {
                lin: lin(2 * i, 2 * i + 1)?,
                kernel: arch.enc_kernels[i] as usize,
                stride: arch.enc_strides[i] as usize,
                c_in: arch.enc_in_channels(i),
                len_in: arch.enc_len_in(i),
                len_out: arch.enc_len_out(i),
            })
        };
        let mlp = |head: Head| -> Result<Option<Mlp<'a>>, Error> {
            if !head.present(&heads) {
                return Ok(None);
            }
            let mut layers = heapless::Vec::new();
            for l in 0..=arch.head_layers as usize {
                let layer = lin(head_slot(head, l, false), head_slot(head, l, true))?;
                layers
                    .push(layer)
                    .map_err(|_| Error::Arch(crate::ArchError::TooLarge))?;
            }
            Ok(Some(Mlp { layers }))
        };
        let prior = if heads.prior {
            Some([lin(12, 13)?, lin(14, 15)?])
        } else {
            None
        };
        Ok(Model {
            arch,
            heads,
            convs: [conv(0)?, conv(1)?, conv(2)?],
            enc_fc: lin(6, 7)?,
            post: [lin(8, 9)?, lin(10, 11)?],
            prior,
            gru_ih: lin(16, 18)?,
            gru_hh: lin(17, 19)?,
            actor: mlp(Head::Actor)?.ok_or(Error::MissingTensor)?,
            reward: mlp(Head::Reward)?,
            cont: mlp(Head::Cont)?,
        })
    }

    /// The network this file holds.
    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    /// Which optional heads the file has.
    pub fn heads(&self) -> Heads {
        self.heads
    }

    /// Number of f32 values the workspace passed to [`crate::Policy::new`] must hold.
    /// Equals [`crate::workspace_len`] of [`Model::arch`].
    pub fn workspace_len(&self) -> usize {
        Layout::new(&self.arch).total
    }

    /// Precision of the largest weight matrix (`enc.fc`), a summary for logs.
    pub fn precision(&self) -> Precision {
        match self.enc_fc.w {
            Weights::F32(_) => Precision::F32,
            Weights::Int8 { .. } => Precision::Int8,
            Weights::Int4 {
                scales: Scales::F16(_),
                ..
            } => Precision::Int4G64,
            Weights::Int4 { .. } => Precision::Int4,
        }
    }

    /// Every linear layer of the model (the convs' weight matrices included).
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    pub(crate) fn linears(&self) -> impl Iterator<Item = &Linear<'a>> + '_ {
        let heads = [&self.reward, &self.cont];
        self.convs
            .iter()
            .map(|c| &c.lin)
            .chain([&self.enc_fc, &self.gru_ih, &self.gru_hh])
            .chain(self.post.iter())
            .chain(self.prior.iter().flatten())
            .chain(self.actor.layers.iter())
            .chain(heads.into_iter().flatten().flat_map(|m| m.layers.iter()))
    }

    fn base_layers(&self) -> impl Iterator<Item = (&Linear<'a>, usize)> + '_ {
        self.convs
            .iter()
            .map(|c| (&c.lin, c.len_out))
            .chain([(&self.enc_fc, 1), (&self.post[0], 1), (&self.post[1], 1)])
            .chain(self.actor.layers.iter().map(|l| (l, 1)))
            .chain([(&self.gru_ih, 1), (&self.gru_hh, 1)])
    }

    /// Multiply-accumulates in one [`crate::Policy::step`] (the optional heads excluded).
    pub fn macs_per_step(&self) -> usize {
        self.base_layers().map(|(l, n)| l.rows * l.cols * n).sum()
    }

    /// Bytes of weights, biases and scales one [`crate::Policy::step`] reads.
    pub fn weight_bytes_per_step(&self) -> usize {
        self.base_layers().map(|(l, _)| l.weight_bytes()).sum()
    }
}

/// Runtime limits on top of [`Arch::validate`].
fn check_arch(arch: &Arch) -> Result<(), Error> {
    arch.validate()?;
    // Odd kernels only: PyTorch's circular conv output length equals ceil(len / stride)
    // (the Arch contract) only when k is odd.
    if arch.enc_kernels.iter().any(|k| k % 2 == 0) || arch.head_layers as usize > MAX_HEAD_LAYERS {
        return Err(Error::Arch(crate::ArchError::TooLarge));
    }
    Ok(())
}

fn read_u32(b: &[u8], at: usize) -> Result<u32, Error> {
    let s = b.get(at..at + 4).ok_or(Error::Truncated)?;
    let mut a = [0u8; 4];
    a.copy_from_slice(s);
    Ok(u32::from_le_bytes(a))
}

fn range(payload: &[u8], offset: u32, len: u32) -> Result<&[u8], Error> {
    let start = offset as usize;
    let end = start.checked_add(len as usize).ok_or(Error::TensorBounds)?;
    payload.get(start..end).ok_or(Error::TensorBounds)
}

fn as_f32(b: &[u8]) -> Result<&[f32], Error> {
    if b.is_empty() {
        return Ok(&[]);
    }
    if (b.as_ptr() as usize) & (core::mem::align_of::<f32>() - 1) != 0 || b.len() & 3 != 0 {
        return Err(Error::Misaligned);
    }
    // SAFETY: the pointer is aligned for f32 and the length is a whole number of f32s (both
    // checked above), every bit pattern is a valid f32, the target is little-endian (checked
    // at compile time, matching the file's byte order), and the result borrows `b`'s lifetime.
    Ok(unsafe { core::slice::from_raw_parts(b.as_ptr().cast::<f32>(), b.len() / 4) })
}

fn as_u16(b: &[u8]) -> Result<&[u16], Error> {
    if b.is_empty() {
        return Ok(&[]);
    }
    if (b.as_ptr() as usize) & 1 != 0 || b.len() & 1 != 0 {
        return Err(Error::Misaligned);
    }
    // SAFETY: as `as_f32`, for the 2-byte alignment and size of u16.
    Ok(unsafe { core::slice::from_raw_parts(b.as_ptr().cast::<u16>(), b.len() / 2) })
}

/// f16 bit patterns with an all-ones exponent are infinities or NaN.
fn finite_f16(v: &[u16]) -> Result<&[u16], Error> {
    if v.iter().all(|h| h & 0x7c00 != 0x7c00) {
        Ok(v)
    } else {
        Err(Error::NonFiniteWeight)
    }
}

fn as_i8(b: &[u8]) -> &[i8] {
    // SAFETY: i8 and u8 have the same size and alignment and every bit pattern is valid.
    unsafe { core::slice::from_raw_parts(b.as_ptr().cast::<i8>(), b.len()) }
}

fn finite(v: &[f32]) -> Result<&[f32], Error> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(Error::NonFiniteWeight)
    }
}
