//! The recurrent state carried across consecutive replayed chunks (`train.carry_state`).
//!
//! On the robot the GRU state runs on for a whole episode; a replayed sequence that starts
//! from h = 0 every `seq_len` steps only ever shows the model (and the actor reading its
//! states) a state at most `seq_len` steps old. With a carry, each batch row is a stream
//! that walks on through its episode ([`Streams`]), and the state after a chunk's last step
//! (computed with the weights of that update, gradients cut) starts the row's next chunk.

use super::{Batch, RssmState, WorldModel};
use crate::replay::{Replay, ReplayError, Streams};
use crate::rng::Rng;
use candle_core::{Device, Tensor};

/// Streams over the replay and the state each row ended its last chunk in.
#[derive(Debug)]
pub struct Carry {
    streams: Streams,
    state: Option<RssmState>,
}

impl Carry {
    /// `rows` streams, none started yet.
    pub fn new(rows: usize) -> Self {
        Self {
            streams: Streams::new(rows),
            state: None,
        }
    }

    /// The next chunk of every stream and the state to start it from (zeros before the
    /// first chunk; every row of that one starts an episode anyway).
    pub fn sample(
        &mut self,
        replay: &Replay,
        model: &WorldModel,
        len: usize,
        max_range: f32,
        rng: &mut Rng,
        device: &Device,
    ) -> Result<(Batch, RssmState), ReplayError> {
        let batch = replay.sample_streams(&mut self.streams, len, max_range, rng, device)?;
        let start = match &self.state {
            Some(s) => s.clone(),
            None => model.initial(self.streams.rows())?,
        };
        Ok((batch, start))
    }

    /// Keeps `last`, the state after the chunk's last step, for the next chunk. A state with
    /// a NaN or infinity (from an update the trainer then skips) is dropped instead, so the
    /// next chunks start from zeros rather than carrying it into every later batch.
    pub fn advance(&mut self, last: &RssmState) {
        let finite = |t: &Tensor| {
            t.sum_all()
                .and_then(|s| s.to_scalar::<f32>())
                .is_ok_and(f32::is_finite)
        };
        self.state = (finite(&last.h) && finite(&last.z)).then(|| last.detach());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::rng::seeded;
    use crate::wm::synthetic::SyntheticRoom;

    #[test]
    fn two_carried_chunks_equal_one_long_sequence() {
        let config = Config::preset("debug").unwrap();
        let dev = Device::Cpu;
        let mut rng = seeded(4);
        let (_vars, model) =
            WorldModel::build(&config.arch, &config.world_model, &dev, &mut rng).unwrap();
        let mut room = SyntheticRoom::new(config.arch, 8.0, 6.0);
        let mut replay = Replay::for_arch(&config.arch, 10_000);
        for _ in 0..4 {
            replay.add(room.episode(&mut rng)).unwrap();
        }
        let mut carry = Carry::new(3);
        let (b1, s1) = carry
            .sample(&replay, &model, 6, 5.0, &mut rng, &dev)
            .unwrap();
        let o1 = model.observe_from(&b1, Some(&s1), None).unwrap();
        carry.advance(&o1.last);
        let (b2, s2) = carry
            .sample(&replay, &model, 6, 5.0, &mut rng, &dev)
            .unwrap();
        let o2 = model.observe_from(&b2, Some(&s2), None).unwrap();

        // The same twelve steps observed in one go.
        let cat = |a: &Tensor, b: &Tensor| Tensor::cat(&[a, b], 1).unwrap();
        let whole = Batch {
            obs: cat(&b1.obs, &b2.obs),
            prev_action: cat(&b1.prev_action, &b2.prev_action),
            reward: cat(&b1.reward, &b2.reward),
            cont: cat(&b1.cont, &b2.cont),
            is_first: cat(&b1.is_first, &b2.is_first),
        };
        let first: Vec<Vec<f32>> = b1.is_first.to_vec2().unwrap();
        assert!(
            first.iter().all(|r| r[0] == 1.0),
            "new streams start episodes"
        );
        let ow = model.observe_from(&whole, Some(&s1), None).unwrap();
        let max_diff = |a: &Tensor, b: &Tensor| -> f32 {
            let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
            d.to_scalar::<f32>().unwrap()
        };
        let diff = max_diff(&ow.h.narrow(1, 6, 6).unwrap(), &o2.h);
        assert!(diff < 1e-6, "carried chunk differs by {diff}");
        // Without the carry the second chunk starts from h = 0 and differs.
        let fresh = model.observe_from(&b2, None, None).unwrap();
        let d0 = max_diff(&fresh.h, &o2.h);
        assert!(d0 > 1e-3, "the carried state must matter: {d0}");
    }

    #[test]
    fn a_non_finite_state_is_not_carried() {
        let config = Config::preset("debug").unwrap();
        let dev = Device::Cpu;
        let mut rng = seeded(5);
        let (_vars, model) =
            WorldModel::build(&config.arch, &config.world_model, &dev, &mut rng).unwrap();
        let mut room = SyntheticRoom::new(config.arch, 8.0, 6.0);
        let mut replay = Replay::for_arch(&config.arch, 10_000);
        for _ in 0..2 {
            replay.add(room.episode(&mut rng)).unwrap();
        }
        let mut carry = Carry::new(2);
        let (b1, s1) = carry
            .sample(&replay, &model, 6, 5.0, &mut rng, &dev)
            .unwrap();
        let o1 = model.observe_from(&b1, Some(&s1), None).unwrap();
        let sum = |t: &Tensor| {
            t.abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        carry.advance(&o1.last);
        let (_, kept) = carry
            .sample(&replay, &model, 6, 5.0, &mut rng, &dev)
            .unwrap();
        assert!(sum(&kept.h) > 0.0, "a finite state is carried");
        let poisoned = RssmState {
            h: (o1.last.h.clone() * f64::NAN).unwrap(),
            z: o1.last.z.clone(),
        };
        carry.advance(&poisoned);
        let (_, start) = carry
            .sample(&replay, &model, 6, 5.0, &mut rng, &dev)
            .unwrap();
        assert_eq!(
            sum(&start.h),
            0.0,
            "the NaN state must not start the next chunk"
        );
        assert_eq!(sum(&start.z), 0.0);
    }
}
