//! Every kernel family this CPU runs steps every precision bit-identically with the portable
//! loops (the choice made once per `Policy`), on the paper-size network and a scan sequence:
//! integer sums are exact and f32 is summed in one order everywhere, so a model with an f32
//! layer among integer ones (what the exporter writes) steps identically too.

use vxs_runtime::{Arch, Heads, Kernels, Model, ModelWriter, Policy, Precision};

fn scans(n: usize) -> Vec<Vec<f32>> {
    let mut s = 0x2468_ace1u32;
    (0..n)
        .map(|_| {
            (0..360)
                .map(|_| {
                    s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (s >> 8) as f32 / (1u32 << 24) as f32 * 6.0
                })
                .collect()
        })
        .collect()
}

fn run(model: &Model<'_>, k: Kernels, inputs: &[Vec<f32>]) -> (Kernels, Vec<[f32; 2]>, Vec<f32>) {
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::with_kernels(model, &mut ws, k).expect("policy");
    let got = p.kernels();
    // AVX2 steps int4 layers through their tiled copy (the policy's one allocation).
    let int4 = matches!(model.precision(), Precision::Int4 | Precision::Int4G64);
    assert_eq!(p.heap_bytes() > 0, got == Kernels::Avx2 && int4, "{got:?}");
    let acts = inputs
        .iter()
        .map(|s| p.step(s, None).expect("step").normalized)
        .collect();
    (got, acts, p.deter().to_vec())
}

#[test]
fn kernels_step_like_the_portable_loops() {
    let inputs = scans(3);
    let all = [
        Kernels::Avx2,
        Kernels::Avx512Vnni,
        Kernels::Neon,
        Kernels::NeonDot,
    ];
    // PAPER, and TINY, whose convs have 4 and 8 rows (the AVX2 conv kernels' tiles of
    // eight rows whole, or not at all: the per-position fallback).
    let cases = [
        Precision::Int8,
        Precision::Int4,
        Precision::Int4G64,
        Precision::F32,
    ]
    .into_iter()
    .flat_map(|p| [(Arch::PAPER, p, false), (Arch::TINY, p, false)])
    // The exporter's default plan: int8 with the first conv in f32.
    .chain([(Arch::PAPER, Precision::Int8, true)]);
    for (arch, precision, f32_conv0) in cases {
        let mut w = ModelWriter::random(arch, Heads::NONE, 3).expect("writer");
        w.set_precision(precision);
        if f32_conv0 {
            w.set_tensor_precision("enc.conv0.weight", Precision::F32);
        }
        let bytes = w.to_aligned().expect("bytes");
        let model = Model::from_bytes(&bytes).expect("model");
        let (_, want, want_h) = run(&model, Kernels::Portable, &inputs);
        for k in all.into_iter().filter(|k| k.supported()) {
            let (got_k, acts, h) = run(&model, k, &inputs);
            assert_eq!(got_k, k);
            // Every precision, f32 included: one summation order everywhere.
            assert_eq!(acts, want, "{k:?} {precision:?} f32 conv0 {f32_conv0}");
            assert_eq!(h, want_h, "{k:?} {precision:?} f32 conv0 {f32_conv0}");
        }
    }
    // An unsupported choice falls back to the portable loops.
    let model_bytes = ModelWriter::random(Arch::TINY, Heads::NONE, 1)
        .expect("writer")
        .to_aligned()
        .expect("bytes");
    let model = Model::from_bytes(&model_bytes).expect("model");
    for k in all.into_iter().filter(|k| !k.supported()) {
        assert_eq!(run(&model, k, &inputs[..1]).0, Kernels::Portable);
    }
}
