//! A stop request (what Ctrl-C / SIGTERM sets in `vxs train`) makes the agent's loop write a
//! checkpoint at the end of the current round and return; `resume` continues from there.
//! Its own test binary: the request is process-wide.

use candle_core::Device;
use std::sync::Arc;
use vxs_trainer::agent::AgentTrainer;
use vxs_trainer::config::Config;
use vxs_trainer::sim::{BuiltinEnv, EnvConfig, World, START_CLEARANCE};

#[test]
fn a_stop_request_checkpoints_after_the_round_and_resume_continues() {
    let map = BuiltinEnv::Simple.load_map().unwrap();
    let world = Arc::new(World::new(Arc::new(map), START_CLEARANCE).unwrap());
    let env = EnvConfig {
        max_steps: 60,
        ..EnvConfig::default()
    };
    let mut c = Config::preset("debug").unwrap();
    c.seed = 9;
    c.train.total_steps = 400;
    c.train.checkpoint_every = 10_000; // only the stop and the end write checkpoints
    c.agent.eval_every = 10_000;
    let dir = std::env::temp_dir().join(format!("vxs-interrupt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let dev = Device::Cpu;

    let mut t = AgentTrainer::new(c, &dev).unwrap();
    let mut rounds = 0;
    t.run(&world, env, &dir, |_| {
        rounds += 1;
        if rounds == 2 {
            vxs_trainer::interrupt::request();
        }
    })
    .unwrap();
    let stopped = t.wm.counters.env_steps;
    assert!(stopped < 400, "stopped early at {stopped}");
    let mut r = AgentTrainer::resume(&dir.join("checkpoint"), &dev).unwrap();
    assert_eq!(
        r.wm.counters.env_steps, stopped,
        "the checkpoint holds the stop point"
    );
    assert_eq!(r.wm.counters.updates, t.wm.counters.updates);
    let _ = std::fs::remove_dir_all(&dir);
    // A second call with the request still set stops again at once after one round.
    let before = r.wm.counters.env_steps;
    r.run(&world, env, &dir, |_| {}).unwrap();
    assert!(r.wm.counters.env_steps > before && r.wm.counters.env_steps < 400);
    // The continued run says where it picked up, so readers can drop what a crashed run
    // logged after that checkpoint (vxs_trainer::run_log).
    let log = std::fs::read_to_string(dir.join("log.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(first["kind"], "resume", "{log}");
    assert_eq!(first["env_steps"].as_u64(), Some(before));
    let _ = std::fs::remove_dir_all(&dir);
}
