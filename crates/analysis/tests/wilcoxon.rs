//! The paired Wilcoxon signed-rank test against SciPy's p-values under docs/protocol.md §6's method
//! rule.
//!
//! Reads the file named by `GOLDEN_WILCOXON`, else `tests/data/wilcoxon_scipy.json` in this crate (a
//! copy of SciPy's output; `tests/data/README.md` says how it was produced). Fails on a missing file or zero cases.
//! Run as `cargo test --release --workspace --test wilcoxon -- --nocapture`.

use std::path::PathBuf;

use analysis::wilcoxon_signed_rank;

/// Relative tolerance on every p-value and statistic against SciPy's.
const REL_TOL: f64 = 1e-6;

fn golden_path() -> PathBuf {
    match std::env::var_os("GOLDEN_WILCOXON") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/wilcoxon_scipy.json"),
    }
}

#[test]
fn wilcoxon() {
    let path = golden_path();
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read golden file {}: {e}", path.display()));
    let json: serde_json::Value = serde_json::from_str(&text).expect("golden file is not JSON");
    let cases = json["cases"]
        .as_array()
        .expect("golden file has no `cases` array");
    let mut checked = 0;
    for (i, case) in cases.iter().enumerate() {
        let name = case["name"].as_str().unwrap_or("?");
        let vec = |key: &str| -> Vec<f64> {
            case[key]
                .as_array()
                .unwrap_or_else(|| panic!("case {i} ({name}) has no `{key}`"))
                .iter()
                .map(|v| v.as_f64().expect("non-numeric sample"))
                .collect()
        };
        let (x, y) = (vec("x"), vec("y"));
        let want_p = case["pvalue"]
            .as_f64()
            .unwrap_or_else(|| panic!("case {i} ({name}) has no `pvalue`"));
        let w = wilcoxon_signed_rank(&x, &y).unwrap();
        let rel = (w.p_value - want_p).abs() / want_p.abs();
        assert!(
            rel <= REL_TOL,
            "case {i} ({name}): p = {} vs SciPy {want_p} (rel {rel:.2e}, method {:?})",
            w.p_value,
            w.method
        );
        if let Some(want_s) = case["statistic"].as_f64() {
            let rel_s = (w.statistic - want_s).abs() / want_s.abs().max(1.0);
            assert!(
                rel_s <= REL_TOL,
                "case {i} ({name}): statistic {} vs SciPy {want_s}",
                w.statistic
            );
        }
        println!(
            "case {i} {name}: n = {}, method {:?}, statistic {}, p = {:.12e} (SciPy {want_p:.12e}, rel {rel:.1e})",
            x.len(),
            w.method,
            w.statistic,
            w.p_value
        );
        checked += 1;
    }
    println!("checked {checked} cases");
    assert!(checked > 0, "golden file {} has zero cases", path.display());
}
