//! `vxs-export inspect`: a model file's header, architecture, tensor table and checksum.

use crate::error::ExportError;
use crate::memory::McuEstimate;
use crate::plan::precision_name;
use std::fmt::Write as _;
use vxs_runtime::format::{decode_header, MAGIC, PREAMBLE_LEN};
use vxs_runtime::{crc32, AlignedBytes, Model};

/// What `inspect` found in a file that the runtime accepts.
#[derive(Clone, Debug)]
pub struct Inspection {
    /// The human-readable report.
    pub text: String,
    /// The file's header (architecture, heads, tensor table with borrowed names copied).
    pub tensors: Vec<(String, u32, u32, vxs_runtime::Precision, u32, u32)>,
    /// The CRC-32 stored in the file (equal to the computed one).
    pub crc: u32,
}

/// Checks `bytes` with the runtime's loader (which verifies magic, version, CRC, header and
/// every tensor) and describes it. A file the runtime rejects is an error naming the reason,
/// with the stored and computed CRC when that is the reason.
pub fn inspect(bytes: &[u8]) -> Result<Inspection, ExportError> {
    let aligned = AlignedBytes::from_slice(bytes);
    let model = Model::from_bytes(&aligned).map_err(|err| {
        let what = if bytes.len() >= 4 && err == vxs_runtime::Error::Crc {
            let n = bytes.len() - 4;
            let stored = u32::from_le_bytes([bytes[n], bytes[n + 1], bytes[n + 2], bytes[n + 3]]);
            format!(
                "CRC-32 mismatch (stored {stored:08x}, computed {:08x})",
                crc32(&bytes[..n])
            )
        } else {
            "model file".to_string()
        };
        ExportError::Model { what, err }
    })?;
    // The loader accepted it, so the preamble and header decode; read the table for display.
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    let hlen = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    let (header, _) =
        decode_header(version, &bytes[PREAMBLE_LEN..PREAMBLE_LEN + hlen]).map_err(|err| {
            ExportError::Model {
                what: "header".into(),
                err,
            }
        })?;
    let n = bytes.len() - 4;
    let crc = u32::from_le_bytes([bytes[n], bytes[n + 1], bytes[n + 2], bytes[n + 3]]);
    let a = header.arch;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "magic {} version {version}, {} bytes, header {hlen} bytes",
        String::from_utf8_lossy(&MAGIC),
        bytes.len()
    );
    let _ = writeln!(s, "CRC-32 {crc:08x}: ok (matches the contents)");
    let _ = writeln!(
        s,
        "arch: beams {}, enc channels {:?} kernels {:?} strides {:?}, embed {}, deter {}, stoch {}, latent hidden {}, head hidden {} x {} layers, action {}",
        a.beams, a.enc_channels, a.enc_kernels, a.enc_strides, a.embed, a.deter, a.stoch,
        a.latent_hidden, a.head_hidden, a.head_layers, a.action
    );
    let _ = writeln!(
        s,
        "      latent min std {}, actor min std {}, max range {} m, v_max {} m/s, w_max {} rad/s, inputs {:?} ({} channels{})",
        a.latent_min_std, a.actor_min_std, a.max_range, a.v_max, a.w_max, a.inputs,
        a.inputs.channels(),
        if a.inputs.needs_pose() { ", needs the odometry pose" } else { "" }
    );
    let h = header.heads;
    let _ = writeln!(
        s,
        "heads: prior {}, reward {}, cont {}",
        h.prior, h.reward, h.cont
    );
    let _ = writeln!(
        s,
        "| tensor | rows x cols | precision | bytes | scale bytes |\n|---|---|---|---|---|"
    );
    let mut tensors = Vec::new();
    let mut by_prec = [0usize; 3];
    for t in &header.tensors {
        let _ = writeln!(
            s,
            "| {} | {} x {} | {} | {} | {} |",
            t.name,
            t.rows,
            t.cols,
            precision_name(t.precision),
            t.len,
            t.scale_len
        );
        let k = match t.precision {
            vxs_runtime::Precision::F32 => 0,
            vxs_runtime::Precision::Int8 => 1,
            _ => 2,
        };
        by_prec[k] += (t.rows * t.cols) as usize;
        tensors.push((
            t.name.to_string(),
            t.rows,
            t.cols,
            t.precision,
            t.len,
            t.scale_len,
        ));
    }
    let _ = writeln!(
        s,
        "values by precision: f32 {}, int8 {}, int4 {}",
        by_prec[0], by_prec[1], by_prec[2]
    );
    let est = McuEstimate::new(&model, bytes.len());
    let _ = writeln!(
        s,
        "step: {} MACs, {} weight bytes read; workspace {} f32 ({} bytes)",
        model.macs_per_step(),
        model.weight_bytes_per_step(),
        model.workspace_len(),
        est.workspace_bytes
    );
    let _ = write!(s, "{}", mcu_lines(&est));
    Ok(Inspection {
        text: s,
        tensors,
        crc,
    })
}

/// The MCU estimate as report lines.
pub fn mcu_lines(e: &McuEstimate) -> String {
    format!(
        "MCU estimate (Cortex-M7, docs/mcu.md figures): flash {} B (model {} + firmware {}), RAM {} B (workspace {} + stack {}); {} a 2 MiB flash / 1 MiB RAM part; ~{:.1} M instructions per step, ~{:.1} ms at 480 MHz\n",
        e.flash_bytes,
        e.model_bytes,
        crate::memory::CODE_FLASH,
        e.ram_bytes,
        e.workspace_bytes,
        crate::memory::STACK_RAM,
        if e.fits() { "fits" } else { "does NOT fit" },
        e.instructions / 1e6,
        e.step_ms()
    )
}
