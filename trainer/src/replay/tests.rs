use super::*;
use crate::rng::seeded;

fn episode(len: usize, beams: usize, tag: f32, terminated: bool) -> Episode {
    let scan = |k: usize| vec![tag + k as f32 * 0.01; beams];
    let mut e = Episode::new(&scan(0));
    for k in 1..=len {
        e.push([0.5, -0.5], k as f32, &scan(k)).unwrap();
    }
    e.set_terminated(terminated);
    e
}

#[test]
fn evicts_oldest_whole_episodes() {
    let mut r = Replay::new(4, 10);
    r.add(episode(4, 4, 1.0, false)).unwrap();
    r.add(episode(4, 4, 2.0, false)).unwrap();
    assert_eq!((r.transitions(), r.episodes()), (8, 2));
    r.add(episode(3, 4, 3.0, true)).unwrap();
    assert_eq!((r.transitions(), r.episodes(), r.steps()), (7, 2, 9));
    assert_eq!(r.iter().next().unwrap().scan_mm(0)[0], 2000);
    assert!(r.add(episode(11, 4, 1.0, false)).is_err());
    assert!(r.add(episode(2, 5, 1.0, false)).is_err());
}

#[test]
fn set_capacity_grows_without_loss_and_shrinks_from_the_oldest() {
    let mut r = Replay::new(4, 10);
    r.add(episode(4, 4, 1.0, false)).unwrap();
    r.add(episode(4, 4, 2.0, false)).unwrap();
    r.set_capacity(20);
    assert_eq!((r.capacity(), r.transitions(), r.episodes()), (20, 8, 2));
    r.add(episode(4, 4, 3.0, false)).unwrap();
    assert_eq!(r.episodes(), 3, "the grown buffer keeps all three");
    r.set_capacity(5);
    assert_eq!((r.transitions(), r.episodes(), r.steps()), (4, 1, 5));
    assert_eq!(r.iter().next().unwrap().scan_mm(0)[0], 3000);
}

#[test]
fn streams_continue_each_row_where_its_last_chunk_ended() {
    // Episode `tag` stores scans of tag + 0.01 k m at step k, so an observation names
    // its episode and step.
    let where_ = |o: f32| {
        let m = (o * 5.0 * 100.0).round() as i64;
        (m / 100, (m % 100) as usize)
    };
    let mut r = Replay::new(1, 1000);
    for tag in 1..=3 {
        r.add(episode(12, 1, tag as f32, true)).unwrap();
    }
    let mut st = Streams::new(4);
    let mut rng = seeded(9);
    let mut last: Vec<Option<(i64, usize)>> = vec![None; 4];
    for round in 0..12 {
        if round == 6 {
            // Evicts episodes 1 and 2; rows reading them start afresh.
            r.set_capacity(24);
            r.add(episode(12, 1, 4.0, true)).unwrap();
        }
        let b = r
            .sample_streams(&mut st, 5, 5.0, &mut rng, &Device::Cpu)
            .unwrap();
        let obs: Vec<Vec<f32>> = b.obs.squeeze(2).unwrap().to_vec2().unwrap();
        let first: Vec<Vec<f32>> = b.is_first.to_vec2().unwrap();
        assert_eq!(obs.len(), 4);
        for row in 0..4 {
            let (ep, k) = where_(obs[row][0]);
            match last[row] {
                Some((e0, k0)) if k0 < 12 && (round != 6 || e0 >= 3) => {
                    assert_eq!((ep, k), (e0, k0 + 1), "round {round} row {row}");
                    assert_eq!(first[row][0], 0.0);
                }
                _ => {
                    assert_eq!(k, 0, "a new stream starts an episode");
                    assert_eq!(first[row][0], 1.0);
                }
            }
            for t in 1..5 {
                let (e, k) = where_(obs[row][t]);
                assert_eq!(first[row][t] == 1.0, k == 0);
                if k > 0 {
                    assert_eq!(
                        (e, k),
                        (where_(obs[row][t - 1]).0, where_(obs[row][t - 1]).1 + 1)
                    );
                }
            }
            last[row] = Some(where_(obs[row][4]));
        }
    }
}

#[test]
fn sample_marks_episode_boundaries() {
    let mut r = Replay::new(3, 100);
    r.add(episode(2, 3, 1.0, true)).unwrap();
    r.add(episode(2, 3, 2.0, false)).unwrap();
    let b = r.sample(16, 5, 5.0, &mut seeded(3), &Device::Cpu).unwrap();
    let first: Vec<Vec<f32>> = b.is_first.to_vec2().unwrap();
    let cont: Vec<Vec<f32>> = b.cont.to_vec2().unwrap();
    let rew: Vec<Vec<f32>> = b.reward.to_vec2().unwrap();
    for s in 0..16 {
        for t in 0..5 {
            // Rewards 0, 1, 2 by step index; a first step has reward 0.
            assert_eq!(first[s][t] == 1.0, rew[s][t] == 0.0);
            if t + 1 < 5 && cont[s][t] == 0.0 {
                assert_eq!(
                    first[s][t + 1],
                    1.0,
                    "a terminal step is followed by a new episode"
                );
            }
        }
    }
    assert!(cont.iter().flatten().any(|&c| c == 0.0));
    let obs: Vec<f32> = b.obs.flatten_all().unwrap().to_vec1().unwrap();
    assert!(obs.iter().all(|&o| (0.2..=0.42).contains(&o)));
}

#[test]
fn save_load_round_trip_and_corruption() {
    let dir = std::env::temp_dir().join(format!("vxs-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("replay.bin");
    let mut r = Replay::new(3, 100);
    r.add(episode(5, 3, 1.0, true)).unwrap();
    r.add(episode(2, 3, f32::INFINITY, false)).unwrap();
    r.save(&p).unwrap();
    let q = Replay::load(&p).unwrap();
    assert_eq!(q.iter().collect::<Vec<_>>(), r.iter().collect::<Vec<_>>());
    assert_eq!((q.transitions(), q.capacity(), q.added()), (7, 100, 2));
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.truncate(bytes.len() - 3);
    std::fs::write(&p, &bytes).unwrap();
    assert!(matches!(Replay::load(&p), Err(ReplayError::Corrupt { .. })));
    std::fs::write(&p, b"garbage").unwrap();
    assert!(matches!(Replay::load(&p), Err(ReplayError::Corrupt { .. })));
    std::fs::remove_dir_all(&dir).unwrap();
}
