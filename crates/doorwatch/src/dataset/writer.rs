use super::{
    Answer, DatasetError, DatasetInfo, Direction, Operation, Stroke, Truth, format_time, io_err,
};
use std::collections::HashSet;
use std::fs::{self, File};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The exact header of `manifest.csv`.
pub const MANIFEST_HEADER: &str = "operation_id,door_id,direction,profile_s,label,file";
/// The exact header of a stroke CSV.
pub const STROKE_HEADER: &str = "time_s,current_a,voltage_v,angle_rad";
/// The exact header of `truth.csv`.
pub const TRUTH_HEADER: &str = "operation_id,direction,J,alpha,beta,Ke";
/// The exact header of `answers.csv`.
pub const ANSWERS_HEADER: &str = "operation_id,label,severity";

/// Writes one stroke as CSV (header [`STROKE_HEADER`]); floats in shortest round-trip
/// form, so that reading gives back the same bits.
pub fn write_stroke_csv<W: Write>(mut w: W, s: &Stroke) -> std::io::Result<()> {
    w.write_all(STROKE_HEADER.as_bytes())?;
    w.write_all(b"\n")?;
    let mut b = ryu::Buffer::new();
    let mut line = Vec::with_capacity(96);
    for k in 0..s.len() {
        line.clear();
        for (c, v) in [s.time_s[k], s.current_a[k], s.voltage_v[k], s.angle_rad[k]]
            .into_iter()
            .enumerate()
        {
            if c > 0 {
                line.push(b',');
            }
            line.extend_from_slice(b.format(v).as_bytes());
        }
        line.push(b'\n');
        w.write_all(&line)?;
    }
    Ok(())
}

/// A manifest field must not hold a separator, a quote or a line break, nor start or end
/// with white space (the reader rejects all of these).
pub(crate) fn check_field(name: &str, value: &str) -> Result<(), String> {
    if value.contains([',', '"', '\n', '\r']) {
        return Err(format!(
            "`{name}` `{value}` holds a comma, quote or line break"
        ));
    }
    if value.trim() != value {
        return Err(format!(
            "`{name}` `{value}` has leading or trailing white space"
        ));
    }
    Ok(())
}

/// A file name safe on every file system for an operation id.
fn file_stem(operation_id: &str) -> String {
    operation_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// One manifest row: the six required fields (joined by commas) and the optional values.
struct ManifestRow {
    required: String,
    started_at: Option<jiff::Timestamp>,
    ambient_c: Option<f64>,
}

/// Writes a dataset folder operation by operation (bounded memory: the strokes are
/// written as they come; only the manifest rows, a few dozen bytes each, are kept).
///
/// Stroke files go to `strokes/<stem>_<direction>.csv`, where the stem is the operation
/// id with every character other than ASCII letters, digits, `-`, `_` and `.` replaced by
/// `_`; if two ids give the same stem (also ignoring case, for case-insensitive file
/// systems), the later one gets `~2`, `~3`, … appended. `truth.csv` and
/// `answers.csv` are written only if some operation comes with truth or an answer.
/// The manifest's optional columns `started_at` and `ambient_c` are written only if some
/// operation has that value (empty for the others), after the six required columns: as
/// long as no operation has one, the manifest rows are written as they come (a dataset
/// without them is byte for byte a format-version-1 dataset); once one has, the manifest
/// is written again in full by [`DatasetWriter::finish`]. Call
/// [`DatasetWriter::finish`] to flush; a writer dropped without it may leave buffered
/// rows unwritten.
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: BufWriter<File>,
    /// Every manifest row so far, for the rewrite with optional columns.
    rows: Vec<ManifestRow>,
    /// Some operation has `started_at` / `ambient_c`.
    has_started_at: bool,
    has_ambient_c: bool,
    truth: Option<BufWriter<File>>,
    answers: Option<BufWriter<File>>,
    operations: usize,
    ids: HashSet<String>,
    stems: HashSet<String>,
}

impl DatasetWriter {
    /// Creates `dir` (and `dir/strokes`) and an empty manifest. Fails if `dir` already
    /// holds a `manifest.csv`, so that a dataset is never silently mixed with another.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let dir = dir.as_ref().to_path_buf();
        let strokes = dir.join("strokes");
        fs::create_dir_all(&strokes).map_err(io_err(&strokes))?;
        let mpath = dir.join("manifest.csv");
        if mpath.exists() {
            return Err(DatasetError::Invalid {
                context: mpath.display().to_string(),
                message: "already exists; choose an empty folder".into(),
            });
        }
        let mut manifest = BufWriter::new(File::create(&mpath).map_err(io_err(&mpath))?);
        writeln!(manifest, "{MANIFEST_HEADER}").map_err(io_err(&mpath))?;
        Ok(Self {
            dir,
            manifest,
            rows: Vec::new(),
            has_started_at: false,
            has_ambient_c: false,
            truth: None,
            answers: None,
            operations: 0,
            ids: HashSet::new(),
            stems: HashSet::new(),
        })
    }

    /// The folder written to.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of operations written so far.
    pub fn operations(&self) -> usize {
        self.operations
    }

    /// Writes `dataset.toml`.
    pub fn write_info(&mut self, info: &DatasetInfo) -> Result<(), DatasetError> {
        let path = self.dir.join("dataset.toml");
        let text = toml::to_string(info).map_err(|e| DatasetError::Invalid {
            context: path.display().to_string(),
            message: e.to_string(),
        })?;
        fs::write(&path, text).map_err(io_err(&path))
    }

    /// Writes one operation's two stroke files and manifest rows, and optionally its
    /// truth rows (one per direction) and answer.
    pub fn write_operation(
        &mut self,
        op: &Operation,
        truth: Option<&[Truth]>,
        answer: Option<&Answer>,
    ) -> Result<(), DatasetError> {
        let context = || format!("operation `{}`", op.operation_id);
        let invalid = |message: String| DatasetError::Invalid {
            context: context(),
            message,
        };
        // What the reader rejects, the writer refuses to write.
        op.validate().map_err(invalid)?;
        let label = op.label.as_deref().unwrap_or("");
        for (name, field) in [
            ("operation_id", op.operation_id.as_str()),
            ("door_id", op.door_id.as_str()),
            ("label", label),
        ] {
            check_field(name, field).map_err(invalid)?;
        }
        if let Some(rows) = truth {
            for t in rows {
                if t.operation_id != op.operation_id {
                    return Err(invalid(format!(
                        "a truth row names operation `{}`",
                        t.operation_id
                    )));
                }
                if ![t.j, t.alpha, t.beta, t.ke].iter().all(|v| v.is_finite()) {
                    return Err(invalid(format!(
                        "truth of the {} stroke is not finite",
                        t.direction
                    )));
                }
            }
            for d in Direction::BOTH {
                if rows.iter().filter(|t| t.direction == d).count() > 1 {
                    return Err(invalid(format!("two truth rows for the {d} stroke")));
                }
            }
        }
        if let Some(a) = answer {
            if a.operation_id != op.operation_id {
                return Err(invalid(format!(
                    "the answer names operation `{}`",
                    a.operation_id
                )));
            }
            if a.label.is_empty() {
                return Err(invalid("the answer's label is empty".into()));
            }
            check_field("answer label", &a.label).map_err(invalid)?;
            if !(0.0..=1.0).contains(&a.severity) {
                return Err(invalid(format!(
                    "severity {} is outside [0, 1]",
                    a.severity
                )));
            }
        }
        if self.ids.contains(&op.operation_id) {
            return Err(invalid(
                "written twice: operation ids must be unique in a dataset".into(),
            ));
        }
        self.ids.insert(op.operation_id.clone());
        let base = file_stem(&op.operation_id);
        let mut stem = base.clone();
        let mut k = 1;
        while !self.stems.insert(stem.to_ascii_lowercase()) {
            k += 1;
            stem = format!("{base}~{k}");
        }
        let label = op.label.as_deref().unwrap_or("");
        let mpath = self.dir.join("manifest.csv");
        for d in Direction::BOTH {
            let rel = format!("strokes/{stem}_{d}.csv");
            let path = self.dir.join(&rel);
            let mut w =
                BufWriter::with_capacity(1 << 16, File::create(&path).map_err(io_err(&path))?);
            write_stroke_csv(&mut w, op.strokes.get(d)).map_err(io_err(&path))?;
            w.flush().map_err(io_err(&path))?;
            let required = format!(
                "{},{},{},{},{},{}",
                op.operation_id,
                op.door_id,
                d,
                ryu::Buffer::new().format(op.profile_s),
                label,
                rel
            );
            self.has_started_at |= op.started_at.is_some();
            self.has_ambient_c |= op.ambient_c.is_some();
            if !(self.has_started_at || self.has_ambient_c) {
                writeln!(self.manifest, "{required}").map_err(io_err(&mpath))?;
            }
            self.rows.push(ManifestRow {
                required,
                started_at: op.started_at,
                ambient_c: op.ambient_c,
            });
        }
        if let Some(rows) = truth {
            let path = self.dir.join("truth.csv");
            if self.truth.is_none() {
                let mut w = BufWriter::new(File::create(&path).map_err(io_err(&path))?);
                writeln!(w, "{TRUTH_HEADER}").map_err(io_err(&path))?;
                self.truth = Some(w);
            }
            if let Some(w) = self.truth.as_mut() {
                let mut b = ryu::Buffer::new();
                for t in rows {
                    let mut line = format!("{},{}", t.operation_id, t.direction);
                    for v in [t.j, t.alpha, t.beta, t.ke] {
                        line.push(',');
                        line.push_str(b.format(v));
                    }
                    writeln!(w, "{line}").map_err(io_err(&path))?;
                }
            }
        }
        if let Some(a) = answer {
            let path = self.dir.join("answers.csv");
            if self.answers.is_none() {
                let mut w = BufWriter::new(File::create(&path).map_err(io_err(&path))?);
                writeln!(w, "{ANSWERS_HEADER}").map_err(io_err(&path))?;
                self.answers = Some(w);
            }
            if let Some(w) = self.answers.as_mut() {
                writeln!(
                    w,
                    "{},{},{}",
                    a.operation_id,
                    a.label,
                    ryu::Buffer::new().format(a.severity)
                )
                .map_err(io_err(&path))?;
            }
        }
        self.operations += 1;
        Ok(())
    }

    /// Flushes every file.
    pub fn finish(mut self) -> Result<(), DatasetError> {
        let m = self.dir.join("manifest.csv");
        if self.has_started_at || self.has_ambient_c {
            self.rewrite_manifest().map_err(io_err(&m))?;
        }
        self.manifest.flush().map_err(io_err(&m))?;
        if let Some(w) = self.truth.as_mut() {
            w.flush().map_err(io_err(&self.dir.join("truth.csv")))?;
        }
        if let Some(w) = self.answers.as_mut() {
            w.flush().map_err(io_err(&self.dir.join("answers.csv")))?;
        }
        Ok(())
    }

    /// Writes the whole manifest again, with the optional columns some operation has.
    fn rewrite_manifest(&mut self) -> std::io::Result<()> {
        self.manifest.flush()?;
        let f = self.manifest.get_mut();
        f.set_len(0)?;
        f.seek(SeekFrom::Start(0))?;
        let mut header = MANIFEST_HEADER.to_string();
        if self.has_started_at {
            header.push_str(",started_at");
        }
        if self.has_ambient_c {
            header.push_str(",ambient_c");
        }
        writeln!(self.manifest, "{header}")?;
        let mut b = ryu::Buffer::new();
        for r in &self.rows {
            let mut line = r.required.clone();
            if self.has_started_at {
                line.push(',');
                if let Some(t) = r.started_at {
                    line.push_str(&format_time(t));
                }
            }
            if self.has_ambient_c {
                line.push(',');
                if let Some(v) = r.ambient_c {
                    line.push_str(b.format(v));
                }
            }
            writeln!(self.manifest, "{line}")?;
        }
        Ok(())
    }
}
