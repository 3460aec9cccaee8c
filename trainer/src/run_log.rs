//! A training run's `log.jsonl`: one JSON object per line, each with a `kind` and the
//! `env_steps` it was written at.
//!
//! A resumed run restarts from its last checkpoint, so whatever an interrupted run logged
//! after that checkpoint never happened in the run that survives. Both training loops write
//! a `resume` record holding the checkpoint's env steps when they continue a run, and
//! [`records`] drops the earlier records beyond it: curves and tables read one history.

use serde_json::Value;

/// The record a training loop writes when it continues from a checkpoint at `env_steps`.
pub fn resume_record(env_steps: u64) -> Value {
    serde_json::json!({ "kind": "resume", "env_steps": env_steps })
}

/// The records of a `log.jsonl` that belong to the surviving run, in file order, without the
/// `resume` markers. Lines that are not JSON objects are skipped (a line cut by a crash).
pub fn records(text: &str) -> Vec<Value> {
    let mut out: Vec<Value> = Vec::new();
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        if !v.is_object() {
            continue;
        }
        if v["kind"].as_str() == Some("resume") {
            if let Some(at) = v["env_steps"].as_u64() {
                out.retain(|r| r["env_steps"].as_u64().is_none_or(|s| s <= at));
            }
            continue;
        }
        out.push(v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(text: &str) -> Vec<(String, u64)> {
        records(text)
            .iter()
            .map(|r| {
                (
                    r["kind"].as_str().unwrap_or("").to_string(),
                    r["env_steps"].as_u64().unwrap_or(u64::MAX),
                )
            })
            .collect()
    }

    #[test]
    fn a_resume_drops_what_the_interrupted_run_logged_after_its_checkpoint() {
        let log = [
            r#"{"kind":"episode","env_steps":90}"#,
            r#"{"kind":"eval","env_steps":100}"#,
            r#"{"kind":"episode","env_steps":150}"#,
            r#"{"kind":"eval","env_steps":200}"#,
            r#"{"kind":"episode","env_steps":230,"#, // cut by the crash
            &resume_record(100).to_string(),
            r#"{"kind":"episode","env_steps":140}"#,
            r#"{"kind":"eval","env_steps":200}"#,
        ]
        .join("\n");
        let e = |k: &str, s| (k.to_string(), s);
        assert_eq!(
            steps(&log),
            vec![
                e("episode", 90),
                e("eval", 100),
                e("episode", 140),
                e("eval", 200)
            ]
        );
    }

    #[test]
    fn a_resume_with_nothing_after_its_checkpoint_changes_nothing() {
        let log = format!(
            "{}\n{}\n{}\n{}",
            r#"{"kind":"eval","env_steps":100}"#,
            resume_record(100),
            resume_record(100),
            r#"{"kind":"eval","env_steps":200}"#,
        );
        assert_eq!(
            steps(&log),
            vec![("eval".into(), 100), ("eval".into(), 200)]
        );
        // Records without env steps are kept; non-objects are skipped.
        let odd = format!("[1]\n{{\"kind\":\"note\"}}\n{}", resume_record(0));
        assert_eq!(steps(&odd), vec![("note".into(), u64::MAX)]);
    }
}
