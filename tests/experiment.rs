//! `vxs experiment` end to end on a tiny suite (preset `debug`, DREAMer-VXS, SAC and one
//! ablation, one seed, 256 env steps, 2 test episodes of at most 40 steps on Simple and
//! Complex): every output file is written, the JSON numbers are the markdown's, a second
//! identical call trains and evaluates nothing, and a call with another config is refused.

use clap::Parser;
use std::path::{Path, PathBuf};
use vxs_trainer::cli::{run, Cli};

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-experiment-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn experiment(out: &Path, overlay: Option<&Path>, extra: &[&str]) -> Result<(), String> {
    let mut argv: Vec<String> = [
        "vxs",
        "experiment",
        "--suite",
        "all",
        "--budget",
        "256",
        "--seeds",
        "1",
        "--preset",
        "debug",
        "--max-steps",
        "40",
        "--agents",
        "dreamer,sac,dreamer-h5",
        "--envs",
        "simple,complex",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    argv.push(out.display().to_string());
    if !extra.contains(&"--episodes") {
        argv.extend(["--episodes".into(), "2".into()]);
    }
    if let Some(o) = overlay {
        argv.extend(["--config".into(), o.display().to_string()]);
    }
    argv.extend(extra.iter().map(|s| s.to_string()));
    let cli = Cli::try_parse_from(argv).map_err(|e| e.to_string())?;
    run(cli).map_err(|e| e.to_string())
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The table rows of a markdown file (cells trimmed), header and rule excluded.
fn md_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---"))
        .skip(1)
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

/// Checks a `mean ± ci` cell against a JSON cell `{mean, ci95}` to the printed decimals.
fn check_cell(text: &str, cell: &serde_json::Value, decimals: i32) {
    let tol = 0.5 * 10f64.powi(-decimals) + 1e-9;
    let (m, c) = text
        .split_once(" ± ")
        .unwrap_or_else(|| panic!("cell `{text}`"));
    let mean = cell["mean"].as_f64().unwrap();
    assert!(
        (m.parse::<f64>().unwrap() - mean).abs() <= tol,
        "{text} vs {cell}"
    );
    match cell["ci95"].as_f64() {
        Some(h) => assert!(
            (c.parse::<f64>().unwrap() - h).abs() <= tol,
            "{text} vs {cell}"
        ),
        None => assert_eq!(c, "n/a"),
    }
}

fn mtimes(out: &Path) -> Vec<(PathBuf, std::time::SystemTime)> {
    let mut v = vec![];
    for run in std::fs::read_dir(out.join("runs")).unwrap() {
        let p = run.unwrap().path().join("checkpoint/checkpoint.json");
        if p.is_file() {
            let t = std::fs::metadata(&p).unwrap().modified().unwrap();
            v.push((p, t));
        }
    }
    v.sort();
    v
}

#[test]
fn tiny_suite_writes_every_table_resumes_and_refuses_to_mix() {
    let t0 = std::time::Instant::now();
    let out = tmpdir("tiny");
    // The debug preset never evaluates DREAMer-VXS during training; the overlay makes it
    // (every 100 steps) so the efficiency curve has points. It also checkpoints every 128
    // steps: that hands the running (1000-step) episodes to the replay buffer, without which
    // 256 steps on Complex would end before the first update.
    let overlay = out.join("overlay.toml");
    std::fs::write(
        &overlay,
        "[agent]\neval_every = 100\neval_episodes = 1\n[train]\ncheckpoint_every = 128\n",
    )
    .unwrap();
    experiment(&out, Some(&overlay), &[]).unwrap();
    let first = t0.elapsed();
    for f in [
        "main.md",
        "main.json",
        "ablation.md",
        "ablation.json",
        "robustness.md",
        "robustness.json",
        "efficiency.md",
        "efficiency.json",
        "efficiency.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    for run in ["dreamer-s0", "sac-s0", "dreamer-h5-s0"] {
        let meta = json(
            &out.join("runs")
                .join(run)
                .join("checkpoint/checkpoint.json"),
        );
        assert!(
            meta["counters"]["env_steps"].as_u64().unwrap() >= 256,
            "{run}"
        );
    }
    assert!(out
        .join("eval/sac-s0/complex-occlusion/metrics.json")
        .is_file());
    assert!(out.join("eval/frontier/simple/metrics.json").is_file());

    // Main: 2 envs x (2 trained agents + 3 explorers), numbers as in the markdown.
    let main = json(&out.join("main.json"));
    assert!(main["git_revision"].as_str().is_some());
    assert_eq!(main["budget"], 256);
    assert!(main["command"]
        .as_str()
        .unwrap()
        .starts_with("vxs experiment"));
    let rows = main["rows"].as_array().unwrap();
    let md = md_rows(&out.join("main.md"));
    assert_eq!(rows.len(), 10);
    assert_eq!(md.len(), rows.len());
    for (r, m) in rows.iter().zip(&md) {
        assert_eq!(m[1], r["label"].as_str().unwrap());
        let s = &r["stats"];
        check_cell(&m[2], &s["return"], 1);
        check_cell(&m[3], &s["eqs"], 1);
        check_cell(&m[4], &s["ees"], 3);
        check_cell(&m[5], &s["collision_pct"], 1);
        // One seed: the CI is across the 2 test episodes.
        assert_eq!(s["ci_over"], "episodes");
        assert_eq!(m[6], "2 episodes");
    }
    let dreamer = rows.iter().find(|r| r["agent"] == "dreamer").unwrap();
    assert_eq!(dreamer["weights"][0]["kind"], "final");
    for run in main["runs"].as_array().unwrap() {
        assert_eq!(run["status"], "trained");
        assert!(run["command"]
            .as_str()
            .unwrap()
            .starts_with("vxs train --agent"));
    }

    // Ablation: full + H = 5 on Complex; the full row is the main suite's dreamer run.
    let abl = json(&out.join("ablation.json"));
    let rows = abl["rows"].as_array().unwrap();
    let md = md_rows(&out.join("ablation.md"));
    assert_eq!(rows.len(), 2);
    assert_eq!(md[0][0], "DREAMer-VXS (full)");
    for (r, m) in rows.iter().zip(&md) {
        check_cell(&m[1], &r["stats"]["return"], 1);
        check_cell(&m[2], &r["stats"]["eqs"], 1);
        check_cell(&m[3], &r["stats"]["collision_pct"], 1);
    }
    let full = main["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["agent"] == "dreamer" && r["env"] == "complex (train)")
        .unwrap();
    assert_eq!(rows[0]["stats"], full["stats"]);
    assert!(abl["runs"]
        .as_array()
        .unwrap()
        .iter()
        .any(|r| r["name"] == "dreamer-h5-s0"));

    // Robustness: (2 trained + 3 explorers) x 4 perturbations.
    let rob = json(&out.join("robustness.json"));
    let rows = rob["rows"].as_array().unwrap();
    let md = md_rows(&out.join("robustness.md"));
    assert_eq!(rows.len(), 20);
    for (r, m) in rows.iter().zip(&md) {
        check_cell(&m[2], &r["clean"], 1);
        check_cell(&m[3], &r["perturbed"]["return"], 1);
        check_cell(&m[6], &r["clean_coverage"], 3);
        check_cell(&m[7], &r["perturbed"]["coverage"], 3);
        let drop = r["drop"].as_f64().unwrap();
        assert!((m[4].parse::<f64>().unwrap() - drop).abs() <= 0.05 + 1e-9);
        match r["drop_pct"].as_f64() {
            Some(p) => {
                let v: f64 = m[5].trim_end_matches('%').parse().unwrap();
                assert!((v - p).abs() <= 0.05 + 1e-9, "{m:?} {r}");
            }
            None => assert_eq!(m[5], "n/a"),
        }
    }

    // Efficiency: both runs logged periodic evaluations; the target is random walk's return.
    let eff = json(&out.join("efficiency.json"));
    let target = eff["target_return"].as_f64().unwrap();
    let rw = main["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["agent"] == "random" && r["env"] == "complex (train)")
        .unwrap();
    assert_eq!(target, rw["stats"]["return"]["mean"].as_f64().unwrap());
    let curves = eff["curves"].as_array().unwrap();
    assert_eq!(curves.len(), 2);
    let md = md_rows(&out.join("efficiency.md"));
    for (c, m) in curves.iter().zip(&md) {
        assert!(!c["mean"].as_array().unwrap().is_empty(), "{c}");
        let reached = match c["steps_to_target"].as_u64() {
            Some(s) => s.to_string(),
            None => "not reached".into(),
        };
        assert_eq!(m[3], reached);
    }
    let png = std::fs::read(out.join("efficiency.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Each run's evaluation episodes replayed with random walk: the documented command,
    // `vxs eval --policy random --episodes 1 --seed S` on every listed seed, gives its figure.
    let rw_seeds = eff["random_walk_seeds"].as_object().unwrap();
    assert_eq!(rw_seeds.len(), 2);
    let rw_dir = tmpdir("rw");
    for c in curves {
        for sc in c["seeds"].as_array().unwrap() {
            let name = format!("{}-s{}", c["agent"].as_str().unwrap(), sc["seed"]);
            let list = rw_seeds[&name].as_array().unwrap();
            assert!(!list.is_empty(), "{name}");
            let mut sum = 0.0;
            for seed in list {
                let seed = seed.as_u64().unwrap().to_string();
                let d = rw_dir.display().to_string();
                let argv = [
                    "vxs",
                    "eval",
                    "--env",
                    "complex",
                    "--policy",
                    "random",
                    "--episodes",
                    "1",
                    "--seed",
                    &seed,
                    "--out",
                    &d,
                ];
                run(Cli::try_parse_from(argv).unwrap()).unwrap();
                let m = json(&rw_dir.join("metrics.json"));
                sum += m["episodes"][0]["return"].as_f64().unwrap();
            }
            let rw = sc["random_walk"].as_f64().unwrap();
            assert!(
                (rw - sum / list.len() as f64).abs() < 1e-9,
                "{name}: {rw} vs {sum}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&rw_dir);

    // The same call again: nothing trained, nothing evaluated, checkpoints untouched.
    let before = mtimes(&out);
    assert_eq!(before.len(), 3);
    let t1 = std::time::Instant::now();
    experiment(&out, Some(&overlay), &[]).unwrap();
    let second = t1.elapsed();
    assert_eq!(mtimes(&out), before);
    for suite in ["main", "ablation", "robustness", "efficiency"] {
        let j = json(&out.join(format!("{suite}.json")));
        for r in j["runs"].as_array().unwrap() {
            assert_eq!(r["status"], "finished (skipped)", "{suite}: {r}");
        }
        for e in j["evaluations"].as_array().unwrap() {
            assert_eq!(e["status"], "cached", "{suite}: {e}");
        }
    }
    assert_eq!(json(&out.join("main.json"))["rows"], main["rows"]);

    // Without the overlay the requested config differs from the runs': refused, untouched.
    let e = experiment(&out, None, &[]).unwrap_err();
    assert!(
        e.contains("refusing to mix") && e.contains("agent.eval_every"),
        "{e}"
    );
    // More test episodes than the cached evaluations hold: refused too.
    let e = experiment(&out, Some(&overlay), &["--episodes", "3"]).unwrap_err();
    assert!(e.contains("refusing to mix"), "{e}");
    // Bad flags are errors, not panics.
    let e = experiment(&out, Some(&overlay), &["--agents", "dreamer,bogus"]).unwrap_err();
    assert!(e.contains("unknown --agents entry `bogus`"), "{e}");
    let e = experiment(&out, Some(&overlay), &["--weights", "middle"]).unwrap_err();
    assert!(e.contains("--weights"), "{e}");
    assert_eq!(mtimes(&out), before);
    eprintln!("first call {first:?}, second call {second:?}");
    // VXS_KEEP_EXPERIMENT=1 keeps the directory to look at the files.
    if std::env::var_os("VXS_KEEP_EXPERIMENT").is_none() {
        let _ = std::fs::remove_dir_all(&out);
    } else {
        eprintln!("kept {}", out.display());
    }
}

#[test]
fn an_unfinished_run_is_resumed_to_the_budget() {
    let out = tmpdir("resume");
    // A run made by hand with a smaller --steps, in the runner's layout.
    let dir = out.join("runs/sac-s0");
    let cli = Cli::try_parse_from(
        [
            "vxs", "train", "--agent", "sac", "--env", "complex", "--preset", "debug", "--seed",
            "0", "--steps", "128", "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([dir.display().to_string()]),
    )
    .unwrap();
    run(cli).unwrap();
    // Its log was written just now, so it might still be training: refused without --force.
    let argv = |force: bool| {
        let mut v: Vec<String> = [
            "vxs",
            "experiment",
            "--suite",
            "main",
            "--budget",
            "256",
            "--preset",
            "debug",
            "--episodes",
            "1",
            "--max-steps",
            "20",
            "--agents",
            "sac",
            "--envs",
            "complex",
            "--explorers",
            "none",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.push(out.display().to_string());
        if force {
            v.push("--force".into());
        }
        v
    };
    let e = run(Cli::try_parse_from(argv(false)).unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("may still be training"), "{e}");
    run(Cli::try_parse_from(argv(true)).unwrap()).unwrap();
    let main = json(&out.join("main.json"));
    assert_eq!(main["runs"][0]["status"], "resumed from 128 env steps");
    assert_eq!(main["runs"][0]["env_steps"], 256);
    assert_eq!(main["rows"].as_array().unwrap().len(), 1);
    let _ = std::fs::remove_dir_all(&out);
}
