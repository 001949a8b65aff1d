//! Deterministic, atomic Parquet writes and schema-checked reads of any [`ParquetTable`].

use std::fs::File;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::column::ColumnList;
use crate::error::SchemaError;

/// A row type with a fixed Arrow schema, stored as one Parquet file. Its columns are listed once
/// ([`ParquetTable::columns`]); the schema and the batches written follow from that list.
pub trait ParquetTable: Sized + 'static {
    /// The conventional file name (`metrics.parquet`, …).
    const FILE_NAME: &'static str;
    /// The columns, in file order: name, Arrow type, nullability and how a row gives the value.
    fn columns() -> ColumnList<Self>;
    /// The Arrow schema of [`ParquetTable::columns`].
    fn schema() -> SchemaRef {
        Self::columns().schema()
    }
    /// The rows as one record batch of [`ParquetTable::schema`].
    ///
    /// # Errors
    /// [`SchemaError::Arrow`] if arrow rejects the columns.
    fn to_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError> {
        Self::columns().batch(Self::FILE_NAME, rows)
    }
    /// Rows from a batch whose schema equals [`ParquetTable::schema`], read from `path`.
    ///
    /// # Errors
    /// [`SchemaError::BadValue`] for a null in a required column or an unknown enum string.
    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError>;
}

fn io_err<'a>(op: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> SchemaError + 'a {
    move |source| SchemaError::Io {
        op,
        path: path.to_path_buf(),
        source,
    }
}

fn pq_err<'a>(
    op: &'static str,
    path: &'a Path,
) -> impl FnOnce(parquet::errors::ParquetError) -> SchemaError + 'a {
    move |source| SchemaError::Parquet {
        op,
        path: path.to_path_buf(),
        source,
    }
}

/// A streaming writer of one Parquet file of `T` rows, made atomic: rows go to a temporary file
/// beside the target ([`experiment::temporary_path`]), which [`ParquetSink::finish`] syncs and
/// renames over the target. Dropped unfinished, it removes the temporary file. UNCOMPRESSED, the
/// writer's default encodings, no timestamp: the same sequence of rows gives the same bytes.
pub(crate) struct ParquetSink<T: ParquetTable> {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<ArrowWriter<File>>,
    rows: PhantomData<T>,
}

impl<T: ParquetTable> ParquetSink<T> {
    /// Opens the temporary file for `path`, creating the parent directory if needed.
    ///
    /// # Errors
    /// [`SchemaError::Io`] or [`SchemaError::Parquet`] naming the operation.
    pub fn create(path: &Path) -> Result<Self, SchemaError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io_err("create_dir_all", dir))?;
        }
        let tmp = experiment::temporary_path(path);
        let props = WriterProperties::builder()
            .set_compression(Compression::UNCOMPRESSED)
            .build();
        let file = experiment::create_temporary(&tmp).map_err(io_err("create", &tmp))?;
        let writer = ArrowWriter::try_new(file, T::schema(), Some(props))
            .map_err(pq_err("open writer", &tmp))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            writer: Some(writer),
            rows: PhantomData,
        })
    }

    /// Appends `rows`.
    ///
    /// # Errors
    /// [`SchemaError::Arrow`] or [`SchemaError::Parquet`].
    pub fn write(&mut self, rows: &[T]) -> Result<(), SchemaError> {
        if rows.is_empty() {
            return Ok(());
        }
        let batch = T::to_batch(rows)?;
        let writer = self.writer.as_mut().expect("writer present until finish");
        writer.write(&batch).map_err(pq_err("write", &self.tmp))
    }

    /// Closes the file, syncs it, renames it over the target and syncs the directory.
    ///
    /// # Errors
    /// [`SchemaError::Parquet`] or [`SchemaError::Io`]; the temporary file is removed then (up to
    /// the rename).
    pub fn finish(mut self) -> Result<(), SchemaError> {
        let writer = self.writer.take().expect("writer present until finish");
        let placed = writer
            .into_inner()
            .map_err(pq_err("close", &self.tmp))
            .and_then(|file| file.sync_all().map_err(io_err("sync", &self.tmp)))
            .and_then(|()| {
                std::fs::rename(&self.tmp, &self.path)
                    .map_err(io_err("rename into place", &self.path))
            });
        if placed.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        placed?;
        let dir = self.path.parent().filter(|d| !d.as_os_str().is_empty());
        experiment::sync_dir(dir.unwrap_or(Path::new("."))).map_err(io_err("sync", &self.path))
    }
}

impl<T: ParquetTable> Drop for ParquetSink<T> {
    /// An unfinished sink (a failed write, an early return) removes its temporary file.
    fn drop(&mut self) {
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `rows` to `path` atomically through a [`ParquetSink`]; the same rows give the same bytes.
///
/// # Errors
/// [`SchemaError::Io`], [`SchemaError::Parquet`] or [`SchemaError::Arrow`] naming the operation.
pub fn write_parquet<T: ParquetTable>(path: &Path, rows: &[T]) -> Result<(), SchemaError> {
    let mut sink = ParquetSink::<T>::create(path)?;
    sink.write(rows)?;
    sink.finish()
}

/// Reads every row of one file, checking that its schema is `T`'s (names, types, nullability).
///
/// # Errors
/// [`SchemaError::SchemaMismatch`] naming the first differing column; I/O and decoder errors.
pub fn read_parquet<T: ParquetTable>(path: &Path) -> Result<Vec<T>, SchemaError> {
    let file = File::open(path).map_err(io_err("open", path))?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq_err("open reader", path))?;
    check_schema(builder.schema(), &T::schema(), path)?;
    let reader = builder.build().map_err(pq_err("build reader", path))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|source| SchemaError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        rows.extend(T::from_batch(&batch, path)?);
    }
    Ok(rows)
}

fn check_schema(found: &SchemaRef, want: &SchemaRef, path: &Path) -> Result<(), SchemaError> {
    let mismatch = |detail: String| SchemaError::SchemaMismatch {
        path: path.to_path_buf(),
        detail,
    };
    if found.fields().len() != want.fields().len() {
        return Err(mismatch(format!(
            "{} columns, expected {}",
            found.fields().len(),
            want.fields().len()
        )));
    }
    for (i, (f, w)) in found.fields().iter().zip(want.fields()).enumerate() {
        if f.name() != w.name()
            || f.data_type() != w.data_type()
            || f.is_nullable() != w.is_nullable()
        {
            return Err(mismatch(format!(
                "column {i} is `{}` {:?} (nullable {}), expected `{}` {:?} (nullable {})",
                f.name(),
                f.data_type(),
                f.is_nullable(),
                w.name(),
                w.data_type(),
                w.is_nullable()
            )));
        }
    }
    Ok(())
}

/// Every file named `file_name` under `dir` (recursively, following no symlinked directories),
/// sorted by path so that reading them is deterministic.
///
/// # Errors
/// [`SchemaError::Io`] if a directory cannot be listed.
pub fn find_files(dir: &Path, file_name: &str) -> Result<Vec<PathBuf>, SchemaError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(io_err("read_dir", &d))? {
            let entry = entry.map_err(io_err("read_dir entry", &d))?;
            let kind = entry.file_type().map_err(io_err("file_type", &d))?;
            let p = entry.path();
            if kind.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == file_name) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}
