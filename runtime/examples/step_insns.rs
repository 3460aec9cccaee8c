//! Steps the paper-size policy (no optional heads, seed 7) a given number of times with the
//! given kernels, so an instruction-counting emulator can attribute instructions to steps:
//! the count with `steps = n` minus the count with `steps = 0`, over `n`, is the
//! instructions of one step (`scripts/aarch64-insns` runs it under qemu-aarch64).
//!
//! `cargo run -p vxs-runtime --example step_insns -- <f32|int8|int4|int4g64> <kernels> <steps>`
//! with `<kernels>` one of `portable`, `neon`, `neondot`, `avx2`, `avx512vnni`. Fails if the
//! CPU cannot run the kernels asked for. Prints
//! `step_insns: precision=P kernels=K steps=N macs_per_step=M`.

use vxs_runtime::{Arch, Heads, Kernels, Model, ModelWriter, Policy, Precision};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [p, k, n] = args.as_slice() else {
        return Err("usage: step_insns <precision> <kernels> <steps>".into());
    };
    let precision = match p.as_str() {
        "f32" => Precision::F32,
        "int8" => Precision::Int8,
        "int4" => Precision::Int4,
        "int4g64" => Precision::Int4G64,
        _ => return Err(format!("unknown precision {p}")),
    };
    let kernels = match k.as_str() {
        "portable" => Kernels::Portable,
        "neon" => Kernels::Neon,
        "neondot" => Kernels::NeonDot,
        "avx2" => Kernels::Avx2,
        "avx512vnni" => Kernels::Avx512Vnni,
        _ => return Err(format!("unknown kernels {k}")),
    };
    let steps: usize = n.parse().map_err(|e| format!("steps: {e}"))?;
    if !kernels.supported() {
        return Err(format!("this CPU cannot run the {kernels:?} kernels"));
    }
    let mut w = ModelWriter::random(Arch::PAPER, Heads::NONE, 7).map_err(|e| format!("{e:?}"))?;
    w.set_precision(precision);
    let bytes = w.to_aligned().map_err(|e| format!("{e:?}"))?;
    let model = Model::from_bytes(&bytes).map_err(|e| format!("{e:?}"))?;
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut policy =
        Policy::with_kernels(&model, &mut ws, kernels).map_err(|e| format!("{e:?}"))?;
    let mut s = 0x1234_5678u32;
    let scan: Vec<f32> = (0..360)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 24) as f32 * 6.0
        })
        .collect();
    let mut sum = 0.0f32;
    for _ in 0..steps {
        let a = policy.step(&scan, None).map_err(|e| format!("{e:?}"))?;
        sum += a.normalized[0];
    }
    println!(
        "step_insns: precision={p} kernels={k} steps={steps} macs_per_step={} action_sum={sum}",
        model.macs_per_step()
    );
    Ok(())
}
