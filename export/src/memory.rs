//! Flash, RAM and time estimates for a Cortex-M7 class MCU, from figures measured on the
//! emulated Cortex-M7 (docs/mcu.md): the firmware besides the model takes up to ~72 KB of
//! flash, the step's peak stack is ~15 KB, and the paper-size step runs 1.816 instructions
//! per MAC in int8, 1.836 in int4 (groups of 32) and 1.774 in int4g64 (`scripts/mcu-run`,
//! QEMU icount). f32 was not run on the MCU as a whole model; its figure is the runtime's f32
//! kernel's 1.59 instructions per MAC on a 256 x 290 layer. Models that read the robot's map
//! add the mapper's work (at most 1.11 M instructions per step on the demo drive; its
//! bound is ~7.3 M, docs/mapper.md), and small networks run more instructions per MAC than
//! the paper's (the shipped explorer measured 2.39 for its network), so the estimate is a
//! lower bound for them.

use vxs_runtime::{Model, Precision};

/// Flash taken by the firmware besides the model (code, constants; docs/mcu.md).
pub const CODE_FLASH: usize = 72 * 1024;
/// Peak stack of a step plus the `Model` struct (docs/mcu.md: 15,212 B measured).
pub const STACK_RAM: usize = 16 * 1024;
/// The flash of a typical 480 MHz Cortex-M7 part (STM32H743: 2 MiB).
pub const PART_FLASH: usize = 2 * 1024 * 1024;
/// The RAM of such a part (1 MiB).
pub const PART_RAM: usize = 1024 * 1024;
/// Clock of such a part, Hz.
pub const PART_CLOCK: f64 = 480e6;
/// The mapper's instructions per step, largest measured on the MCU demo's drive through a
/// room and a corridor (docs/mcu.md, "The map model").
pub const MAPPER_INSTRUCTIONS: f64 = 1.11e6;

/// What a model needs on an MCU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McuEstimate {
    /// The model file (stays in flash, read in place).
    pub model_bytes: usize,
    /// Model plus firmware.
    pub flash_bytes: usize,
    /// Workspace (`workspace_len` f32).
    pub workspace_bytes: usize,
    /// Workspace plus stack.
    pub ram_bytes: usize,
    /// Multiply-accumulates per policy step.
    pub macs: usize,
    /// Estimated instructions per step (measured instructions per MAC times MACs, plus the
    /// mapper's for models that read the map).
    pub instructions: f64,
}

impl McuEstimate {
    /// The estimate for a loaded model whose file is `file_len` bytes.
    pub fn new(model: &Model<'_>, file_len: usize) -> Self {
        let ipm = match model.precision() {
            Precision::Int8 => 1.816,
            Precision::Int4 => 1.836,
            Precision::Int4G64 => 1.774,
            _ => 1.59,
        };
        let mapper = if model.arch().inputs.needs_pose() {
            MAPPER_INSTRUCTIONS
        } else {
            0.0
        };
        let macs = model.macs_per_step();
        let ws = model.workspace_len() * 4;
        Self {
            model_bytes: file_len,
            flash_bytes: file_len + CODE_FLASH,
            workspace_bytes: ws,
            ram_bytes: ws + STACK_RAM,
            macs,
            instructions: macs as f64 * ipm + mapper,
        }
    }

    /// Milliseconds per step at [`PART_CLOCK`] and one instruction per cycle.
    pub fn step_ms(&self) -> f64 {
        self.instructions / PART_CLOCK * 1e3
    }

    /// Does it fit a 2 MiB flash / 1 MiB RAM part?
    pub fn fits(&self) -> bool {
        self.flash_bytes <= PART_FLASH && self.ram_bytes <= PART_RAM
    }
}
