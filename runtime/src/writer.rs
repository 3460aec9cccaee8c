//! Writes model files (host only, `std` feature): the one place where the trainer's
//! PyTorch layouts become the runtime's layouts.
//!
//! Re-layouts done here: conv weights `[out, in, k]` -> `[out, k * in]` (channels-last
//! windows), `enc.fc` columns from channel-major `c * L + l` to channels-last `l * C + c`.
//! Quantisation done here: int8 per output row, int4 per group of 32 inputs (f32 scales) or
//! of 64 inputs (f16 scales, format version 2).

use std::collections::BTreeMap;
use std::string::{String, ToString};
use std::vec;
use std::vec::Vec;

use crate::arch::{Arch, ArchError, ENC_LAYERS};
use crate::crc::crc32;
use crate::format::{
    data_len, scale_len, ArchV1, Head, Header, HeaderV1, Heads, Precision, TensorEntry, ALIGN,
    FORMAT_VERSION, INPUTS_VERSION, MAGIC, PREAMBLE_LEN,
};

/// Why a model file could not be written.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum WriteError {
    /// The architecture is invalid.
    Arch(ArchError),
    /// The tensor name is not part of this architecture (with these heads).
    Unknown(String),
    /// The shape or data length does not match `docs/tensor-names.md` for this `Arch`.
    Shape(String),
    /// A required tensor was never given.
    Missing(String),
    /// A tensor holds NaN or infinite values.
    NonFinite(String),
    /// The file would exceed the format's 32-bit offsets.
    TooLarge,
}

impl core::fmt::Display for WriteError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(self, f)
    }
}

impl std::error::Error for WriteError {}

/// Collects named f32 tensors in PyTorch layout and writes a model file.
#[derive(Clone, Debug)]
pub struct ModelWriter {
    arch: Arch,
    heads: Heads,
    precision: Precision,
    overrides: BTreeMap<String, Precision>,
    tensors: BTreeMap<String, Vec<f32>>,
}

/// Every tensor a file for `arch` with `heads` holds: name and PyTorch shape, in file order.
pub fn tensor_specs(arch: &Arch, heads: Heads) -> Vec<(String, Vec<usize>)> {
    let a = arch;
    let d = a.deter as usize;
    let st = a.stoch as usize;
    let lh = a.latent_hidden as usize;
    let hh = a.head_hidden as usize;
    let mut v: Vec<(String, Vec<usize>)> = Vec::new();
    let lin = |v: &mut Vec<(String, Vec<usize>)>, name: &str, out: usize, inp: usize| {
        v.push((std::format!("{name}.weight"), vec![out, inp]));
        v.push((std::format!("{name}.bias"), vec![out]));
    };
    for i in 0..ENC_LAYERS {
        let c = a.enc_channels[i] as usize;
        v.push((
            std::format!("enc.conv{i}.weight"),
            vec![c, a.enc_in_channels(i), a.enc_kernels[i] as usize],
        ));
        v.push((std::format!("enc.conv{i}.bias"), vec![c]));
    }
    lin(&mut v, "enc.fc", a.embed as usize, a.enc_flat());
    lin(&mut v, "post.fc0", lh, d + a.embed as usize);
    lin(&mut v, "post.out", 2 * st, lh);
    if heads.prior {
        lin(&mut v, "prior.fc0", lh, d);
        lin(&mut v, "prior.out", 2 * st, lh);
    }
    v.push((
        "gru.weight_ih".to_string(),
        vec![3 * d, st + a.action as usize],
    ));
    v.push(("gru.weight_hh".to_string(), vec![3 * d, d]));
    v.push(("gru.bias_ih".to_string(), vec![3 * d]));
    v.push(("gru.bias_hh".to_string(), vec![3 * d]));
    for head in Head::ALL {
        if !head.present(&heads) {
            continue;
        }
        let layers = a.head_layers as usize;
        for l in 0..layers {
            let inp = if l == 0 { a.state() } else { hh };
            lin(&mut v, &std::format!("{}.fc{l}", head.prefix()), hh, inp);
        }
        let inp = if layers == 0 { a.state() } else { hh };
        lin(
            &mut v,
            &std::format!("{}.out", head.prefix()),
            head.out_rows(a),
            inp,
        );
    }
    v
}

impl ModelWriter {
    /// A writer for `arch` with the optional `heads`; weight matrices default to f32.
    pub fn new(arch: Arch, heads: Heads) -> Result<Self, WriteError> {
        arch.validate().map_err(WriteError::Arch)?;
        Ok(ModelWriter {
            arch,
            heads,
            precision: Precision::F32,
            overrides: BTreeMap::new(),
            tensors: BTreeMap::new(),
        })
    }

    /// A writer holding seeded random weights (uniform, variance `1 / fan_in`, biases in
    /// `[-0.1, 0.1]`): for tests, benchmarks and the MCU demo. Same seed, same weights.
    pub fn random(arch: Arch, heads: Heads, seed: u64) -> Result<Self, WriteError> {
        let mut w = ModelWriter::new(arch, heads)?;
        let mut rng = SplitMix(seed);
        for (name, shape) in tensor_specs(&arch, heads) {
            let n: usize = shape.iter().product();
            let bound = if shape.len() == 1 {
                0.1
            } else {
                let fan_in: usize = shape.iter().skip(1).product();
                (3.0 / fan_in as f64).sqrt() as f32
            };
            let data: Vec<f32> = (0..n).map(|_| rng.uniform() * bound).collect();
            w.insert(&name, &shape, data)?;
        }
        Ok(w)
    }

    /// Precision for every weight matrix without an override (biases are always f32).
    pub fn set_precision(&mut self, p: Precision) -> &mut Self {
        self.precision = p;
        self
    }

    /// Precision for one weight matrix, e.g. keep `enc.conv0.weight` in f32.
    pub fn set_tensor_precision(&mut self, name: &str, p: Precision) -> &mut Self {
        self.overrides.insert(name.to_string(), p);
        self
    }

    /// Adds a tensor in the PyTorch layout of `docs/tensor-names.md`.
    pub fn insert(
        &mut self,
        name: &str,
        shape: &[usize],
        data: Vec<f32>,
    ) -> Result<(), WriteError> {
        let specs = tensor_specs(&self.arch, self.heads);
        let Some((_, want)) = specs.iter().find(|(n, _)| n == name) else {
            return Err(WriteError::Unknown(name.to_string()));
        };
        if want.as_slice() != shape || data.len() != want.iter().product::<usize>() {
            return Err(WriteError::Shape(name.to_string()));
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(WriteError::NonFinite(name.to_string()));
        }
        self.tensors.insert(name.to_string(), data);
        Ok(())
    }

    /// A tensor as given (PyTorch layout), e.g. for a reference implementation.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.tensors.get(name).map(|v| v.as_slice())
    }

    /// The architecture.
    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    /// The optional heads.
    pub fn heads(&self) -> Heads {
        self.heads
    }

    /// Serialises the file (layout in `docs/model-format.md`).
    pub fn to_bytes(&self) -> Result<Vec<u8>, WriteError> {
        let specs = tensor_specs(&self.arch, self.heads);
        let mut payload: Vec<u8> = Vec::new();
        let mut entries: Vec<(String, TensorEntry<'static>)> = Vec::new();
        // The oldest version that holds every tensor (1 unless a version-2 precision is used).
        let mut version = FORMAT_VERSION;
        for (name, shape) in &specs {
            let data = self
                .tensors
                .get(name)
                .ok_or_else(|| WriteError::Missing(name.clone()))?;
            let (rows, cols, m) = self.relayout(name, shape, data);
            let p = if shape.len() == 1 {
                Precision::F32
            } else {
                self.overrides.get(name).copied().unwrap_or(self.precision)
            };
            let (bytes, sb) = encode(p, rows, cols, &m);
            debug_assert_eq!(bytes.len(), data_len(p, rows, cols));
            debug_assert_eq!(sb.len(), scale_len(p, rows, cols));
            version = version.max(p.min_version());
            let off = push_aligned(&mut payload, &bytes);
            let (soff, slen) = if sb.is_empty() {
                (0, 0)
            } else {
                (push_aligned(&mut payload, &sb), sb.len())
            };
            let u = |x: usize| u32::try_from(x).map_err(|_| WriteError::TooLarge);
            let entry = TensorEntry {
                name: "",
                rows: u(rows)?,
                cols: u(cols)?,
                precision: p,
                offset: u(off)?,
                len: u(bytes.len())?,
                scale_offset: u(soff)?,
                scale_len: u(slen)?,
            };
            entries.push((name.clone(), entry));
        }
        u32::try_from(payload.len()).map_err(|_| WriteError::TooLarge)?;
        let mut tensors = heapless::Vec::new();
        for (name, e) in &entries {
            tensors
                .push(TensorEntry { name, ..*e })
                .map_err(|_| WriteError::TooLarge)?;
        }
        let mut hbuf = vec![0u8; 1 << 16];
        // A scan-only model keeps the version-1/2 header (older runtimes read it); a model
        // that reads the map needs version 3, whose header records the inputs.
        let hlen = match ArchV1::of(&self.arch) {
            Some(arch) => postcard::to_slice(
                &HeaderV1 {
                    arch,
                    heads: self.heads,
                    tensors,
                },
                &mut hbuf,
            ),
            None => {
                version = version.max(INPUTS_VERSION);
                postcard::to_slice(
                    &Header {
                        arch: self.arch,
                        heads: self.heads,
                        tensors,
                    },
                    &mut hbuf,
                )
            }
        }
        .map_err(|_| WriteError::TooLarge)?
        .len();
        let mut out = Vec::with_capacity(PREAMBLE_LEN + hlen + ALIGN + payload.len() + 4);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&(hlen as u32).to_le_bytes());
        out.extend_from_slice(&hbuf[..hlen]);
        out.resize(out.len().div_ceil(ALIGN) * ALIGN, 0);
        out.extend_from_slice(&payload);
        let crc = crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// PyTorch layout -> runtime row-major `[rows, cols]`.
    fn relayout(&self, name: &str, shape: &[usize], data: &[f32]) -> (usize, usize, Vec<f32>) {
        match shape {
            [n] => (*n, 1, data.to_vec()),
            [out, inp, k] => {
                // [out, in, k] -> [out, k, in]: each output position reads one window.
                let mut m = vec![0.0; out * inp * k];
                for o in 0..*out {
                    for c in 0..*inp {
                        for i in 0..*k {
                            m[o * k * inp + i * inp + c] = data[(o * inp + c) * k + i];
                        }
                    }
                }
                (*out, inp * k, m)
            }
            [rows, cols] if name == "enc.fc.weight" => {
                // Columns c * L + l (channel-major flatten) -> l * C + c (channels-last).
                let c2 = self.arch.enc_channels[ENC_LAYERS - 1] as usize;
                let l2 = self.arch.enc_len_out(ENC_LAYERS - 1);
                let mut m = vec![0.0; rows * cols];
                for r in 0..*rows {
                    for c in 0..c2 {
                        for l in 0..l2 {
                            m[r * cols + l * c2 + c] = data[r * cols + c * l2 + l];
                        }
                    }
                }
                (*rows, *cols, m)
            }
            [rows, cols] => (*rows, *cols, data.to_vec()),
            _ => (0, 0, Vec::new()),
        }
    }
}

/// Encodes a row-major matrix: `(payload bytes, scale bytes)`.
fn encode(p: Precision, rows: usize, cols: usize, m: &[f32]) -> (Vec<u8>, Vec<u8>) {
    let le = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|s| s.to_le_bytes()).collect() };
    if let Some((group, f16)) = p.int4_layout() {
        return encode_int4(rows, cols, m, group, f16);
    }
    match p {
        Precision::Int8 => {
            let mut q = Vec::with_capacity(rows * cols);
            let mut scales = Vec::with_capacity(rows);
            for row in m.chunks_exact(cols) {
                let amax = row.iter().fold(0.0f32, |a, v| a.max(v.abs()));
                let s = amax / 127.0;
                let inv = if s > 0.0 { 1.0 / s } else { 0.0 };
                q.extend(
                    row.iter()
                        .map(|v| (v * inv).round().clamp(-127.0, 127.0) as i8 as u8),
                );
                scales.push(s);
            }
            (q, le(&scales))
        }
        _ => (le(m), Vec::new()),
    }
}

/// int4 in groups of `group` inputs (a multiple of 32), scales f32 or f16. With f16 scales
/// the weights are quantised against the rounded scale, so `q * scale` is what the file
/// means; scales beyond f16's range saturate (their `q` clamp to +-7).
fn encode_int4(rows: usize, cols: usize, m: &[f32], group: usize, f16: bool) -> (Vec<u8>, Vec<u8>) {
    let groups = cols.div_ceil(group);
    let mut q = Vec::with_capacity(rows * groups * group / 2);
    let mut sb = Vec::with_capacity(rows * groups * if f16 { 2 } else { 4 });
    let mut nib = vec![0u8; group];
    for row in m.chunks_exact(cols) {
        for g in 0..groups {
            let vals = &row[g * group..((g + 1) * group).min(cols)];
            let amax = vals.iter().fold(0.0f32, |a, v| a.max(v.abs()));
            let mut s = amax / 7.0;
            if f16 {
                let h = crate::half::f32_to_f16(s);
                sb.extend_from_slice(&h.to_le_bytes());
                s = crate::half::f16_to_f32(h);
            } else {
                sb.extend_from_slice(&s.to_le_bytes());
            }
            let inv = if s > 0.0 { 1.0 / s } else { 0.0 };
            nib.fill(0);
            for (n, v) in nib.iter_mut().zip(vals) {
                *n = ((v * inv).round().clamp(-7.0, 7.0) as i8 as u8) & 0x0F;
            }
            q.extend(nib.chunks_exact(2).map(|p| p[0] | (p[1] << 4)));
        }
    }
    (q, sb)
}

fn push_aligned(payload: &mut Vec<u8>, bytes: &[u8]) -> usize {
    payload.resize(payload.len().div_ceil(ALIGN) * ALIGN, 0);
    let off = payload.len();
    payload.extend_from_slice(bytes);
    off
}

/// SplitMix64: a tiny, well-known seeded generator, enough for test weights.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[-1, 1)`.
    fn uniform(&mut self) -> f32 {
        ((self.next() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// An owned byte buffer aligned to 16 bytes, as [`crate::Model::from_bytes`] needs for its
/// in-place f32 reads. Use it for files read from disk: `AlignedBytes::from(std::fs::read(p)?)`.
#[derive(Clone, Debug)]
pub struct AlignedBytes {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBytes {
    /// Copies `bytes` into an aligned buffer.
    pub fn from_slice(bytes: &[u8]) -> Self {
        let mut words = vec![0u128; bytes.len().div_ceil(16)];
        for (w, chunk) in words.iter_mut().zip(bytes.chunks(16)) {
            let mut b = [0u8; 16];
            b[..chunk.len()].copy_from_slice(chunk);
            *w = u128::from_ne_bytes(b);
        }
        AlignedBytes {
            words,
            len: bytes.len(),
        }
    }

    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        // SAFETY: `words` owns `16 * words.len() >= len` initialised bytes; u8 has alignment 1
        // and the slice borrows `self`.
        unsafe { core::slice::from_raw_parts(self.words.as_ptr().cast::<u8>(), self.len) }
    }
}

impl From<Vec<u8>> for AlignedBytes {
    fn from(v: Vec<u8>) -> Self {
        AlignedBytes::from_slice(&v)
    }
}

impl core::ops::Deref for AlignedBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.as_bytes()
    }
}

impl ModelWriter {
    /// [`ModelWriter::to_bytes`] into an aligned buffer, ready for [`crate::Model::from_bytes`].
    pub fn to_aligned(&self) -> Result<AlignedBytes, WriteError> {
        self.to_bytes().map(AlignedBytes::from)
    }
}
