//! A row type declared once: [`parquet_row!`] declares the struct of one Parquet file's rows and
//! derives its [`super::ParquetTable`] (columns, file name, reading) from the fields, each field
//! written and read by its type's [`StoredField`] impl. A table states only its fields, in file
//! order, and the columns computed from a row (`derived`, written and not read back). A group of
//! columns that several rows share is a struct of its own, declared by [`stored_struct!`].

use controllers::{Lesion, ModelSpec};
use experiment::RunStatus;
use plant::Task;

use super::column::ColumnList;
use super::condition::Condition;
use super::metrics::MetricsRow;
use super::read::Columns;
use super::run_key::RunKey;
use crate::error::SchemaError;

/// How a row field of this type is stored: the column(s) it appends to a [`ColumnList`] and how
/// it is read back from a batch ([`Columns`]).
///
/// A one-column type is stored under the field's name; a group of columns ([`RunKey`],
/// [`MetricsRow`], [`ModelSpec`] as `model` and `delay_steps`, …) under its own column names.
pub(crate) trait StoredField: Sized {
    /// Appends the column(s) of the field `name` that `get` finds in a row.
    fn append<R: 'static>(
        list: ColumnList<R>,
        name: &'static str,
        get: impl for<'a> Fn(&'a R) -> &'a Self + Copy + 'static,
    ) -> ColumnList<R>;

    /// The field's values, one per row of the batch.
    ///
    /// # Errors
    /// [`SchemaError::SchemaMismatch`] for a missing column, [`SchemaError::BadValue`] for a value
    /// the type cannot hold.
    fn read(columns: &Columns<'_>, name: &'static str) -> Result<Vec<Self>, SchemaError>;
}

/// Implements [`StoredField`] for each `$t`: `$append` adds the column(s) of the field `$name`
/// that `$get` finds in a row to `$list`, and `$read` reads the field `$read_name` back from
/// `$columns`. A group of columns ignores the name (`_name`).
macro_rules! stored_field {
    ($(
        $(#[$doc:meta])*
        $t:ty {
            append($list:ident, $name:ident, $get:ident) => $append:expr,
            read($columns:ident, $read_name:ident) => $read:expr $(,)?
        }
    )*) => {$(
        $(#[$doc])*
        impl $crate::schema::StoredField for $t {
            fn append<R: 'static>(
                $list: $crate::schema::ColumnList<R>,
                $name: &'static str,
                $get: impl for<'a> Fn(&'a R) -> &'a Self + Copy + 'static,
            ) -> $crate::schema::ColumnList<R> {
                $append
            }

            fn read(
                $columns: &$crate::schema::Columns<'_>,
                $read_name: &'static str,
            ) -> Result<Vec<Self>, $crate::error::SchemaError> {
                $read
            }
        }
    )*};
}

pub(crate) use stored_field;

/// [`stored_field!`] for the one-column types: each stored as the
/// [`ColumnValue`](super::column::ColumnValue) of its value (or of `$write` applied to it) and
/// read back by its [`Columns`] reader `$read`.
macro_rules! stored_as_column {
    ($($t:ty => $read:ident $(as $write:expr)?),* $(,)?) => {$(
        stored_field! {
            $t {
                append(list, name, get) => list.column(name, move |r| {
                    let value = *get(r);
                    $( let value = ($write)(value); )?
                    value
                }),
                read(columns, name) => columns.$read(name),
            }
        }
    )*};
}

stored_as_column! {
    f64 => f64,
    Option<f64> => opt_f64,
    i64 => i64,
    Option<i64> => opt_i64,
    u64 => u64,
    bool => bool,
    Option<bool> => opt_bool,
    // Counts and indices, stored as Int64 and read back range-checked.
    u32 => u32 as i64::from,
    Option<u32> => opt_u32 as |v: Option<u32>| v.map(i64::from),
    usize => usize as |v: usize| v as i64,
}

/// [`stored_field!`] for text: the type as a required Utf8 column of its `as_str` and `Option`
/// of it as a nullable one, read back by `$parse`. A text-valued type declared in this crate
/// invokes it beside its own definition, so that this module names none of the row modules'
/// types: they depend on it, not it on them.
macro_rules! stored_as_text {
    ($($t:ty => $parse:expr),* $(,)?) => {$(
        $crate::schema::stored_field! {
            $t {
                append(list, name, get) => list.text(name, move |r| get(r).as_str()),
                read(columns, name) => columns.parsed(name, $parse),
            }
            Option<$t> {
                append(list, name, get) => list.column(name, move |r| {
                    get(r).as_ref().map(|v| v.as_str().to_string())
                }),
                read(columns, name) => columns.opt_parsed(name, $parse),
            }
        }
    )*};
}

stored_as_text! {
    String => |s: &str| Some(s.to_string()),
    Condition => Condition::parse,
    Lesion => |s: &str| s.parse::<Lesion>().ok(),
    RunStatus => |s: &str| s.parse::<RunStatus>().ok(),
    Task => |s: &str| [Task::Reach, Task::Hold].into_iter().find(|t| t.as_str() == s),
}

pub(crate) use stored_as_text;

// The groups of columns with names of their own.
stored_field! {
    /// The six identity columns `run_id` … `seed`.
    RunKey {
        append(list, _name, get) => list.run_key(get),
        read(columns, _name) => columns.run_keys(),
    }
    /// Every column of `metrics.parquet`.
    MetricsRow {
        append(list, _name, get) => list.metrics(get),
        read(columns, _name) => MetricsRow::from_columns(columns),
    }
    /// Columns `model` (Utf8) and `delay_steps` (Int64, null unless `bilateral_cc`).
    ModelSpec {
        append(list, _name, get) => list
            .text("model", move |r| get(r).name())
            .column("delay_steps", move |r| get(r).delay_steps().map(|d| d as i64)),
        read(columns, _name) => columns.models(),
    }
    /// Columns `model` and `delay_steps` as for [`ModelSpec`], both null for `None`.
    Option<ModelSpec> {
        append(list, _name, get) => list
            .column("model", move |r| get(r).map(|m| m.name().to_string()))
            .column("delay_steps", move |r| {
                get(r).and_then(|m| m.delay_steps()).map(|d| d as i64)
            }),
        read(columns, _name) => columns.opt_models(),
    }
}

/// Declares a struct whose fields (every one `pub`) are stored one after the other, each under its
/// own name by its type's [`StoredField`], and implements [`StoredField`] for the struct: a group
/// of columns named by its fields (the name of a field of the struct's type is not used).
macro_rules! stored_struct {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $( $(#[$field_meta:meta])* $field:ident: $ty:ty ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name {
            $( $(#[$field_meta])* pub $field: $ty, )+
        }

        impl $crate::schema::StoredField for $name {
            fn append<R: 'static>(
                list: $crate::schema::ColumnList<R>,
                _name: &'static str,
                get: impl for<'a> Fn(&'a R) -> &'a Self + Copy + 'static,
            ) -> $crate::schema::ColumnList<R> {
                $(
                    let list = <$ty as $crate::schema::StoredField>::append(
                        list,
                        stringify!($field),
                        move |r| &get(r).$field,
                    );
                )+
                list
            }

            fn read(
                columns: &$crate::schema::Columns<'_>,
                _name: &'static str,
            ) -> Result<Vec<Self>, $crate::error::SchemaError> {
                $(
                    let mut $field = <$ty as $crate::schema::StoredField>::read(
                        columns,
                        stringify!($field),
                    )?
                    .into_iter();
                )+
                Ok((0..columns.batch.num_rows())
                    .map(|_| Self {
                        $( $field: $field.next().expect("one value per row"), )+
                    })
                    .collect())
            }
        }
    };
}

pub(crate) use stored_struct;

/// Declares a row struct as [`stored_struct!`] and its [`ParquetTable`](super::ParquetTable): the
/// file name after `in`, the fields' columns in order, then the `derived` columns, each computed
/// from the row by its closure (written, not read back).
///
/// ```ignore
/// parquet_row! {
///     /// One row of `example.parquet`.
///     #[derive(Debug, Clone, PartialEq)]
///     pub struct ExampleRow in "example.parquet" {
///         /// The run's identity columns.
///         key: RunKey,
///         /// A count.
///         n: usize,
///     }
///     derived { twice = |r: &ExampleRow| 2 * r.n as i64 }
/// }
/// ```
macro_rules! parquet_row {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident in $file:literal { $($fields:tt)+ }
        $( derived { $( $column:ident = $get:expr ),+ $(,)? } )?
    ) => {
        $crate::schema::stored_struct! {
            $(#[$meta])*
            $vis struct $name { $($fields)+ }
        }

        impl $crate::schema::ParquetTable for $name {
            const FILE_NAME: &'static str = $file;

            fn columns() -> $crate::schema::ColumnList<Self> {
                let list = <Self as $crate::schema::StoredField>::append(
                    $crate::schema::ColumnList::<Self>::new(),
                    $file,
                    |r: &Self| r,
                );
                $($( let list = list.column(stringify!($column), $get); )+)?
                list
            }

            fn from_batch(
                batch: &::arrow_array::RecordBatch,
                path: &::std::path::Path,
            ) -> Result<Vec<Self>, $crate::error::SchemaError> {
                <Self as $crate::schema::StoredField>::read(
                    &$crate::schema::Columns::new(batch, path),
                    $file,
                )
            }
        }
    };
}

pub(crate) use parquet_row;
