//! [`ColumnList`]: the columns of a table as it is written (per column its name, Arrow type,
//! nullability, and how a row gives its value). Each row type lists its columns once
//! ([`super::ParquetTable::columns`]); the file's schema and its record batches are both made from
//! that list, so the two cannot drift apart.

use std::sync::Arc;

use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};

use super::run_key::RunKey;
use crate::error::SchemaError;

/// A Rust value type a column can hold; it fixes the column's Arrow type and nullability
/// (`Option<T>` is the nullable column of `T`).
pub(crate) trait ColumnValue: Sized {
    /// The Arrow type.
    const DATA_TYPE: DataType;
    /// Whether the column may hold nulls.
    const NULLABLE: bool;
    /// The values as one Arrow array.
    fn array(values: impl Iterator<Item = Self>) -> ArrayRef;
}

/// `ColumnValue` for each `$t`: Arrow type `$data_type`, nullability `$nullable`, and the array
/// `$array` makes of the `$values` iterator.
macro_rules! column_value {
    ($( $(#[$doc:meta])* $t:ty => $data_type:ident, $nullable:literal, |$values:ident| $array:expr; )*) => {$(
        $(#[$doc])*
        impl ColumnValue for $t {
            const DATA_TYPE: DataType = DataType::$data_type;
            const NULLABLE: bool = $nullable;
            fn array($values: impl Iterator<Item = Self>) -> ArrayRef {
                Arc::new($array)
            }
        }
    )*};
}

column_value! {
    i64 => Int64, false, |values| Int64Array::from_iter_values(values);
    Option<i64> => Int64, true, |values| Int64Array::from_iter(values);
    u64 => UInt64, false, |values| UInt64Array::from_iter_values(values);
    f64 => Float64, false, |values| Float64Array::from_iter_values(values);
    /// Null where the value is `None` or not finite: never NaN in a file.
    Option<f64> => Float64, true, |values| {
        Float64Array::from_iter(values.map(|v| v.filter(|x| x.is_finite())))
    };
    Option<String> => Utf8, true, |values| StringArray::from_iter(values);
    bool => Boolean, false, |values| BooleanArray::from_iter(values.map(Some));
    Option<bool> => Boolean, true, |values| BooleanArray::from_iter(values);
}

/// How a column's array is made from the rows.
type ArrayOf<R> = Box<dyn Fn(&[R]) -> ArrayRef>;

/// One column of a table of `R` rows, as written: its field and how the rows give its array.
struct Column<R> {
    field: Field,
    array: ArrayOf<R>,
}

/// The columns of a table of `R` rows, in file order (built inside this crate only, one
/// column per call: `ColumnList::<Row>::new().text("run_id", |r| &r.run_id).column("n", |r| r.n)…`).
pub struct ColumnList<R> {
    columns: Vec<Column<R>>,
}

impl<R: 'static> ColumnList<R> {
    /// No columns.
    pub(crate) fn new() -> Self {
        Self {
            columns: Vec::new(),
        }
    }

    /// Appends a required Utf8 column.
    pub(crate) fn text(
        mut self,
        name: &'static str,
        get: impl for<'a> Fn(&'a R) -> &'a str + 'static,
    ) -> Self {
        self.columns.push(Column {
            field: Field::new(name, DataType::Utf8, false),
            array: Box::new(move |rows| {
                Arc::new(StringArray::from_iter_values(rows.iter().map(&get)))
            }),
        });
        self
    }

    /// Appends a column of the values `get` gives; their type `T` fixes the Arrow type and the
    /// nullability ([`ColumnValue`]).
    pub(crate) fn column<T: ColumnValue>(
        mut self,
        name: &'static str,
        get: impl Fn(&R) -> T + 'static,
    ) -> Self {
        self.columns.push(Column {
            field: Field::new(name, T::DATA_TYPE, T::NULLABLE),
            array: Box::new(move |rows| T::array(rows.iter().map(&get))),
        });
        self
    }

    /// Appends the six identity columns `run_id, model, delay_steps, energy_lambda, noise_k,
    /// seed` of the [`RunKey`] that `key` finds in a row.
    pub(crate) fn run_key(
        self,
        key: impl for<'a> Fn(&'a R) -> &'a RunKey + Copy + 'static,
    ) -> Self {
        self.text("run_id", move |r| key(r).run_id.as_str())
            .text("model", move |r| key(r).model.name())
            .column("delay_steps", move |r| {
                key(r).model.delay_steps().map(|d| d as i64)
            })
            .column("energy_lambda", move |r| key(r).energy_lambda)
            .column("noise_k", move |r| key(r).noise_k)
            .column("seed", move |r| key(r).seed)
    }

    /// The Arrow schema of the columns, in order.
    pub(crate) fn schema(&self) -> SchemaRef {
        Arc::new(Schema::new(
            self.columns
                .iter()
                .map(|c| c.field.clone())
                .collect::<Vec<_>>(),
        ))
    }

    /// `rows` as one record batch of these columns (`table` names the file in an error).
    ///
    /// # Errors
    /// [`SchemaError::Arrow`] if arrow rejects the columns.
    pub(crate) fn batch(
        &self,
        table: &'static str,
        rows: &[R],
    ) -> Result<RecordBatch, SchemaError> {
        let arrays = self.columns.iter().map(|c| (c.array)(rows)).collect();
        RecordBatch::try_new(self.schema(), arrays)
            .map_err(|source| SchemaError::Arrow { table, source })
    }
}
