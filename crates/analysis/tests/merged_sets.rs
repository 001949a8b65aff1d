//! The committed merged results sets are the merge of the landed runs they come from: for each
//! sweep of [`MERGED_SETS`], `analysis merge` of its landed runs (results/NAME/runs, or each part's
//! for a set collected from the sweeps in configs/sweeps/NAME.parts) into a temporary directory
//! gives the committed metrics.parquet, curves.parquet and evaluation_draws.parquet byte for byte,
//! with no run of the sweep file missing and none it does not expect. (trajectories.parquet is
//! trimmed to the drawn runs after the merge, by scripts/trim_trajectories.py.)

use std::path::{Path, PathBuf};

use analysis::{merge, sweep_run_ids};

/// The merged sets under results/, by sweep name.
const MERGED_SETS: [&str; 3] = ["reduced_5000", "reduced_grid", "regime"];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The landed run directories a set is merged from, as scripts/long_sweep.sh reads them.
fn sources(name: &str) -> Vec<PathBuf> {
    let parts = root().join(format!("configs/sweeps/{name}.parts"));
    match std::fs::read_to_string(&parts) {
        Ok(text) => text
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .map(|part| root().join(format!("results/{part}/runs")))
            .collect(),
        Err(_) => vec![root().join(format!("results/{name}/runs"))],
    }
}

#[test]
fn each_merged_set_is_the_merge_of_its_landed_runs() {
    for name in MERGED_SETS {
        let committed = root().join("results").join(name);
        let out =
            std::env::temp_dir().join(format!("analysis-merged-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let expected = sweep_run_ids(&root().join(format!("configs/sweeps/{name}.toml"))).unwrap();
        let report = merge(&sources(name), &out, Some(&expected), false).unwrap();
        assert_eq!(
            report.missing,
            Some(vec![]),
            "{name}: runs of the sweep not landed"
        );
        assert_eq!(
            report.unexpected,
            Some(vec![]),
            "{name}: landed runs the sweep does not name"
        );
        assert_eq!(report.runs, expected.len(), "{name}");
        for file in [
            "metrics.parquet",
            "curves.parquet",
            "evaluation_draws.parquet",
        ] {
            assert!(
                std::fs::read(committed.join(file)).ok() == std::fs::read(out.join(file)).ok(),
                "results/{name}/{file} differs from the merge of its landed runs (scripts/long_sweep.sh {name} collect)"
            );
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}
