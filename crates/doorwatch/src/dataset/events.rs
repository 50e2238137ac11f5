//! Maintenance events of doors: the CSV `door_id,at,kind[,note]` (format version 2).
//!
//! One row per event: the door, when (RFC 3339 with `Z` or an offset, see
//! [`parse_time`]), what (`maintenance`, `replacement` or `inspection`) and optionally a
//! free-text note. The text rules are those of every small CSV of the format
//! (docs/format.md): UTF-8, no quoting, no empty lines, errors with file:line:column.

use super::text::{check_field_count, check_header, check_name, parse_err, records, shown};
use super::writer::check_field as check_text_field;
use super::{DatasetError, format_time, io_err, parse_time, read_file_into};
use jiff::Timestamp;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::str::FromStr;

/// The header of an events file without notes.
pub const EVENTS_HEADER: &str = "door_id,at,kind";
/// The header of an events file with notes.
pub const EVENTS_HEADER_NOTE: &str = "door_id,at,kind,note";
/// Names of the columns of an events file with notes, in order.
pub const EVENTS_COLUMNS: [&str; 4] = ["door_id", "at", "kind", "note"];

/// What was done to a door.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventKind {
    /// Routine maintenance (cleaning, lubrication, adjustment).
    Maintenance,
    /// A part (or the drive) was replaced.
    Replacement,
    /// An inspection without intervention.
    Inspection,
}

impl EventKind {
    /// Every kind, in the order of the format's documentation.
    pub const ALL: [EventKind; 3] = [
        EventKind::Maintenance,
        EventKind::Replacement,
        EventKind::Inspection,
    ];

    /// `"maintenance"`, `"replacement"` or `"inspection"`, as written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Maintenance => "maintenance",
            EventKind::Replacement => "replacement",
            EventKind::Inspection => "inspection",
        }
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for EventKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        EventKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "expected `maintenance`, `replacement` or `inspection`, found {}",
                    shown(s.as_bytes())
                )
            })
    }
}

/// One maintenance event of a door.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// The door, as in the operations' `door_id`.
    pub door_id: String,
    /// When it happened (an instant).
    pub at: Timestamp,
    /// What was done.
    pub kind: EventKind,
    /// Free text, `None` when empty or absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Parses an events CSV (named `path` in errors): header exactly [`EVENTS_HEADER`] or
/// [`EVENTS_HEADER_NOTE`]; per row a non-empty `door_id`, an RFC 3339 `at`, a `kind`
/// of [`EventKind`], and with the fourth column a `note` (empty = none); no leading or
/// trailing white space in any field. Fails on the first problem. The events are
/// returned sorted by door and time; events of one door at the same time keep the
/// order of the file.
pub fn parse_events_csv(bytes: &[u8], path: &Path) -> Result<Vec<Event>, DatasetError> {
    let body = super::text::strip_bom(bytes);
    let first = body.split(|&c| c == b'\n').next().unwrap_or(b"");
    let first = first.strip_suffix(b"\r").unwrap_or(first);
    let with_note = first.starts_with(b"door_id,at,kind,");
    let (header, names) = if with_note {
        (EVENTS_HEADER_NOTE, &EVENTS_COLUMNS[..])
    } else {
        (EVENTS_HEADER, &EVENTS_COLUMNS[..3])
    };
    if let Ok(line) = std::str::from_utf8(first)
        && !line.is_empty()
        && !line.contains('\r')
    {
        check_header(line, header, path).map_err(|mut e| {
            if let DatasetError::Parse { message, .. } = &mut e {
                message.push_str(&format!(" (or `{EVENTS_HEADER_NOTE}`)"));
            }
            e
        })?;
    }
    let mut out = Vec::new();
    for rec in records(bytes, path, header)? {
        let rec = rec.map_err(|(_, e)| e)?;
        check_field_count(&rec, names, path)?;
        let f = &rec.fields;
        let l = rec.line;
        let door_id = check_name(f[0], "door_id", l, 1, path, false)?;
        if f[1].is_empty() {
            return Err(parse_err(
                path,
                l,
                2,
                "`at` is empty, expected an RFC 3339 time such as 2026-01-05T07:31:12Z",
            ));
        }
        let at = parse_time(f[1]).map_err(|m| {
            parse_err(
                path,
                l,
                2,
                format!("`at` is {}: {m}", shown(f[1].as_bytes())),
            )
        })?;
        let kind: EventKind = f[2]
            .parse()
            .map_err(|m: String| parse_err(path, l, 3, format!("`kind`: {m}")))?;
        let note = match f.get(3) {
            Some(n) => check_name(n, "note", l, 4, path, true)?,
            None => "",
        };
        out.push(Event {
            door_id: door_id.to_string(),
            at,
            kind,
            note: (!note.is_empty()).then(|| note.to_string()),
        });
    }
    out.sort_by(|a, b| a.door_id.cmp(&b.door_id).then(a.at.cmp(&b.at)));
    Ok(out)
}

/// Reads an events file (see [`parse_events_csv`]).
pub fn read_events(path: impl AsRef<Path>) -> Result<Vec<Event>, DatasetError> {
    let path = path.as_ref();
    let mut bytes = Vec::new();
    read_file_into(path, &mut bytes)?;
    parse_events_csv(&bytes, path)
}

/// Writes events as CSV to `path`, in the order given: the header [`EVENTS_HEADER`],
/// or [`EVENTS_HEADER_NOTE`] when some event has a note; `at` as RFC 3339 in UTC
/// ([`format_time`]). Refuses what [`parse_events_csv`] would reject (an empty
/// `door_id`, a comma, quote or line break, surrounding white space), writing nothing.
pub fn write_events_csv(path: impl AsRef<Path>, events: &[Event]) -> Result<(), DatasetError> {
    let path = path.as_ref();
    for (k, e) in events.iter().enumerate() {
        let invalid = |message: String| DatasetError::Invalid {
            context: format!("event {} (door `{}`)", k + 1, e.door_id),
            message,
        };
        if e.door_id.is_empty() {
            return Err(invalid("`door_id` is empty".into()));
        }
        check_text_field("door_id", &e.door_id).map_err(invalid)?;
        if let Some(n) = &e.note {
            check_text_field("note", n).map_err(invalid)?;
        }
    }
    let with_note = events
        .iter()
        .any(|e| e.note.as_deref().is_some_and(|n| !n.is_empty()));
    let mut w = BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
    let mut write = || -> std::io::Result<()> {
        writeln!(
            w,
            "{}",
            if with_note {
                EVENTS_HEADER_NOTE
            } else {
                EVENTS_HEADER
            }
        )?;
        for e in events {
            write!(w, "{},{},{}", e.door_id, format_time(e.at), e.kind)?;
            if with_note {
                write!(w, ",{}", e.note.as_deref().unwrap_or(""))?;
            }
            writeln!(w)?;
        }
        w.flush()
    };
    write().map_err(io_err(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<Event>, DatasetError> {
        parse_events_csv(text.as_bytes(), Path::new("events.csv"))
    }

    fn ts(s: &str) -> Timestamp {
        s.parse().unwrap_or_else(|e| panic!("{e}"))
    }

    /// The error's `line:column` and that its message contains `what`.
    fn err_at(text: &str, line: usize, column: usize, what: &str) {
        let e = parse(text)
            .err()
            .unwrap_or_else(|| panic!("accepted {text:?}"));
        let s = e.to_string();
        assert_eq!((e.line(), e.column()), (Some(line), Some(column)), "{s}");
        assert!(s.starts_with("events.csv:"), "{s}");
        assert!(s.contains(what), "{s}");
    }

    #[test]
    fn reads_both_headers_sorted_by_door_then_time() {
        let ev = parse(
            "door_id,at,kind\nT02-D1,2026-01-05T07:00:00Z,inspection\n\
             T01-D3,2026-02-01T10:00:00+01:00,replacement\nT01-D3,2026-01-20T08:00:00Z,maintenance\n",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let got: Vec<(&str, EventKind)> = ev.iter().map(|e| (e.door_id.as_str(), e.kind)).collect();
        assert_eq!(
            got,
            [
                ("T01-D3", EventKind::Maintenance),
                ("T01-D3", EventKind::Replacement),
                ("T02-D1", EventKind::Inspection)
            ]
        );
        assert_eq!(ev[1].at, ts("2026-02-01T09:00:00Z"));
        assert!(ev.iter().all(|e| e.note.is_none()));
        let ev = parse(
            "\u{feff}door_id,at,kind,note\r\nD1,2026-01-05T07:00:00Z,maintenance,\r\n\
             D1,2026-01-05T07:00:00Z,inspection,rollers greased",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(ev.len(), 2);
        // Same door and time: the order of the file is kept.
        assert_eq!(ev[0].kind, EventKind::Maintenance);
        assert_eq!(ev[0].note, None);
        assert_eq!(ev[1].note.as_deref(), Some("rollers greased"));
    }

    #[test]
    fn every_error_names_line_and_column() {
        let h = "door_id,at,kind\n";
        err_at("", 1, 1, "empty file");
        err_at("door,at,kind\n", 1, 1, "expected `door_id`");
        err_at("door_id,at,kind,notes\n", 1, 4, "expected `note`");
        err_at("door_id,at\n", 1, 3, "`kind` is missing");
        err_at("door_id,at,kind,note,x\n", 1, 5, "extra column");
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z\n"),
            2,
            3,
            "`kind` is missing",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z,maintenance,x\n"),
            2,
            4,
            "4 fields",
        );
        err_at(
            &format!("{h},2026-01-05T07:00:00Z,maintenance\n"),
            2,
            1,
            "`door_id` is empty",
        );
        err_at(
            &format!("{h} D1,2026-01-05T07:00:00Z,maintenance\n"),
            2,
            1,
            "white space",
        );
        err_at(
            &format!("{h}D1,,maintenance\n"),
            2,
            2,
            "such as 2026-01-05T07:31:12Z",
        );
        err_at(
            &format!("{h}D1,2026-01-05 7h,maintenance\n"),
            2,
            2,
            "RFC 3339",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00,maintenance\n"),
            2,
            2,
            "offset",
        );
        err_at(
            &format!("{h}D1,2026-13-05T07:00:00Z,maintenance\n"),
            2,
            2,
            "RFC 3339",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z,repair\n"),
            2,
            3,
            "found `repair`",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z,Maintenance\n"),
            2,
            3,
            "expected `maintenance`",
        );
        err_at(
            "door_id,at,kind,note\nD1,2026-01-05T07:00:00Z,maintenance, greased\n",
            2,
            4,
            "white space",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z,\"maintenance\"\n"),
            2,
            3,
            "quot",
        );
        err_at(
            &format!("{h}\nD1,2026-01-05T07:00:00Z,maintenance\n"),
            2,
            1,
            "empty line",
        );
        err_at(
            &format!("{h}D1,2026-01-05T07:00:00Z,maint\renance\n"),
            2,
            3,
            "carriage return",
        );
        let e = parse_events_csv(b"door_id,at,kind\nD\xff,x,y\n", Path::new("events.csv"));
        let s = e.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(s.contains("events.csv:2:1: invalid UTF-8"), "{s}");
    }

    #[test]
    fn kind_round_trips_through_text_and_serde() {
        for k in EventKind::ALL {
            assert_eq!(k.as_str().parse::<EventKind>(), Ok(k));
            let j = serde_json::to_string(&k).unwrap_or_default();
            assert_eq!(j, format!("\"{}\"", k.as_str()));
        }
    }

    #[test]
    fn write_then_read_gives_the_events_back() {
        let dir = std::env::temp_dir().join(format!("doorwatch-events-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let path = dir.join("events.csv");
        let mut ev = vec![
            Event {
                door_id: "T01-D3".into(),
                at: ts("2026-01-05T08:31:12.25+01:00"),
                kind: EventKind::Replacement,
                note: Some("new drive nut".into()),
            },
            Event {
                door_id: "T01-D4".into(),
                at: ts("2026-01-06T00:00:00Z"),
                kind: EventKind::Inspection,
                note: None,
            },
        ];
        write_events_csv(&path, &ev).unwrap_or_else(|e| panic!("{e}"));
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(
            text,
            "door_id,at,kind,note\nT01-D3,2026-01-05T07:31:12.25Z,replacement,new drive nut\n\
             T01-D4,2026-01-06T00:00:00Z,inspection,\n"
        );
        assert_eq!(read_events(&path).unwrap_or_else(|e| panic!("{e}")), ev);
        // Without notes: the three-column header.
        ev[0].note = None;
        write_events_csv(&path, &ev).unwrap_or_else(|e| panic!("{e}"));
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(text.starts_with("door_id,at,kind\nT01-D3,2026-01-05T07:31:12.25Z,replacement\n"));
        assert_eq!(read_events(&path).unwrap_or_else(|e| panic!("{e}")), ev);
        // What the reader would reject is refused.
        ev[1].note = Some("a, b".into());
        let e = write_events_csv(&path, &ev)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("event 2") && e.contains("comma"), "{e}");
        ev[1].note = None;
        ev[1].door_id = String::new();
        let e = write_events_csv(&path, &ev)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("`door_id` is empty"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
