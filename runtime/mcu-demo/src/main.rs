//! Runs the embedded DREAMer-VXS policy on a fixed sequence of scans and compares each
//! action with the one the host computed for the same model and scans.
//!
//! Prints `detail:` lines, then exactly one line
//! `mcu: steps=N max_abs_action_diff_vs_host=X instructions_per_step=Y flash_bytes=F ram_bytes=R`
//! and exits QEMU with status 0 (or prints `mcu: FAIL ...` and exits non-zero). The action
//! bound is checked by `scripts/mcu-run`, which owns the number.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use vxs_mcu_demo::{counter, f32_at, fail, hprintln, memory};
use vxs_runtime::{workspace_len, Arch, Model, Policy};

/// Built by `scripts/mcu-run` (host tool `host/`) into the git-ignored `gen/` folder.
static MODEL: &[u8] =
    vxs_runtime::include_model!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/model.vxs"));
static SCANS: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/scans.bin"));
static ACTIONS: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/actions.bin"));

const BEAMS: usize = Arch::PAPER.beams as usize;
const WS_LEN: usize = workspace_len(&Arch::PAPER);
/// The step's whole working memory, a static so `ram_bytes` counts it exactly.
static mut WORKSPACE: [f32; WS_LEN] = [0.0; WS_LEN];

#[entry]
fn main() -> ! {
    memory::paint_stack();
    let cp = cortex_m::Peripherals::take().unwrap_or_else(|| fail("peripherals"));
    counter::start(cp.SYST);

    let steps = SCANS.len() / (4 * BEAMS);
    if steps == 0 || SCANS.len() != steps * 4 * BEAMS || ACTIONS.len() != steps * 2 * 4 {
        fail("gen/scans.bin and gen/actions.bin disagree on the step count");
    }

    let (model, load_instr) = counter::measure(|| Model::from_bytes(MODEL));
    let model = model.unwrap_or_else(|_| fail("Model::from_bytes rejected the embedded model"));
    // SAFETY: main runs once and never returns; this is the only reference to WORKSPACE.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let mut policy = Policy::new(&model, ws).unwrap_or_else(|_| fail("Policy::new"));

    let mut scan = [0.0f32; BEAMS];
    let mut max_diff = 0.0f32;
    let (mut min_instr, mut max_instr) = (u64::MAX, 0u64);
    for t in 0..steps {
        for (i, v) in scan.iter_mut().enumerate() {
            *v = f32_at(SCANS, t * BEAMS + i);
        }
        let (action, n) = counter::measure(|| policy.step(&scan, None));
        let action = action.unwrap_or_else(|_| fail("Policy::step returned an error"));
        for (k, a) in action.normalized.iter().enumerate() {
            let d = (a - f32_at(ACTIONS, 2 * t + k)).abs();
            // NaN must not hide behind max().
            if d.is_nan() {
                fail("action is NaN");
            }
            max_diff = max_diff.max(d);
        }
        min_instr = min_instr.min(n);
        max_instr = max_instr.max(n);
    }

    let macs = model.macs_per_step() as u64;
    let per_mac_milli = max_instr * 1000 / macs.max(1);
    hprintln!(
        "detail: model_bytes={} macs_per_step={} instr_per_mac={}.{:03} step_instr_min={} step_instr_max={} load_instructions={} static_ram={} peak_stack={}",
        MODEL.len(),
        macs,
        per_mac_milli / 1000,
        per_mac_milli % 1000,
        min_instr,
        max_instr,
        load_instr,
        memory::static_ram_bytes(),
        memory::peak_stack_bytes()
    );
    hprintln!(
        "mcu: steps={} max_abs_action_diff_vs_host={:e} instructions_per_step={} flash_bytes={} ram_bytes={}",
        steps,
        max_diff,
        max_instr,
        memory::flash_bytes(),
        memory::ram_bytes()
    );
    vxs_mcu_demo::exit(true)
}
