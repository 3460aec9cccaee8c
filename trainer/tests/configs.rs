//! Every configuration the repository ships still loads: the presets (with and without their
//! off-policy overlays) and every TOML file committed under docs/results (saved run configs
//! and the overlays the results were made with). Closed choices reject unknown spellings
//! with the list of valid ones.

use std::path::{Path, PathBuf};

use vxs_trainer::baselines::resolve_config;
use vxs_trainer::config::{Algo, Config, PRESETS};

fn tomls(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            tomls(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_preset_loads_with_and_without_its_off_policy_overlay() {
    for name in PRESETS {
        let c = Config::preset(name).unwrap();
        assert_eq!(c.off_policy.algo, None, "{name}");
        let o = resolve_config(name, None).unwrap();
        assert_eq!(Config::from_toml(&o.to_toml()).unwrap(), o, "{name}");
    }
}

#[test]
fn every_committed_config_under_docs_results_loads() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut files = vec![];
    tomls(&root, &mut files);
    files.sort();
    assert!(files.len() >= 20, "found only {files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        if table.contains_key("preset") {
            // A saved run config: loads as it is and round-trips.
            let c = Config::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert_eq!(
                Config::from_toml(&c.to_toml()).unwrap(),
                c,
                "{}",
                f.display()
            );
        } else {
            // An overlay: resolves over at least one preset.
            let errs: Vec<String> = PRESETS
                .iter()
                .filter_map(|p| Config::resolve(p, &[("overlay", &text)]).err())
                .map(|e| e.to_string())
                .collect();
            assert!(errs.len() < PRESETS.len(), "{}: {errs:?}", f.display());
        }
    }
}

#[test]
fn off_policy_algo_keeps_its_spellings_and_a_typo_lists_the_valid_ones() {
    let dreamer = Config::preset("quick").unwrap();
    assert!(dreamer.to_toml().contains("algo = \"\""));
    for (spelling, algo) in [("sac", Algo::Sac), ("td3", Algo::Td3)] {
        let text = format!("[off_policy]\nalgo = \"{spelling}\"\n");
        let c = Config::resolve("quick", &[("t", &text)]).unwrap();
        assert_eq!(c.off_policy.algo, Some(algo));
        assert!(c.to_toml().contains(&format!("algo = \"{spelling}\"")));
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        assert_eq!(spelling.parse::<Algo>(), Ok(algo));
    }
    let err = Config::resolve("quick", &[("t", "[off_policy]\nalgo = \"ppo\"\n")])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ppo") && err.contains("sac") && err.contains("td3"),
        "{err}"
    );
    let err = "SAC".parse::<Algo>().unwrap_err();
    assert!(err.contains("`sac` or `td3`"), "{err}");
}
