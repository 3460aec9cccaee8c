//! Runs the embedded map model (`Inputs::ScanMap`: the paper network reading the scan plus
//! the runtime mapper's `unknown` and `frontier` features) on a driven sequence of scans and
//! odometry poses, and compares each action with the one the host computed.
//!
//! Two measured loops over the same scans and poses:
//!
//! 1. the mapper alone: `Mapper::update` and `Mapper::features` (what `mapper::observe`
//!    runs inside the step), on a `Mapper` over the workspace's bytes before the policy
//!    takes the workspace; each step's features are checked against the host's CRC-32;
//! 2. the policy: `Policy::step(&scan, Some(&pose))`, the whole step with its own mapper.
//!
//! Prints `detail-map:` lines, then exactly one line
//! `mcu-map: steps=N max_abs_action_diff_vs_host=X instructions_per_step=Y flash_bytes=F ram_bytes=R features_match=K`
//! and exits QEMU with status 0 (or prints `mcu: FAIL ...` and exits non-zero). The action
//! bound and the budgets are checked by `scripts/mcu-run`.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use vxs_mcu_demo::{counter, f32_at, fail, hprintln, memory, word_at};
use vxs_runtime::mapper::{Mapper, Pose2, MEM_BYTES};
use vxs_runtime::{workspace_len, Arch, Inputs, Model, Policy};

/// Built by `scripts/mcu-run` (host tool `host/`) into the git-ignored `gen/` folder.
static MODEL: &[u8] =
    vxs_runtime::include_model!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/map_model.vxs"));
static SCANS: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/map_scans.bin"));
static POSES: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/map_poses.bin"));
static ACTIONS: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/map_actions.bin"));
static FEATURES: &[u8] =
    include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/gen/map_features.bin"));

const ARCH: Arch = Arch {
    inputs: Inputs::ScanMap,
    ..Arch::PAPER
};
const BEAMS: usize = ARCH.beams as usize;
const WS_LEN: usize = workspace_len(&ARCH);
/// The step's whole working memory (mapper included), a static so `ram_bytes` counts it.
static mut WORKSPACE: [f32; WS_LEN] = [0.0; WS_LEN];
/// Per-step mapper instructions of loop 1, subtracted from loop 2's steps.
const MAX_STEPS: usize = 256;

fn load(t: usize, scan: &mut [f32; BEAMS]) -> Pose2 {
    for (i, v) in scan.iter_mut().enumerate() {
        *v = f32_at(SCANS, t * BEAMS + i);
    }
    Pose2 {
        x: f32_at(POSES, 3 * t),
        y: f32_at(POSES, 3 * t + 1),
        yaw: f32_at(POSES, 3 * t + 2),
    }
}

/// `(min, max)` accumulator.
fn widen(r: &mut (u64, u64), v: u64) {
    *r = (r.0.min(v), r.1.max(v));
}

fn per_mac(instr: u64, macs: u64) -> (u64, u64) {
    let milli = instr * 1000 / macs.max(1);
    (milli / 1000, milli % 1000)
}

/// Loop 1's figures: `(min, max)` over the steps, and totals.
struct MapperRun {
    update: (u64, u64),
    features: (u64, u64),
    both: (u64, u64),
    update_cells: (u64, u64),
    lookahead_cells: (u64, u64),
    search_blocks: (u64, u64),
    cleared_cells: u64,
    frontier_steps: usize,
    features_match: usize,
}

/// Loop 1: the mapper alone on the embedded scans and poses, in the workspace's bytes
/// (its own frame, so its buffers are not part of the policy's stack).
#[inline(never)]
fn mapper_loop(steps: usize, scan: &mut [f32; BEAMS], instr: &mut [u32; MAX_STEPS]) -> MapperRun {
    const _: () = assert!(WS_LEN * 4 >= MEM_BYTES);
    let none = (u64::MAX, 0);
    let mut r = MapperRun {
        update: none,
        features: none,
        both: none,
        update_cells: none,
        lookahead_cells: none,
        search_blocks: none,
        cleared_cells: 0,
        frontier_steps: 0,
        features_match: 0,
    };
    // SAFETY: called once, before the policy takes WORKSPACE, and the view ends with this
    // function; f32 storage is valid as bytes, and any byte pattern the mapper leaves is a
    // valid f32 (Policy::new sets the workspace up again).
    let mem = unsafe {
        core::slice::from_raw_parts_mut(core::ptr::addr_of_mut!(WORKSPACE).cast::<u8>(), MEM_BYTES)
    };
    let mut mapper = Mapper::new(mem).unwrap_or_else(|_| fail("Mapper::new"));
    let mut features = [0.0f32; 2 * BEAMS];
    let mut bytes = [0u8; 8 * BEAMS];
    for (t, slot) in instr.iter_mut().enumerate().take(steps) {
        let pose = load(t, scan);
        let ((), nu) = counter::measure(|| mapper.update(&scan[..], pose, ARCH.max_range));
        let cleared = mapper.work().cleared_cells;
        let (unknown, frontier) = features.split_at_mut(BEAMS);
        let (found, nf) = counter::measure(|| mapper.features(pose, unknown, frontier));
        let w = mapper.work();
        widen(&mut r.update, nu);
        widen(&mut r.features, nf);
        widen(&mut r.both, nu + nf);
        widen(&mut r.update_cells, u64::from(w.update_cells));
        widen(&mut r.lookahead_cells, u64::from(w.feature_cells));
        widen(&mut r.search_blocks, u64::from(w.search_blocks));
        r.cleared_cells += u64::from(cleared);
        r.frontier_steps += usize::from(found.is_some());
        *slot = (nu + nf) as u32;
        for (b, v) in bytes.chunks_exact_mut(4).zip(features.iter()) {
            b.copy_from_slice(&v.to_le_bytes());
        }
        if vxs_runtime::crc32(&bytes) == u32::from_le_bytes(word_at(FEATURES, t)) {
            r.features_match += 1;
        }
    }
    r
}

#[entry]
fn main() -> ! {
    memory::paint_stack();
    let cp = cortex_m::Peripherals::take().unwrap_or_else(|| fail("peripherals"));
    counter::start(cp.SYST);

    let steps = SCANS.len() / (4 * BEAMS);
    if steps == 0
        || steps > MAX_STEPS
        || SCANS.len() != steps * 4 * BEAMS
        || POSES.len() != steps * 3 * 4
        || ACTIONS.len() != steps * 2 * 4
        || FEATURES.len() != steps * 4
    {
        fail("gen/map_*.bin disagree on the step count (or more than 256 steps)");
    }
    let mut scan = [0.0f32; BEAMS];

    // 1. The mapper alone, in the workspace's first MEM_BYTES bytes; then the stack is
    // painted again so the policy's peak is measured on its own.
    let mut mapper_instr = [0u32; MAX_STEPS];
    let m = mapper_loop(steps, &mut scan, &mut mapper_instr);
    let mapper_stack = memory::peak_stack_bytes();
    memory::paint_stack();

    // 2. The policy, mapper inside.
    let (model, load_instr) = counter::measure(|| Model::from_bytes(MODEL));
    let model = model.unwrap_or_else(|_| fail("Model::from_bytes rejected the map model"));
    if model.arch().inputs != Inputs::ScanMap {
        fail("gen/map_model.vxs does not read the map");
    }
    // SAFETY: main runs once and never returns; mapper_loop's view has ended, so this is the
    // only reference to WORKSPACE.
    let ws = unsafe { &mut *core::ptr::addr_of_mut!(WORKSPACE) };
    let mut policy = Policy::new(&model, ws).unwrap_or_else(|_| fail("Policy::new"));
    let mut max_diff = 0.0f32;
    let (mut step_r, mut net_r) = ((u64::MAX, 0), (u64::MAX, 0));
    for t in 0..steps {
        let pose = load(t, &mut scan);
        let (action, n) = counter::measure(|| policy.step(&scan, Some(&pose)));
        let action = action.unwrap_or_else(|_| fail("Policy::step returned an error"));
        for (k, a) in action.normalized.iter().enumerate() {
            let d = (a - f32_at(ACTIONS, 2 * t + k)).abs();
            // NaN must not hide behind max().
            if d.is_nan() {
                fail("action is NaN");
            }
            max_diff = max_diff.max(d);
        }
        widen(&mut step_r, n);
        widen(&mut net_r, n.saturating_sub(u64::from(mapper_instr[t])));
    }

    let policy_stack = memory::peak_stack_bytes();
    let peak_stack = policy_stack.max(mapper_stack);
    let macs = model.macs_per_step() as u64;
    let (pi, pf) = per_mac(step_r.1, macs);
    let (ni, nf) = per_mac(net_r.1, macs);
    hprintln!(
        "detail-map: model_bytes={} macs_per_step={} instr_per_mac={}.{:03} step_instr_min={} step_instr_max={} load_instructions={} static_ram={} peak_stack={} mapper_loop_stack={}",
        MODEL.len(),
        macs,
        pi,
        pf,
        step_r.0,
        step_r.1,
        load_instr,
        memory::static_ram_bytes(),
        policy_stack,
        mapper_stack
    );
    hprintln!(
        "detail-map: mapper_instr_min={} mapper_instr_max={} update_instr_min={} update_instr_max={} features_instr_min={} features_instr_max={} network_instr_min={} network_instr_max={} network_instr_per_mac={}.{:03}",
        m.both.0,
        m.both.1,
        m.update.0,
        m.update.1,
        m.features.0,
        m.features.1,
        net_r.0,
        net_r.1,
        ni,
        nf
    );
    hprintln!(
        "detail-map: update_cells_min={} update_cells_max={} lookahead_cells_min={} lookahead_cells_max={} search_blocks_min={} search_blocks_max={} cleared_cells={} frontier_steps={}",
        m.update_cells.0,
        m.update_cells.1,
        m.lookahead_cells.0,
        m.lookahead_cells.1,
        m.search_blocks.0,
        m.search_blocks.1,
        m.cleared_cells,
        m.frontier_steps
    );
    hprintln!(
        "mcu-map: steps={} max_abs_action_diff_vs_host={:e} instructions_per_step={} flash_bytes={} ram_bytes={} features_match={}",
        steps,
        max_diff,
        step_r.1,
        memory::flash_bytes(),
        memory::static_ram_bytes() + peak_stack,
        m.features_match
    );
    vxs_mcu_demo::exit(true)
}
