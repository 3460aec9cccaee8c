use super::runner::config_diff;
use super::*;
use crate::config::Config;

#[test]
fn config_diff_names_the_keys() {
    let a = Config::preset("debug").unwrap();
    let mut b = a.clone();
    b.seed = 3;
    b.agent.horizon = 9;
    let d = config_diff(&a, &b);
    assert_eq!(d.len(), 2, "{d:?}");
    assert!(
        d.iter()
            .any(|x| x.starts_with("agent.horizon: saved 3, requested 9")),
        "{d:?}"
    );
    assert!(config_diff(&a, &a).is_empty());
}

#[test]
fn shell_quotes_what_needs_it() {
    let v = vec!["eval".to_string(), "a b".into(), "x/y.toml".into()];
    assert_eq!(shell(&v), "vxs eval 'a b' x/y.toml");
}

#[test]
fn every_request_runs_the_arguments_its_recorded_command_parses_to() {
    use super::requests::{EvalRequest, TrainRequest};
    use crate::cli::{Cli, Command};
    use crate::experiment::{AGENTS, PERTURBATIONS, TRAIN_ENV};
    use crate::sim::BuiltinEnv;
    use clap::Parser;

    let parse = |argv: Vec<String>| {
        Cli::try_parse_from(std::iter::once("vxs".to_string()).chain(argv))
            .unwrap_or_else(|e| panic!("{e}"))
            .command
    };
    for spec in AGENTS.iter() {
        for (config, resume) in [(None, false), (Some("over lay.toml".into()), true)] {
            let t = TrainRequest {
                spec,
                env: TRAIN_ENV,
                seed: 3,
                budget: 1500,
                preset: "debug".into(),
                config,
                dir: format!("runs x/{}-s3", spec.name).into(),
            };
            let mut argv = t.argv();
            if resume {
                argv.push("--resume".into());
            }
            match parse(argv) {
                Command::Train(p) => {
                    assert_eq!(
                        format!("{p:?}"),
                        format!("{:?}", t.args(resume)),
                        "{}",
                        spec.name
                    )
                }
                _ => panic!("{}: not a train command", spec.name),
            }
        }
    }
    let perts = std::iter::once(None).chain(PERTURBATIONS.iter().cloned().map(Some));
    for (pert, env) in perts.zip([BuiltinEnv::Complex, BuiltinEnv::Maze].into_iter().cycle()) {
        let e = EvalRequest {
            subject: "dreamer-s0".into(),
            policy: "checkpoint:runs x/dreamer-s0".into(),
            env,
            pert,
            episodes: 7,
            seed: 100,
            max_steps: 400,
            dir: "eval x/dreamer-s0/complex".into(),
        };
        match parse(e.argv()) {
            Command::Eval(p) => assert_eq!(format!("{p:?}"), format!("{:?}", e.args())),
            _ => panic!("not an eval command"),
        }
    }
}
