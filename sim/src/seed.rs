//! Seeds of episodes: one 64-bit run seed gives every env of a vector and every map pick
//! its own reproducible stream.

/// Seed of episode `episode` of env `env` in a vector seeded with `seed` (SplitMix64 mix).
pub fn episode_seed(seed: u64, env: usize, episode: u64) -> u64 {
    let mut z = seed
        ^ (env as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ episode.wrapping_mul(0xd1b5_4a32_d192_ed03);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
