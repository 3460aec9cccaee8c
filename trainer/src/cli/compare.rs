//! `vxs compare`: one table of return, coverage and collision rate (mean ± 95% CI) from the
//! `metrics.json` files `vxs eval` wrote, plus whether the first row's CIs clear the others'.

use std::path::PathBuf;

use clap::Args;

use super::world_model::WmCliError;
use super::CliError;

/// Arguments of `vxs compare`.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    /// `NAME=DIR` pairs; each DIR holds a metrics.json from `vxs eval --out DIR`.
    #[arg(required = true, value_name = "NAME=DIR")]
    pub runs: Vec<String>,
    /// Also write the table to this markdown file.
    #[arg(long, value_name = "FILE.md")]
    pub out: Option<PathBuf>,
}

const COLS: [&str; 3] = ["return", "coverage", "collision"];

/// Runs `vxs compare`.
pub fn run(a: &CompareArgs) -> Result<(), CliError> {
    let bad = |m: String| -> CliError { WmCliError::Other(m).into() };
    let mut rows = vec![];
    for spec in &a.runs {
        let (name, dir) = spec
            .split_once('=')
            .ok_or_else(|| bad(format!("`{spec}`: expected NAME=DIR")))?;
        let path = PathBuf::from(dir).join("metrics.json");
        let text = std::fs::read_to_string(&path).map_err(|source| CliError::Io {
            path: path.clone(),
            source,
        })?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("{}: {e}", path.display())))?;
        let n = v["episodes"].as_array().map(|e| e.len()).unwrap_or(0);
        let cell = |k: &str| -> (f64, f64) {
            let m = v["mean"][k].as_f64().unwrap_or(f64::NAN);
            let c = v["ci95"][k].as_f64().unwrap_or(f64::NAN);
            (m, c)
        };
        rows.push((name.to_string(), n, COLS.map(cell)));
    }
    let mut s = String::from(
        "| policy | episodes | return | coverage | collision rate |\n|---|---|---|---|---|\n",
    );
    for (name, n, cells) in &rows {
        s += &format!(
            "| {name} | {n} | {:.1} ± {:.1} | {:.3} ± {:.3} | {:.2} ± {:.2} |\n",
            cells[0].0, cells[0].1, cells[1].0, cells[1].1, cells[2].0, cells[2].1
        );
    }
    if let Some((first, _, c0)) = rows.first() {
        for (name, _, c) in rows.iter().skip(1) {
            let above = |j: usize| c0[j].0 - c0[j].1 > c[j].0 + c[j].1;
            s += &format!(
                "\n{first} vs {name}: return {} , coverage {} (non-overlapping 95% CIs), collision rate {}",
                if above(0) { "HIGHER" } else { "not higher" },
                if above(1) { "HIGHER" } else { "not higher" },
                if c0[2].0 <= c[2].0 { "no higher" } else { "HIGHER" },
            );
        }
        s.push('\n');
    }
    println!("{s}");
    if let Some(p) = &a.out {
        std::fs::write(p, &s).map_err(|source| CliError::Io {
            path: p.clone(),
            source,
        })?;
    }
    Ok(())
}
