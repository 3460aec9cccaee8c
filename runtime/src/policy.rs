//! The deployed policy: one step per scan, recurrent state owned between steps.

use crate::activation::{sigmoid, softplus, tanh};
use crate::conv::{wrap_pad, Conv};
use crate::error::Error;
use crate::kernels::{Choice, Kernels};
use crate::layout::Layout;
use crate::mapper::{Mapper, Pose2};
use crate::mlp::{prefix, prefix_mut};
use crate::model::Model;
use crate::scan::{observe, LaserScan};
use crate::scratch::QScratch;

/// A command for the robot, plus the network's normalised action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Action {
    /// Linear velocity in m/s, `(a0 + 1) / 2 * v_max`, in `[0, v_max]`.
    pub v: f32,
    /// Angular velocity in rad/s, `a1 * w_max`, in `[-w_max, w_max]`.
    pub w: f32,
    /// The actor's `tanh` output in `[-1, 1]^2` (what the GRU reads).
    pub normalized: [f32; 2],
}

/// A step's action plus the optional outputs the file's heads allow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// The command.
    pub action: Action,
    /// `KL(q(z | h, e) || p(z | h))` in nats (needs the prior head): how unexpected the scan was.
    pub surprise: Option<f32>,
    /// Predicted reward of the current state `[h; z]` (needs the reward head).
    pub reward: Option<f32>,
    /// Predicted continue probability of the current state (needs the continue head).
    pub cont: Option<f32>,
}

/// One step of an imagined roll-out (prior means, actor means, no sampling).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Imagined {
    /// Predicted reward of the imagined state.
    pub reward: f32,
    /// Predicted probability that the episode continues (no collision) in that state.
    pub cont: f32,
    /// The normalised action the policy would take there.
    pub action: [f32; 2],
}

/// Runs a [`Model`] step by step; owns the recurrent state `h` inside the caller's workspace.
///
/// Every buffer is carved out of the workspace once in [`Policy::new`]; a step allocates
/// nothing and does the same kernel work whatever the scan holds.
pub struct Policy<'a> {
    model: &'a Model<'a>,
    h: &'a mut [f32],
    z: &'a mut [f32],
    ih: &'a mut [f32],
    iz: &'a mut [f32],
    pad0: &'a mut [f32],
    pad1: &'a mut [f32],
    pad2: &'a mut [f32],
    flat: &'a mut [f32],
    e: &'a mut [f32],
    cat: &'a mut [f32],
    hid_a: &'a mut [f32],
    hid_b: &'a mut [f32],
    out: &'a mut [f32],
    post: &'a mut [f32],
    prior: &'a mut [f32],
    gi: &'a mut [f32],
    gh: &'a mut [f32],
    qs: QScratch<'a>,
    /// Map models: the robot's map, its features `[unknown; frontier]` and a resampled scan.
    map: Option<Mapper<&'a mut [u8]>>,
    feat: &'a mut [f32],
    scan: &'a mut [f32],
    /// Shielded models: the scan channel the shield reads.
    shield: &'a mut [f32],
    macs: u64,
}

fn take<'a>(rest: &mut &'a mut [f32], n: usize) -> Result<&'a mut [f32], Error> {
    let all = core::mem::take(rest);
    let (head, tail) = all
        .split_at_mut_checked(n)
        .ok_or(Error::WorkspaceTooSmall)?;
    *rest = tail;
    Ok(head)
}

impl<'a> Policy<'a> {
    /// Splits `workspace` (at least [`Model::workspace_len`] values) into the step's buffers
    /// and starts an episode (`h = 0`). The kernels are the fastest this CPU runs
    /// ([`Kernels::detect`]), chosen here once for every step (see
    /// [`Policy::heap_bytes`] for the one allocation a choice can make).
    pub fn new(model: &'a Model<'a>, workspace: &'a mut [f32]) -> Result<Self, Error> {
        Self::with_kernels(model, workspace, Kernels::detect())
    }

    /// [`Policy::new`] with the given kernels, or [`Kernels::Portable`] if this CPU cannot
    /// run them (see [`Policy::kernels`]). Every precision steps bit-identically with every
    /// choice.
    pub fn with_kernels(
        model: &'a Model<'a>,
        workspace: &'a mut [f32],
        kernels: Kernels,
    ) -> Result<Self, Error> {
        Self::build(model, workspace, kernels, true)
    }

    /// [`Policy::with_kernels`] for callers that own all memory (the C API): this policy
    /// never touches the heap, not even when it is created, so [`Policy::heap_bytes`] is
    /// 0 and nothing needs dropping. The one difference in speed: on [`Kernels::Avx2`],
    /// int4 layers run the row-major AVX2 kernel instead of a tiled copy (about 1.2x
    /// slower than int8 there, instead of faster). The same bits either way.
    pub fn without_heap(
        model: &'a Model<'a>,
        workspace: &'a mut [f32],
        kernels: Kernels,
    ) -> Result<Self, Error> {
        Self::build(model, workspace, kernels, false)
    }

    /// The policy over `workspace` for `kernels`; `tile`: whether a policy on
    /// [`Kernels::Avx2`] copies its int4 layers into tiles.
    fn build(
        model: &'a Model<'a>,
        workspace: &'a mut [f32],
        kernels: Kernels,
        tile: bool,
    ) -> Result<Self, Error> {
        let k = Choice::new(kernels);
        let l = Layout::new(model.arch());
        if workspace.len() < l.total {
            return Err(Error::WorkspaceTooSmall);
        }
        let mut rest = workspace;
        let r = &mut rest;
        let h = take(r, l.deter)?;
        let z = take(r, l.stoch)?;
        let ih = take(r, l.deter)?;
        let iz = take(r, l.stoch)?;
        let pad0 = take(r, l.padded[0])?;
        let pad1 = take(r, l.padded[1])?;
        let pad2 = take(r, l.padded[2])?;
        let flat = take(r, l.flat)?;
        let e = take(r, l.embed)?;
        let cat = take(r, l.cat)?;
        let hid_a = take(r, l.hidden)?;
        let hid_b = take(r, l.hidden)?;
        let out = take(r, l.out)?;
        let post = take(r, 2 * l.stoch)?;
        let prior = take(r, 2 * l.stoch)?;
        let gi = take(r, l.gate)?;
        let gh = take(r, l.gate)?;
        let qf = take(r, l.q_slots)?;
        // SAFETY: `qf` is an exclusive borrow of `q_slots` f32 values, i.e. `4 * q_slots`
        // bytes; i8 has alignment 1 and every bit pattern is valid in both directions, and
        // the new slice takes over the exclusive borrow for the same lifetime.
        let q = unsafe { core::slice::from_raw_parts_mut(qf.as_mut_ptr().cast::<i8>(), l.q_len) };
        let pf = take(r, l.p_slots)?;
        // SAFETY: f32 and u32 have the same size and alignment, every bit pattern is valid
        // for both, and the exclusive borrow moves to the new slice.
        let pw =
            unsafe { core::slice::from_raw_parts_mut(pf.as_mut_ptr().cast::<u32>(), pf.len()) };
        #[allow(unused_mut)]
        let mut qs = QScratch::new(k, q, pw);
        #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
        let _ = tile;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if tile && k.get() == Kernels::Avx2 {
            qs.tiles = crate::tiled_i4::Tiles::new(model.linears().filter_map(|l| l.tiled()));
        }
        let beams = model.arch().beams as usize;
        let (feat, scan) = take(r, l.map_obs)?.split_at_mut(l.map_obs.min(2 * beams));
        let map = if l.map_slots > 0 {
            let mf = take(r, l.map_slots)?;
            // SAFETY: `mf` is an exclusive borrow of `map_slots` f32 values, at least
            // `MEM_BYTES` bytes; u8 has alignment 1 and every bit pattern is valid in both
            // directions, and the new slice takes over the exclusive borrow.
            let mb = unsafe {
                core::slice::from_raw_parts_mut(mf.as_mut_ptr().cast::<u8>(), mf.len() * 4)
            };
            Some(Mapper::new(mb)?)
        } else {
            None
        };
        let shield = take(r, l.shield)?;
        let mut p = Policy {
            model,
            h,
            z,
            ih,
            iz,
            pad0,
            pad1,
            pad2,
            flat,
            e,
            cat,
            hid_a,
            hid_b,
            out,
            post,
            prior,
            gi,
            gh,
            qs,
            map,
            feat,
            scan,
            shield,
            macs: 0,
        };
        p.reset();
        Ok(p)
    }

    /// Starts a new episode: `h = 0`, `z = 0`, and an empty map (a new odom frame).
    pub fn reset(&mut self) {
        self.h.fill(0.0);
        self.z.fill(0.0);
        if let Some(m) = self.map.as_mut() {
            m.reset();
        }
    }

    /// The robot's map (models that read it, [`crate::arch::Inputs::ScanMap`]).
    pub fn map(&self) -> Option<&Mapper<&'a mut [u8]>> {
        self.map.as_ref()
    }

    /// The kernels this policy's steps run.
    pub fn kernels(&self) -> Kernels {
        self.qs.k.get()
    }

    /// Bytes this policy holds on the heap: with [`Kernels::Avx2`] (x86-64, `std`), a copy
    /// of the model's int4 layers in the layout that kernel reads fastest (made here once;
    /// about the int4 weights' size plus f32 scales); else 0. Steps never allocate.
    pub fn heap_bytes(&self) -> usize {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        return self.qs.tiles.bytes();
        #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
        0
    }

    /// The model this policy runs.
    pub fn model(&self) -> &'a Model<'a> {
        self.model
    }

    /// One control step on `arch.beams` ranges in metres (beam `i` at `i * 360 / beams`
    /// degrees, counter-clockwise from the heading) seen from the odometry pose `pose`
    /// (odom frame, REP 105). Any range is accepted (NaN, infinities, negatives); a wrong
    /// length is an error. A model that reads the map needs the pose
    /// ([`Error::PoseRequired`]); a scan-only model ignores it. A non-finite pose adds
    /// nothing to the map.
    pub fn step(&mut self, scan: &[f32], pose: Option<&Pose2>) -> Result<Action, Error> {
        self.load_beams(scan, pose)?;
        self.run(false).map(|r| r.action)
    }

    /// [`Policy::step`] on a LaserScan, resampled first (see [`LaserScan::resample`]).
    pub fn step_laser(
        &mut self,
        scan: &LaserScan<'_>,
        pose: Option<&Pose2>,
    ) -> Result<Action, Error> {
        self.load_laser(scan, pose)?;
        self.run(false).map(|r| r.action)
    }

    /// [`Policy::step`] plus surprise, predicted reward and continue probability, each
    /// computed when the file has the head it needs.
    pub fn step_report(&mut self, scan: &[f32], pose: Option<&Pose2>) -> Result<StepReport, Error> {
        self.load_beams(scan, pose)?;
        self.run(true)
    }

    /// The recurrent state `h` that the next step starts from.
    pub fn deter(&self) -> &[f32] {
        self.h
    }

    /// The last step's posterior mean `z` (zeros after [`Policy::reset`]).
    pub fn latent(&self) -> &[f32] {
        self.z
    }

    /// The last step's observation embedding `e` (for checking an export against the float
    /// model layer by layer; stale after [`Policy::reset`]).
    pub fn embedding(&self) -> &[f32] {
        self.e
    }

    /// The last step's posterior mean and standard deviation.
    pub fn posterior(&self) -> (&[f32], &[f32]) {
        self.post.split_at(self.z.len().min(self.post.len()))
    }

    /// The last [`Policy::step_report`]'s prior mean and standard deviation (needs the prior).
    pub fn prior(&self) -> Option<(&[f32], &[f32])> {
        self.model
            .prior
            .as_ref()
            .map(|_| self.prior.split_at(self.z.len().min(self.prior.len())))
    }

    /// Multiply-accumulates executed by all kernels since this policy was created.
    /// Lets tests check that the work per step does not depend on the scan.
    pub fn macs_executed(&self) -> u64 {
        self.macs
    }

    /// Imagines `out.len()` steps ahead of the current state under the policy's own actions,
    /// with prior means for `z` and no sampling; the recurrent state is left untouched.
    /// Needs the prior, reward and continue heads ([`Error::MissingHead`] otherwise).
    pub fn imagine(&mut self, out: &mut [Imagined]) -> Result<(), Error> {
        let m = self.model;
        let (Some(prior), Some(reward), Some(cont)) = (&m.prior, &m.reward, &m.cont) else {
            return Err(Error::MissingHead);
        };
        let st = self.z.len();
        let d = self.h.len();
        self.ih.copy_from_slice(self.h);
        let mut macs = 0;
        for step in out.iter_mut() {
            // z = prior mean(h).
            macs += prior[0].forward(self.ih, prefix_mut(self.hid_a, prior[0].rows), &mut self.qs);
            self.qs.elu(prefix_mut(self.hid_a, prior[0].rows));
            macs += prior[1].forward(
                prefix(self.hid_a, prior[1].cols),
                prefix_mut(self.prior, 2 * st),
                &mut self.qs,
            );
            self.iz.copy_from_slice(prefix(self.prior, st));
            // s = [h; z] -> reward, continue, actor.
            let s = prefix_mut(self.cat, d + st);
            concat(s, self.ih, self.iz);
            macs += reward.forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
            step.reward = self.out.first().copied().unwrap_or(0.0);
            macs += cont.forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
            step.cont = sigmoid(self.out.first().copied().unwrap_or(0.0));
            macs += m
                .actor
                .forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
            let a = [tanh(get(self.out, 0)), tanh(get(self.out, 1))];
            step.action = a;
            // h <- GRU(h, [z; a]).
            let x = prefix_mut(self.cat, st + 2);
            concat(x, self.iz, &a);
            macs += crate::gru::gru_step(
                &m.gru_ih,
                &m.gru_hh,
                self.ih,
                x,
                self.gi,
                self.gh,
                &mut self.qs,
            );
        }
        self.macs += macs as u64;
        Ok(())
    }

    fn load_beams(&mut self, scan: &[f32], pose: Option<&Pose2>) -> Result<(), Error> {
        let arch = self.model.arch();
        if scan.len() != arch.beams as usize {
            return Err(Error::ScanLength);
        }
        let max = arch.max_range;
        let pad = Conv::pad(arch.enc_kernels[0] as usize);
        let Some(map) = self.map.as_mut() else {
            for (o, &r) in self.pad0.iter_mut().skip(pad).zip(scan) {
                *o = observe(r, max);
            }
            return Ok(());
        };
        let pose = pose.ok_or(Error::PoseRequired)?;
        crate::mapper::observe(map, scan, *pose, max, self.feat);
        // Channels-last input of the first convolution: [scan, unknown, frontier] per beam.
        let (unknown, frontier) = self.feat.split_at(scan.len().min(self.feat.len()));
        let rows = self.pad0.chunks_exact_mut(3).skip(pad);
        for (((o, &r), &u), &f) in rows.zip(scan).zip(unknown).zip(frontier) {
            o.copy_from_slice(&[observe(r, max), u, f]);
        }
        Ok(())
    }

    fn load_laser(&mut self, scan: &LaserScan<'_>, pose: Option<&Pose2>) -> Result<(), Error> {
        let arch = self.model.arch();
        let beams = arch.beams as usize;
        if self.map.is_some() {
            // Resample into the scan buffer (metres, as the mapper needs), then step on it.
            let buf = core::mem::take(&mut self.scan);
            let r = match buf.get_mut(..beams) {
                Some(b) => scan.resample(b).and_then(|()| self.load_beams(b, pose)),
                None => Err(Error::WorkspaceTooSmall),
            };
            self.scan = buf;
            return r;
        }
        let max = arch.max_range;
        let pad = Conv::pad(arch.enc_kernels[0] as usize);
        let mid = self
            .pad0
            .get_mut(pad..pad + beams)
            .ok_or(Error::WorkspaceTooSmall)?;
        scan.resample(mid)?;
        for o in mid.iter_mut() {
            *o = observe(*o, max);
        }
        Ok(())
    }

    /// The step proper, on the observation already in `pad0`'s middle.
    fn run(&mut self, report: bool) -> Result<StepReport, Error> {
        let m = self.model;
        let arch = m.arch();
        let st = self.z.len();
        let d = self.h.len();
        let mut macs = 0;

        // Encoder: three circular convs (channels-last), each followed by ELU.
        let bufs: [&mut [f32]; 3] = [&mut *self.pad1, &mut *self.pad2, &mut *self.flat];
        let mut input: &mut [f32] = self.pad0;
        for (conv, next) in m.convs.iter().zip(bufs) {
            let pad = Conv::pad(conv.kernel);
            wrap_pad(input, conv.len_in, conv.c_in, pad);
            // The next buffer is padded for the next conv (none after the last).
            let n = conv.len_out * conv.lin.rows;
            let start = next.len().saturating_sub(n) / 2;
            let y = next
                .get_mut(start..start + n)
                .ok_or(Error::WorkspaceTooSmall)?;
            macs += conv.forward(input, y, &mut self.qs);
            self.qs.elu(y);
            input = next;
        }
        macs += m.enc_fc.forward(self.flat, self.e, &mut self.qs);
        self.qs.elu(self.e);

        // Posterior mean from [h; e].
        let he = prefix_mut(self.cat, d + self.e.len());
        concat(he, self.h, self.e);
        let [p0, p1] = &m.post;
        let hid = prefix_mut(self.hid_a, p0.rows);
        macs += p0.forward(he, hid, &mut self.qs);
        self.qs.elu(hid);
        macs += p1.forward(hid, self.post, &mut self.qs);
        std_from_pre(self.post, st, arch.latent_min_std);
        self.z.copy_from_slice(prefix(self.post, st));

        // Actor mean on s = [h; z].
        let s = prefix_mut(self.cat, d + st);
        concat(s, self.h, self.z);
        macs += m
            .actor
            .forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
        let mut a = [tanh(get(self.out, 0)), tanh(get(self.out, 1))];
        if arch.shield {
            a = shielded(arch, self.pad0, self.shield, a);
        }

        let mut rep = StepReport {
            action: Action {
                v: (a[0] + 1.0) * 0.5 * arch.v_max,
                w: a[1] * arch.w_max,
                normalized: a,
            },
            surprise: None,
            reward: None,
            cont: None,
        };
        if report {
            if let Some([q0, q1]) = &m.prior {
                let hid = prefix_mut(self.hid_a, q0.rows);
                macs += q0.forward(self.h, hid, &mut self.qs);
                self.qs.elu(hid);
                macs += q1.forward(hid, self.prior, &mut self.qs);
                std_from_pre(self.prior, st, arch.latent_min_std);
                rep.surprise = Some(kl(self.post, self.prior, st));
            }
            if let Some(r) = &m.reward {
                macs += r.forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
                rep.reward = Some(get(self.out, 0));
            }
            if let Some(c) = &m.cont {
                macs += c.forward(s, self.hid_a, self.hid_b, self.out, &mut self.qs);
                rep.cont = Some(sigmoid(get(self.out, 0)));
            }
        }

        // h <- GRU(h, [z; a]).
        let x = prefix_mut(self.cat, st + 2);
        concat(x, self.z, &a);
        macs += crate::gru::gru_step(
            &m.gru_ih,
            &m.gru_hh,
            self.h,
            x,
            self.gi,
            self.gh,
            &mut self.qs,
        );
        self.macs += macs as u64;

        let finite = a.iter().all(|v| v.is_finite()) && self.h.iter().all(|v| v.is_finite());
        if !finite {
            self.reset();
            return Err(Error::NonFiniteOutput);
        }
        Ok(rep)
    }
}

/// `a` with the shield's speed cap, from the scan channel of `pad0` (the first conv's
/// channels-last input) gathered into `buf` (`beams` values).
fn shielded(arch: &crate::Arch, pad0: &[f32], buf: &mut [f32], a: [f32; 2]) -> [f32; 2] {
    let c = arch.inputs.channels();
    let beams = arch.beams as usize;
    let pad = Conv::pad(arch.enc_kernels[0] as usize);
    for (o, row) in buf.iter_mut().zip(pad0.chunks_exact(c).skip(pad)) {
        *o = row.first().copied().unwrap_or(0.0);
    }
    match buf.get(..beams) {
        Some(scan) => crate::shield::apply(scan, a, arch),
        // `Policy::new` carved `beams` values for a shielded model.
        None => [-1.0, a[1]],
    }
}

fn get(s: &[f32], i: usize) -> f32 {
    s.get(i).copied().unwrap_or(0.0)
}

fn concat(dst: &mut [f32], a: &[f32], b: &[f32]) {
    for (d, &v) in dst.iter_mut().zip(a.iter().chain(b)) {
        *d = v;
    }
}

/// Turns `[mean; pre]` into `[mean; softplus(pre) + min_std]` in place.
fn std_from_pre(stats: &mut [f32], n: usize, min_std: f32) {
    for v in stats.iter_mut().skip(n) {
        *v = softplus(*v) + min_std;
    }
}

/// `KL(q || p)` for diagonal Gaussians given as `[mean; std]`.
fn kl(q: &[f32], p: &[f32], n: usize) -> f32 {
    let (mq, sq) = q.split_at(n.min(q.len()));
    let (mp, sp) = p.split_at(n.min(p.len()));
    let mut total = 0.0;
    for (((&mq, &sq), &mp), &sp) in mq.iter().zip(sq).zip(mp).zip(sp) {
        let dm = mq - mp;
        total += libm::logf(sp / sq) + (sq * sq + dm * dm) / (2.0 * sp * sp) - 0.5;
    }
    total
}
