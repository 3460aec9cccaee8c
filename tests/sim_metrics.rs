//! Metrics on a constructed trajectory and the aggregation.

use vxs_sim::metrics::{mean_ci95, t975, EpisodeRecorder, Summary, EES_MIN_PATH_M};

#[test]
fn metrics_of_a_constructed_trajectory() {
    let mut r = EpisodeRecorder::default();
    r.start_at([0.5, 0.5], [0.0, 0.0]);
    r.record_raw(1.0, [1.5, 0.5], false);
    r.record_raw(2.0, [1.5, 1.5], false);
    r.record_raw(3.0, [1.5, 1.5], true);
    r.set_explored(10.0, 0.5);
    let m = r.metrics();
    assert_eq!(m.ret, 6.0);
    // 1 + 0.99 * 2 + 0.99^2 * 3
    assert!((m.discounted_return - 5.9203).abs() < 1e-12);
    assert_eq!(m.path_length_m, 2.0);
    assert_eq!(m.ees, 5.0);
    // Visits over 1 m cells: (0,0) 1, (1,0) 1, (1,1) 2 -> p = 1/4, 1/4, 1/2;
    // H = ln 2 + 0.5 ln 2 = 1.039721; evenness = H / ln 3 = 0.946395.
    assert!((m.eqs - 9.463_946).abs() < 1e-5, "{}", m.eqs);
    assert!(m.collision);
    assert_eq!(m.steps, 3);
    assert_eq!(m.coverage, 0.5);
}

#[test]
fn standing_still_has_zero_evenness_and_a_floored_efficiency() {
    let mut r = EpisodeRecorder::default();
    r.start_at([0.5, 0.5], [0.0, 0.0]);
    r.record_raw(-0.01, [0.5, 0.5], false);
    r.set_explored(3.0, 0.1);
    let m = r.metrics();
    // EES divides by at least EES_MIN_PATH_M: 3 m^2 over a 1 m floor, not 3 / 0.
    assert_eq!((m.eqs, m.ees), (0.0, 3.0 / EES_MIN_PATH_M));
    r.record_raw(-0.01, [0.5, 0.5 + 1e-7], false);
    assert_eq!(r.metrics().ees, 3.0 / EES_MIN_PATH_M);
}

#[test]
fn mean_and_student_t_interval() {
    let (m, h) = mean_ci95(&[1.0, 2.0, 3.0]);
    assert_eq!(m, 2.0);
    // s = 1, t(0.975, 2) = 4.303 -> 4.303 / sqrt 3
    assert!((h - 4.303 / 3f64.sqrt()).abs() < 1e-12);
    assert!(mean_ci95(&[4.0]).1.is_nan());
    assert!((t975(1000) - 1.962_3).abs() < 1e-3);
    assert!((t975(40) - 2.021).abs() < 1e-3);
}

#[test]
fn summary_json_layout() {
    let mut r = EpisodeRecorder::default();
    r.start_at([0.0, 0.0], [0.0, 0.0]);
    r.record_raw(1.0, [1.0, 0.0], false);
    let s = Summary::new(vec![r.metrics(), r.metrics()]);
    let v: serde_json::Value = serde_json::to_value(&s).unwrap();
    let keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    assert_eq!(keys, ["ci95", "episodes", "mean"]);
    for k in [
        "return",
        "discounted_return",
        "explored_m2",
        "coverage",
        "path_length_m",
        "ees",
        "eqs",
        "collision",
        "steps",
    ] {
        assert!(v["episodes"][0].get(k).is_some(), "{k}");
        assert!(
            v["mean"].get(k).is_some() && v["ci95"].get(k).is_some(),
            "{k}"
        );
    }
    assert_eq!(
        v["episodes"][0]["collision"],
        serde_json::Value::Bool(false)
    );
    assert_eq!(v["mean"]["collision"], 0.0);
}
