//! The committed open-loop table (`results/regime/open_loop.parquet`) is what the code computes:
//! the same rows, value for value, as `analysis open-loop` gives now (regenerate it with
//! `analysis open-loop --out results/regime` when the plant or the table changes).

use std::path::PathBuf;

use analysis::regime::{open_loop_table, OpenLoopRow};
use analysis::{read_parquet, ParquetTable};

#[test]
fn the_committed_open_loop_table_is_what_the_code_computes() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../results/regime")
        .join(OpenLoopRow::FILE_NAME);
    let committed: Vec<OpenLoopRow> = read_parquet(&path).unwrap();
    let computed = open_loop_table().unwrap();
    assert_eq!(committed.len(), computed.len());
    for (a, b) in committed.iter().zip(&computed) {
        assert_eq!(a, b);
    }
}
