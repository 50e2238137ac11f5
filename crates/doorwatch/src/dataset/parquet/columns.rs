//! Typed views of the columns of one record batch (`Utf8` or `LargeUtf8`, `List` or
//! `LargeList` of `Float64`, timestamps of any unit).

use arrow_array::Array;
use arrow_array::cast::AsArray;
use arrow_array::types::{
    Float64Type, TimestampMicrosecondType, TimestampMillisecondType, TimestampNanosecondType,
    TimestampSecondType,
};
use arrow_array::{ArrayRef, Float64Array, GenericListArray, OffsetSizeTrait};
use jiff::Timestamp;

/// The columns of one record batch, typed.
pub(super) struct Cols<'a> {
    pub(super) id: StrCol<'a>,
    pub(super) door: StrCol<'a>,
    pub(super) dir: StrCol<'a>,
    pub(super) profile: &'a Float64Array,
    pub(super) label: StrCol<'a>,
    pub(super) lists: [ListCol<'a>; 4],
    pub(super) started_at: Option<TimeCol<'a>>,
    pub(super) ambient_c: Option<&'a Float64Array>,
}

/// A `started_at` column of any timestamp unit.
pub(super) enum TimeCol<'a> {
    S(&'a arrow_array::PrimitiveArray<TimestampSecondType>),
    Ms(&'a arrow_array::PrimitiveArray<TimestampMillisecondType>),
    Us(&'a arrow_array::PrimitiveArray<TimestampMicrosecondType>),
    Ns(&'a arrow_array::PrimitiveArray<TimestampNanosecondType>),
}

impl TimeCol<'_> {
    pub(super) fn of(a: &ArrayRef) -> Option<TimeCol<'_>> {
        a.as_primitive_opt::<TimestampNanosecondType>()
            .map(TimeCol::Ns)
            .or_else(|| {
                a.as_primitive_opt::<TimestampMicrosecondType>()
                    .map(TimeCol::Us)
            })
            .or_else(|| {
                a.as_primitive_opt::<TimestampMillisecondType>()
                    .map(TimeCol::Ms)
            })
            .or_else(|| a.as_primitive_opt::<TimestampSecondType>().map(TimeCol::S))
    }

    /// The instant of row `i`, `Ok(None)` when null, `Err` when out of jiff's range.
    pub(super) fn get(&self, i: usize) -> Result<Option<Timestamp>, String> {
        let (null, t) = match self {
            TimeCol::S(a) => (a.is_null(i), Timestamp::from_second(a.value(i))),
            TimeCol::Ms(a) => (a.is_null(i), Timestamp::from_millisecond(a.value(i))),
            TimeCol::Us(a) => (a.is_null(i), Timestamp::from_microsecond(a.value(i))),
            TimeCol::Ns(a) => (a.is_null(i), Timestamp::from_nanosecond(a.value(i).into())),
        };
        if null {
            return Ok(None);
        }
        t.map(Some)
            .map_err(|e| format!("`started_at` is out of range: {e}"))
    }
}

pub(super) enum StrCol<'a> {
    Small(&'a arrow_array::StringArray),
    Large(&'a arrow_array::LargeStringArray),
}

impl StrCol<'_> {
    pub(super) fn get(&self, i: usize) -> Option<&str> {
        match self {
            StrCol::Small(a) => (!a.is_null(i)).then(|| a.value(i)),
            StrCol::Large(a) => (!a.is_null(i)).then(|| a.value(i)),
        }
    }
}

pub(super) enum ListCol<'a> {
    Small(&'a GenericListArray<i32>, &'a Float64Array),
    Large(&'a GenericListArray<i64>, &'a Float64Array),
}

pub(super) fn list_slice<'a, O: OffsetSizeTrait>(
    l: &GenericListArray<O>,
    v: &'a Float64Array,
    i: usize,
) -> Result<&'a [f64], String> {
    if l.is_null(i) {
        return Err("is null".into());
    }
    let off = l.value_offsets();
    let (a, b) = (off[i].as_usize(), off[i + 1].as_usize());
    if v.null_count() > 0 && (a..b).any(|k| v.is_null(k)) {
        let k = (a..b).find(|&k| v.is_null(k)).unwrap_or(a) - a;
        return Err(format!("sample {k} is null"));
    }
    v.values()
        .get(a..b)
        .ok_or_else(|| "offsets out of range".to_string())
}

impl ListCol<'_> {
    pub(super) fn get(&self, i: usize) -> Result<&[f64], String> {
        match self {
            ListCol::Small(l, v) => list_slice(l, v, i),
            ListCol::Large(l, v) => list_slice(l, v, i),
        }
    }
}

pub(super) fn str_col<'a>(a: &'a ArrayRef) -> Option<StrCol<'a>> {
    a.as_string_opt::<i32>()
        .map(StrCol::Small)
        .or_else(|| a.as_string_opt::<i64>().map(StrCol::Large))
}

pub(super) fn list_col<'a>(a: &'a ArrayRef) -> Option<ListCol<'a>> {
    if let Some(l) = a.as_list_opt::<i32>() {
        return l
            .values()
            .as_primitive_opt::<Float64Type>()
            .map(|v| ListCol::Small(l, v));
    }
    a.as_list_opt::<i64>().and_then(|l| {
        l.values()
            .as_primitive_opt::<Float64Type>()
            .map(|v| ListCol::Large(l, v))
    })
}
