//! `doorwatch pca score`: every row of a table scored against a model (SPE, T², φ,
//! contributions), rows scored in batches and formatted in parallel, written in order.

use super::super::common::{Format, progress};
use super::{ScoreArgs, note_ignored, read_table, sig};
use anyhow::{Context, bail};
use doorwatch::dataset::{Table, push_f64};
use doorwatch::detect::{Contributions, PcaModel, PersistenceFilter, Scratch};
use rayon::prelude::*;
use serde::Serialize;
use serde::ser::SerializeMap;
use std::collections::HashMap;
use std::io::{BufWriter, Write};

/// A name → value map serialised in the model's variable order.
struct Named<'a>(&'a [String], &'a [f64]);

impl Serialize for Named<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in self.0.iter().zip(self.1) {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

#[derive(Serialize)]
struct ContributionsOut<'a> {
    spe: Named<'a>,
    spe_rbc: Named<'a>,
    t2_rbc: Named<'a>,
    phi_rbc: Named<'a>,
}

#[derive(Serialize)]
struct RowOut<'a> {
    row: usize,
    line: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    door: Option<&'a str>,
    spe: f64,
    t2: f64,
    phi: f64,
    spe_exceeded: bool,
    t2_exceeded: bool,
    phi_exceeded: bool,
    fault: bool,
    alarm: bool,
    top_contributor: &'a str,
    basis: &'static str,
    contributions: ContributionsOut<'a>,
}

#[derive(Serialize)]
struct LimitMethods {
    spe: &'static str,
    t2: &'static str,
}

#[derive(Serialize)]
struct Summary {
    rows: usize,
    faults: usize,
    alarms: usize,
    spe_exceeded: usize,
    t2_exceeded: usize,
    phi_exceeded: usize,
}

#[derive(Serialize)]
struct Header<'a> {
    model: String,
    variables: &'a [String],
    eigenvalues: &'a [f64],
    components: usize,
    alpha: f64,
    rule: &'static str,
    persistence: String,
    limits: doorwatch::detect::Limits,
    limit_methods: LimitMethods,
    n_train: usize,
}

/// Rows per block of the parallel scoring.
const SCORE_BLOCK: usize = 1 << 16;

/// Rows written per block of the parallel formatting.
const ROWS_PER_BLOCK: usize = 512;

/// What the formatting of one written row needs.
struct RowText<'r, I, D> {
    a: &'r ScoreArgs,
    model: &'r PcaModel,
    table: &'r Table,
    id_of: &'r I,
    door_of: &'r D,
    /// Widths of the id and door columns of the `table` format.
    widths: (usize, usize),
}

impl<'r, I, D> RowText<'r, I, D>
where
    I: Fn(usize) -> Option<&'r str>,
    D: Fn(usize) -> Option<&'r str>,
{
    /// Appends row `r` (0-based) in the output format to `out`, with its contributions;
    /// `first`: the first row written (no separator before it in `json`).
    fn write(
        &self,
        out: &mut Vec<u8>,
        r: usize,
        alarm: bool,
        first: bool,
        scratch: &mut Scratch,
        c: &mut Contributions,
    ) -> anyhow::Result<()> {
        let (model, table) = (self.model, self.table);
        let names = model.variables();
        let x = &table.values[r * model.input_variables().len()..][..model.input_variables().len()];
        let s = model.score_with_contributions_into(x, scratch, c)?;
        let top = names[c.top].as_str();
        let (idw, doorw) = self.widths;
        match self.a.format {
            Format::Json | Format::Jsonl => {
                let row = RowOut {
                    row: r + 1,
                    line: table.lines[r],
                    id: (self.id_of)(r),
                    door: (self.door_of)(r),
                    spe: s.spe,
                    t2: s.t2,
                    phi: s.phi,
                    spe_exceeded: s.spe_exceeded,
                    t2_exceeded: s.t2_exceeded,
                    phi_exceeded: s.phi_exceeded,
                    fault: s.fault,
                    alarm,
                    top_contributor: top,
                    basis: c.basis.as_str(),
                    contributions: ContributionsOut {
                        spe: Named(names, &c.spe),
                        spe_rbc: Named(names, &c.spe_rbc),
                        t2_rbc: Named(names, &c.t2_rbc),
                        phi_rbc: Named(names, &c.phi_rbc),
                    },
                };
                if self.a.format == Format::Json {
                    write!(out, "{}\n  ", if first { "" } else { "," })?;
                }
                serde_json::to_writer(&mut *out, &row)?;
                if self.a.format == Format::Jsonl {
                    writeln!(out)?;
                }
            }
            Format::Csv => {
                write!(out, "{},{}", r + 1, table.lines[r])?;
                for text in [(self.id_of)(r), (self.door_of)(r)].into_iter().flatten() {
                    out.push(b',');
                    out.extend_from_slice(text.as_bytes());
                }
                for v in [s.spe, s.t2, s.phi] {
                    out.push(b',');
                    push_f64(out, v);
                }
                for b in [
                    s.spe_exceeded,
                    s.t2_exceeded,
                    s.phi_exceeded,
                    s.fault,
                    alarm,
                ] {
                    out.extend_from_slice(if b { b",true" } else { b",false" });
                }
                for text in [top, c.basis.as_str()] {
                    out.push(b',');
                    out.extend_from_slice(text.as_bytes());
                }
                for &v in c
                    .spe
                    .iter()
                    .chain(&c.spe_rbc)
                    .chain(&c.t2_rbc)
                    .chain(&c.phi_rbc)
                {
                    out.push(b',');
                    push_f64(out, v);
                }
                out.push(b'\n');
            }
            Format::Table => {
                let mark =
                    |v: f64, over: bool| format!("{}{}", sig(v), if over { "*" } else { " " });
                let mut line = format!("{:>7}", r + 1);
                if let Some(id) = (self.id_of)(r) {
                    line += &format!("  {id:<idw$}");
                }
                if let Some(d) = (self.door_of)(r) {
                    line += &format!("  {d:<doorw$}");
                }
                line += &format!(
                    "  {:>13}  {:>13}  {:>13}  {:<5}  {:<5}  {top} ({})",
                    mark(s.spe, s.spe_exceeded),
                    mark(s.t2, s.t2_exceeded),
                    mark(s.phi, s.phi_exceeded),
                    if s.fault { "FAULT" } else { "ok" },
                    if alarm { "ALARM" } else { "-" },
                    c.basis.as_str()
                );
                writeln!(out, "{line}")?;
            }
        }
        Ok(())
    }
}

pub(super) fn score(a: ScoreArgs) -> anyhow::Result<()> {
    let model = PcaModel::load(&a.model)?;
    let vars = model.input_variables().to_vec();
    let (id_col, door_col) = (a.id_column.clone(), a.door_column.clone());
    let (table, numeric, textual) = read_table(&a.test, |file| {
        let header = file.header();
        let missing: Vec<&str> = vars
            .iter()
            .filter(|v| !header.contains(v))
            .map(String::as_str)
            .collect();
        if !missing.is_empty() {
            bail!(
                "missing column(s) {} (the model needs {}; the header has {})",
                missing.join(", "),
                vars.join(", "),
                header.join(", ")
            );
        }
        let numeric: Vec<usize> = vars.iter().filter_map(|v| file.column(v)).collect();
        let mut textual = Vec::new();
        for (flag, name) in [("--id-column", &id_col), ("--door-column", &door_col)] {
            if let Some(n) = name {
                let c = file.column(n).with_context(|| {
                    format!(
                        "{flag}: no column `{n}` in the header ({})",
                        header.join(", ")
                    )
                })?;
                textual.push(c);
            }
        }
        Ok((numeric, textual))
    })?;
    let used: Vec<usize> = numeric.iter().chain(&textual).copied().collect();
    note_ignored(&a.test, &table.header, &used);
    let n = table.lines.len();
    let width = vars.len();
    let ntext = textual.len();
    let id_of = |r: usize| {
        a.id_column
            .as_ref()
            .map(|_| table.texts[r * ntext].as_str())
    };
    let door_of = |r: usize| {
        a.door_column
            .as_ref()
            .map(|_| table.texts[r * ntext + usize::from(a.id_column.is_some())].as_str())
    };
    let names = model.variables();
    let lim = model.limits();
    let det = model.limit_details();
    let mut out = BufWriter::new(std::io::stdout().lock());

    // Header of each format.
    let idw = (0..n)
        .filter_map(id_of)
        .map(|s| s.chars().count())
        .max()
        .unwrap_or(0)
        .max(2);
    let doorw = (0..n)
        .filter_map(door_of)
        .map(|s| s.chars().count())
        .max()
        .unwrap_or(0)
        .max(4);
    match a.format {
        Format::Json => {
            let header = Header {
                model: a.model.display().to_string(),
                variables: names,
                eigenvalues: model.eigenvalues(),
                components: model.components(),
                alpha: det.alpha,
                rule: model.rule().as_str(),
                persistence: model.config().persistence.to_string(),
                limits: lim,
                limit_methods: LimitMethods {
                    spe: det.spe.method.as_str(),
                    t2: det.t2_method.as_str(),
                },
                n_train: model.n_train(),
            };
            let v = serde_json::to_value(&header)?;
            writeln!(out, "{{")?;
            if let serde_json::Value::Object(map) = v {
                for (k, v) in map {
                    writeln!(
                        out,
                        " {}: {},",
                        serde_json::to_string(&k)?,
                        serde_json::to_string(&v)?
                    )?;
                }
            }
            write!(out, " \"rows\": [")?;
        }
        Format::Jsonl => {}
        Format::Csv => {
            let mut head = vec!["row".to_string(), "line".into()];
            if a.id_column.is_some() {
                head.push("id".into());
            }
            if a.door_column.is_some() {
                head.push("door".into());
            }
            for h in [
                "spe",
                "t2",
                "phi",
                "spe_exceeded",
                "t2_exceeded",
                "phi_exceeded",
                "fault",
                "alarm",
                "top_contributor",
                "basis",
            ] {
                head.push(h.into());
            }
            for prefix in ["spe_c", "spe_rbc", "t2_rbc", "phi_rbc"] {
                head.extend(names.iter().map(|v| format!("{prefix}_{v}")));
            }
            writeln!(out, "{}", head.join(","))?;
        }
        Format::Table => {
            writeln!(
                out,
                "model {}: l = {} of {} components, α = {}, rule {}, persistence {}",
                a.model.display(),
                model.components(),
                names.len(),
                det.alpha,
                model.rule(),
                model.config().persistence
            )?;
            writeln!(
                out,
                "limits: SPE {} ({})   T² {} ({})   φ {}",
                sig(lim.spe),
                det.spe.method,
                sig(lim.t2),
                det.t2_method,
                sig(lim.phi)
            )?;
            let mut head = format!("{:>7}", "row");
            if a.id_column.is_some() {
                head += &format!("  {:<idw$}", "id");
            }
            if a.door_column.is_some() {
                head += &format!("  {:<doorw$}", "door");
            }
            head += &format!(
                "  {:>13}  {:>13}  {:>13}  {:<5}  {:<5}  {}",
                "SPE", "T²", "φ", "fault", "alarm", "top contributor (RBC of)"
            );
            writeln!(out, "{head}")?;
        }
    }

    // The statistics of every row (the batch kernel; the same bits as row by row). On
    // an error, the rows before the failing one are scored and written, then the error
    // is returned, as a row-by-row pass would.
    let pb = progress(n as u64, "scoring");
    let mut scratch = model.scratch();
    let cannot = |r: usize| {
        format!(
            "{}:{}: cannot score the row",
            a.test.display(),
            table.lines[r]
        )
    };
    let mut failure = None;
    // Blocks of rows scored in parallel, kept as blocks (in order); on an error, the
    // rows again one by one up to the failing one.
    let stats: Vec<Vec<_>> = match table
        .values
        .par_chunks(SCORE_BLOCK * width.max(1))
        .map(|block| model.score_batch(block))
        .collect::<Result<Vec<_>, _>>()
    {
        Ok(blocks) => blocks,
        Err(_) => {
            let mut rows = Vec::new();
            for (r, x) in table.values.chunks_exact(width).enumerate() {
                match model.score_into(x, &mut scratch) {
                    Ok(s) => rows.push(s),
                    Err(e) => {
                        failure = Some(anyhow::Error::new(e).context(cannot(r)));
                        break;
                    }
                }
            }
            vec![rows]
        }
    };
    // Persistence per door, in file order, and the rows to write.
    let mut filters: HashMap<&str, PersistenceFilter> = HashMap::new();
    // Without a door column all rows are one sequence.
    let mut whole = model.persistence_filter();
    let mut sum = Summary {
        rows: n,
        faults: 0,
        alarms: 0,
        spe_exceeded: 0,
        t2_exceeded: 0,
        phi_exceeded: 0,
    };
    let mut written: Vec<(usize, bool)> = Vec::new();
    for (r, s) in stats.iter().flatten().enumerate() {
        let alarm = match door_of(r) {
            Some(d) => filters
                .entry(d)
                .or_insert_with(|| model.persistence_filter())
                .push(s.fault),
            None => whole.push(s.fault),
        };
        sum.faults += usize::from(s.fault);
        sum.alarms += usize::from(alarm);
        sum.spe_exceeded += usize::from(s.spe_exceeded);
        sum.t2_exceeded += usize::from(s.t2_exceeded);
        sum.phi_exceeded += usize::from(s.phi_exceeded);
        if r % 4096 == 0 {
            pb.set_position(r as u64);
        }
        if !a.faults_only || s.fault || alarm {
            written.push((r, alarm));
        }
    }
    // The rows written, with their contributions (the same statistics again), formatted
    // in parallel in blocks and written in order.
    let rows = RowText {
        a: &a,
        model: &model,
        table: &table,
        id_of: &id_of,
        door_of: &door_of,
        widths: (idw, doorw),
    };
    let wave_len = ROWS_PER_BLOCK * 4 * rayon::current_num_threads().max(1);
    for (w, wave) in written.chunks(wave_len).enumerate() {
        let blocks: Vec<anyhow::Result<Vec<u8>>> = wave
            .par_chunks(ROWS_PER_BLOCK)
            .enumerate()
            .map(|(b, block)| {
                let mut buf = Vec::with_capacity(block.len() * 256);
                let mut scratch = model.scratch();
                let mut c = model.contributions_buffer();
                for (j, &(r, alarm)) in block.iter().enumerate() {
                    let first = w == 0 && b == 0 && j == 0;
                    rows.write(&mut buf, r, alarm, first, &mut scratch, &mut c)
                        .with_context(|| cannot(r))?;
                }
                Ok(buf)
            })
            .collect();
        for b in blocks {
            out.write_all(&b?)?;
        }
    }
    pb.finish_and_clear();
    if let Some(e) = failure {
        out.flush()?;
        return Err(e);
    }

    match a.format {
        Format::Json => {
            writeln!(
                out,
                "\n ],\n \"summary\": {}\n}}",
                serde_json::to_string(&sum)?
            )?;
        }
        Format::Table => {
            writeln!(
                out,
                "{} rows: {} faults ({:.1} %), {} alarms; above limit: SPE {}, T² {}, φ {} (marked *)",
                sum.rows,
                sum.faults,
                100.0 * sum.faults as f64 / sum.rows as f64,
                sum.alarms,
                sum.spe_exceeded,
                sum.t2_exceeded,
                sum.phi_exceeded
            )?;
        }
        Format::Csv | Format::Jsonl => {}
    }
    out.flush()?;
    Ok(())
}
