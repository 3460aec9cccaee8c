use super::*;

#[test]
fn every_preset_resolves_and_round_trips() {
    for name in PRESETS {
        let c = Config::preset(name).unwrap();
        assert_eq!(c.preset, name);
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
    }
    assert_eq!(Config::preset("paper").unwrap().arch, Arch::PAPER);
    assert_eq!(Config::preset("debug").unwrap().arch, Arch::TINY);
}

#[test]
fn closed_choices_are_enums_and_a_typo_lists_the_valid_values() {
    let c = Config::resolve("quick", &[]).unwrap();
    assert_eq!(c.world_model.curiosity_scale, CuriosityScale::Log1p);
    assert_eq!(c.world_model.conv_op, ConvOp::Fast);
    for (text, valid) in [
        (
            "[world_model]\ncuriosity_scale = \"log2\"\n",
            ["linear", "log1p"],
        ),
        ("[world_model]\nconv_op = \"fastest\"\n", ["plain", "fast"]),
    ] {
        let err = Config::resolve("quick", &[("t", text)])
            .unwrap_err()
            .to_string();
        assert!(valid.iter().all(|v| err.contains(v)), "{err}");
    }
    assert_eq!("plain".parse::<ConvOp>(), Ok(ConvOp::Plain));
    let err = "Fast".parse::<ConvOp>().unwrap_err();
    assert!(
        err.contains("conv_op") && err.contains("`plain` or `fast`"),
        "{err}"
    );
}

#[test]
fn explorer_reads_the_map_and_frontier_shaping_needs_it() {
    let e = Config::preset("explorer").unwrap();
    assert_eq!(e.arch.inputs, vxs_runtime::Inputs::ScanMap);
    assert_eq!(
        Config::preset("quick").unwrap().arch.inputs,
        vxs_runtime::Inputs::Scan
    );
    let shaped = "[agent]\nfrontier_shaping = 10.0\n";
    assert!(Config::resolve("explorer", &[("t", shaped)]).is_ok());
    let err = Config::resolve("quick", &[("t", shaped)])
        .unwrap_err()
        .to_string();
    assert!(err.contains("scan_map"), "{err}");
    let bad = "[agent]\nfrontier_shaping = -1.0\n";
    assert!(Config::resolve("explorer", &[("t", bad)]).is_err());
    let imitate = "[agent]\nimitation = 1.0\n";
    assert!(Config::resolve("explorer", &[("t", imitate)]).is_ok());
    let err = Config::resolve("quick", &[("t", imitate)])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("imitation") && err.contains("scan_map"),
        "{err}"
    );
    let bad = "[agent]\nimitation = -0.5\n";
    assert!(Config::resolve("explorer", &[("t", bad)]).is_err());
    let wm_term = "[agent]\nimitation_wm = 100.0\n";
    assert!(Config::resolve("explorer", &[("t", wm_term)]).is_ok());
    let err = Config::resolve("quick", &[("t", wm_term)])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("imitation_wm") && err.contains("scan_map"),
        "{err}"
    );
    let bad = "[agent]\nimitation_wm = nan\n";
    assert!(Config::resolve("explorer", &[("t", bad)]).is_err());
    let drive = "[agent]\nteacher_drive = 1.0\nteacher = \"field\"\n";
    let c = Config::resolve("explorer", &[("t", drive)]).unwrap();
    assert_eq!(c.agent.teacher, Steering::Field);
    let err = Config::resolve("quick", &[("t", drive)])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("teacher_drive") && err.contains("scan_map"),
        "{err}"
    );
    for bad in [
        "[agent]\nteacher_drive = 1.5\n",
        "[agent]\nteacher_drive = -0.1\n",
    ] {
        assert!(Config::resolve("explorer", &[("t", bad)]).is_err(), "{bad}");
    }
    let typo = "[agent]\nteacher = \"feild\"\n";
    let err = Config::resolve("explorer", &[("t", typo)])
        .unwrap_err()
        .to_string();
    assert!(err.contains("lanes") && err.contains("field"), "{err}");
    let typo = "[arch]\ninputs = \"scan_mapp\"\n";
    let err = Config::resolve("explorer", &[("t", typo)])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("scan_map"),
        "unknown inputs list the valid ones: {err}"
    );
}

#[test]
fn overlays_apply_in_order_and_reject_unknown_keys() {
    let c = Config::resolve(
        "paper",
        &[("a", "[world_model]\nbeta = 1.0"), ("b", "seed = 9")],
    )
    .unwrap();
    assert_eq!(c.world_model.beta, 1.0);
    assert_eq!(c.world_model.free_nats, 1.0);
    assert_eq!(c.seed, 9);
    assert!(matches!(
        Config::resolve("paper", &[("x", "[train]\nbatchh = 3")]),
        Err(ConfigError::Invalid(_))
    ));
    assert!(matches!(
        Config::preset("nope"),
        Err(ConfigError::UnknownPreset(_))
    ));
    assert!(matches!(
        Config::resolve("paper", &[("x", "[world_model]\nbeta = -1.0")]),
        Err(ConfigError::Value(_))
    ));
}
