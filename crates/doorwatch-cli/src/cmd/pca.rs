//! `doorwatch pca fit|score|show`: PCA monitoring of any numeric table.

use super::common::{Format, progress};
use anyhow::{Context, bail};
use doorwatch::dataset::{Table, TableFile};
use doorwatch::detect::{
    AlarmRule, Components, Contributions, PcaConfig, PcaModel, Persistence, PersistenceFilter,
    Scratch, SpeLimit, T2Limit, ZeroVariance,
};
use rayon::prelude::*;
use serde::Serialize;
use serde::ser::SerializeMap;
use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// `doorwatch pca` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    // The help of each subcommand is the doc comment of its argument struct.
    #[allow(missing_docs)]
    Fit(FitArgs),
    #[allow(missing_docs)]
    Score(ScoreArgs),
    #[allow(missing_docs)]
    Show(ShowArgs),
}

/// Fit a PCA monitoring model on the healthy rows of a CSV table
///
/// The method of the paper's section 3.2 (eqs. 8–17, as corrected).
///
/// TRAIN.csv: a header row of variable names, then one observation per line, comma
/// separated, every cell a finite number (`1.5`, `-2e-3`). Bad cells are reported with
/// their line and column; nothing is skipped.
///
/// Each variable is standardized with its training mean and sample standard deviation;
/// the correlation matrix (divisor N−1) is decomposed, eigenvalues descending, each
/// eigenvector signed so that its largest entry is positive. l components are kept and
/// the limits of SPE (Q), Hotelling's T² and the combined index φ are computed at
/// confidence α. The model (JSON, versioned) never re-estimates its limits later.
///
///   doorwatch pca fit healthy.csv --out model.json
///   doorwatch pca fit healthy.csv --out model.json --components vre --rule spe
///   doorwatch pca fit healthy.csv --out model.json --columns J_c,alpha_c,beta_c
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct FitArgs {
    /// Training table (CSV with a header row of variable names).
    pub train: PathBuf,
    /// Where to write the model (JSON).
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    /// Use only these columns (comma separated names), e.g. to leave out an id column.
    /// Default: every column.
    #[arg(long, value_delimiter = ',')]
    pub columns: Option<Vec<String>>,
    /// Number of components l: `cpv:F` = smallest l whose cumulative explained variance
    /// is ≥ F (0 < F < 1); `fixed:L` (1 ≤ L ≤ m−1); `vre` = minimum variance of the
    /// reconstruction error (Qin & Dunia 2000); `kaiser` = eigenvalues > 1.
    #[arg(long, default_value = "cpv:0.9")]
    pub components: Components,
    /// Confidence level α of every limit, 0.5 < α < 1 (0.99: 1 % false alarms per
    /// statistic on healthy data).
    #[arg(long, default_value_t = 0.99)]
    pub alpha: f64,
    /// SPE limit: `jm` = Jackson–Mudholkar (falls back to Box, with a warning, when its
    /// h0 < 0.01); `box` = Box's g·χ²_h.
    #[arg(long, default_value = "jm", value_parser = ["jm", "box"])]
    pub spe_limit: String,
    /// T² limit: `f` = l(N²−1)/(N(N−l))·F_α(l, N−l), for new observations; `beta` =
    /// (N−1)²/N·Beta_α(l/2, (N−l−1)/2), for the training rows themselves; `chi2` = χ²_l(α).
    #[arg(long, default_value = "f", value_parser = ["f", "beta", "chi2"])]
    pub t2_limit: String,
    /// Alarm rule: `spe` (SPE > limit, the paper's choice), `spe-or-t2` (eq. 17),
    /// `phi` (combined index φ = SPE/δ² + T²/τ² > its limit).
    #[arg(long, default_value = "spe-or-t2", value_parser = ["spe", "spe-or-t2", "phi"])]
    pub rule: String,
    /// A column with zero variance: `error` (stop and name it) or `drop` (leave it out
    /// of the model with a warning; scoring ignores it).
    #[arg(long, default_value = "error", value_parser = ["error", "drop"])]
    pub zero_variance: String,
    /// Persistence K/N: `score` raises an alarm when K of the last N rows are faults,
    /// per door with `--door-column` (1/1: every fault is an alarm).
    #[arg(long, default_value = "1/1")]
    pub persistence: Persistence,
}

/// Score the rows of a CSV table with a fitted model: SPE, T², φ, fault, contributions
///
/// TEST.csv must have a header row containing every variable of the model (matched by
/// name, in any order); other columns are ignored (and listed on stderr) unless named
/// by --id-column or --door-column. Per row: SPE, T², φ, whether each exceeds its limit,
/// the fault flag of the model's rule, the persistence alarm, and the contributions
/// (plain SPE contributions e_i², and reconstruction-based contributions of SPE, T² and
/// φ) with the top contributing variable.
///
/// Formats: `table` (for people), `csv`, `json` (one document with the model's
/// eigenvalues, components, limits and `rows`), `jsonl` (one row object per line).
/// The exit status is 0 whether or not faults are found.
///
///   doorwatch pca score model.json new.csv
///   doorwatch pca score model.json new.csv --format json > scores.json
///   doorwatch pca score model.json ops.csv --door-column door_id --id-column op
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct ScoreArgs {
    /// The model written by `doorwatch pca fit`.
    pub model: PathBuf,
    /// The table to score (CSV with a header row).
    pub test: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
    /// A column to echo in the output as `id` (any text).
    #[arg(long)]
    pub id_column: Option<String>,
    /// A column naming the door (or unit) of each row: the persistence filter of the
    /// model runs per door, in file order. Without it all rows are one sequence.
    #[arg(long)]
    pub door_column: Option<String>,
    /// Print only the rows flagged as faults (or alarms); the summary still counts all.
    #[arg(long)]
    pub faults_only: bool,
}

/// Print a fitted model's summary: eigenvalues, components, limits, warnings.
#[derive(Debug, clap::Args)]
pub struct ShowArgs {
    /// The model written by `doorwatch pca fit`.
    pub model: PathBuf,
    /// `table` (readable) or `json` (the model file itself, validated).
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
}

/// Runs `doorwatch pca`.
pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Fit(a) => fit(a),
        Command::Score(a) => score(a),
        Command::Show(a) => show(a),
    }
}

// ------------------------------------------------------------------ the CSV table

/// Reads the table at `path` (the library's table reader); `select(file)` gives the
/// column indices to parse as numbers (in the order wanted) and those kept as text.
fn read_table(
    path: &Path,
    select: impl FnOnce(&TableFile) -> anyhow::Result<(Vec<usize>, Vec<usize>)>,
) -> anyhow::Result<(Table, Vec<usize>, Vec<usize>)> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let file = TableFile::parse(&bytes, path)?;
    let (numeric, textual) = select(&file).with_context(|| format!("{}", path.display()))?;
    let pb = progress(file.body_len() as u64, "reading");
    let table = file.read(&numeric, &textual, &mut |done| pb.set_position(done))?;
    pb.finish_and_clear();
    Ok((table, numeric, textual))
}

fn note_ignored(path: &Path, header: &[String], used: &[usize]) {
    let ignored: Vec<&str> = (0..header.len())
        .filter(|c| !used.contains(c))
        .map(|c| header[c].as_str())
        .collect();
    if !ignored.is_empty() {
        eprintln!(
            "note: {}: ignoring column(s) {}",
            path.display(),
            ignored.join(", ")
        );
    }
}

// ------------------------------------------------------------------ fit

fn config_of(a: &FitArgs) -> anyhow::Result<PcaConfig> {
    let cfg = PcaConfig {
        components: a.components,
        alpha: a.alpha,
        spe_limit: a
            .spe_limit
            .parse::<SpeLimit>()
            .map_err(anyhow::Error::msg)?,
        t2_limit: a.t2_limit.parse::<T2Limit>().map_err(anyhow::Error::msg)?,
        rule: a.rule.parse::<AlarmRule>().map_err(anyhow::Error::msg)?,
        zero_variance: a
            .zero_variance
            .parse::<ZeroVariance>()
            .map_err(anyhow::Error::msg)?,
        persistence: a.persistence,
    };
    cfg.check()?;
    Ok(cfg)
}

fn fit(a: FitArgs) -> anyhow::Result<()> {
    let cfg = config_of(&a)?;
    let wanted = a.columns.clone();
    let (table, numeric, _) = read_table(&a.train, |file| {
        let header = file.header();
        let cols = match &wanted {
            None => (0..header.len()).collect(),
            Some(list) => {
                let mut cols = Vec::new();
                for name in list {
                    let name = name.trim();
                    let c = file.column(name).with_context(|| {
                        format!(
                            "--columns: no column `{name}` in the header ({})",
                            header.join(", ")
                        )
                    })?;
                    if cols.contains(&c) {
                        bail!("--columns: `{name}` is listed twice");
                    }
                    cols.push(c);
                }
                cols
            }
        };
        Ok((cols, Vec::new()))
    })?;
    note_ignored(&a.train, &table.header, &numeric);
    let names: Vec<&str> = numeric.iter().map(|&c| table.header[c].as_str()).collect();
    let model = cfg
        .fit(&table.values, &names)
        .with_context(|| format!("cannot fit a PCA model on {}", a.train.display()))?;
    for w in model.warnings() {
        eprintln!("warning: {w}");
    }
    model.save(&a.out)?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "fitted on {}: {} rows × {} variables",
        a.train.display(),
        model.n_train(),
        model.input_variables().len()
    )?;
    summary(&mut out, &model)?;
    writeln!(out, "wrote {}", a.out.display())?;
    Ok(())
}

fn summary(out: &mut impl Write, model: &PcaModel) -> anyhow::Result<()> {
    let cfg = model.config();
    let l = model.components();
    writeln!(out, "variables: {}", model.variables().join(", "))?;
    for d in model.dropped() {
        writeln!(out, "dropped (zero variance): {} = {}", d.name, d.value)?;
    }
    writeln!(out, "  k  eigenvalue   cumulative   VRE(k)")?;
    for (k, (ev, cum)) in model
        .eigenvalues()
        .iter()
        .zip(model.cumulative_variance())
        .enumerate()
    {
        let vre = match model.vre().get(k) {
            Some(Some(v)) => format!("{v:.4}"),
            Some(None) => "undefined".into(),
            None => String::new(),
        };
        let mark = if k + 1 == l { "  ← l" } else { "" };
        writeln!(
            out,
            "{:>3}  {:<11.6}  {:>8.2} %   {vre}{mark}",
            k + 1,
            ev,
            cum * 100.0
        )?;
    }
    let rule_text = match cfg.components {
        Components::Cpv(f) => format!(
            "cpv:{f}, smallest l with cumulative variance ≥ {:.1} %",
            f * 100.0
        ),
        Components::Fixed(_) => format!("{}", cfg.components),
        Components::Vre => "vre, minimum variance of the reconstruction error".into(),
        Components::Kaiser => "kaiser, eigenvalues > 1".into(),
    };
    writeln!(
        out,
        "components: l = {l} of {} ({rule_text})",
        model.variables().len()
    )?;
    let d = model.limit_details();
    let lim = model.limits();
    let spe_how = if d.spe.fallback {
        format!(
            "Box g·χ²_h, fallback from Jackson–Mudholkar: h0 = {:.4}",
            d.spe.h0
        )
    } else if d.spe.method == SpeLimit::Jm {
        format!("Jackson–Mudholkar, h0 = {:.4}", d.spe.h0)
    } else {
        format!("Box g·χ²_h, g = {:.4}, h = {:.4}", d.spe.box_g, d.spe.box_h)
    };
    let t2_how = match d.t2_method {
        T2Limit::F => "F, new observations",
        T2Limit::Beta => "beta, training rows",
        T2Limit::Chi2 => "χ²_l",
    };
    writeln!(out, "limits at α = {}:", d.alpha)?;
    writeln!(out, "  SPE  {:<12} ({spe_how})", sig(lim.spe))?;
    writeln!(out, "  T²   {:<12} ({t2_how})", sig(lim.t2))?;
    writeln!(
        out,
        "  φ    {:<12} (g·χ²_h, g = {:.4}, h = {:.4})",
        sig(lim.phi),
        d.phi.g,
        d.phi.h
    )?;
    writeln!(out, "rule: {}   persistence: {}", cfg.rule, cfg.persistence)?;
    for w in model.warnings() {
        writeln!(out, "warning: {w}")?;
    }
    Ok(())
}

/// Six significant digits, plain or scientific as fits.
fn sig(x: f64) -> String {
    if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) {
        format!("{x:.5e}")
    } else {
        let digits = (5 - x.abs().log10().floor().max(-1.0) as i32).max(0) as usize;
        format!("{x:.digits$}")
    }
}

// ------------------------------------------------------------------ show

fn show(a: ShowArgs) -> anyhow::Result<()> {
    let model = PcaModel::load(&a.model)?;
    let mut out = std::io::stdout().lock();
    match a.format {
        Format::Table => {
            writeln!(
                out,
                "model {}: fitted on {} rows",
                a.model.display(),
                model.n_train()
            )?;
            summary(&mut out, &model)
        }
        Format::Json => {
            writeln!(out, "{}", model.to_json())?;
            Ok(())
        }
        other => bail!("--format: `pca show` prints `table` or `json`, not `{other:?}`"),
    }
}

// ------------------------------------------------------------------ score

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
                if let Some(id) = (self.id_of)(r) {
                    write!(out, ",{id}")?;
                }
                if let Some(d) = (self.door_of)(r) {
                    write!(out, ",{d}")?;
                }
                write!(
                    out,
                    ",{},{},{},{},{},{},{},{},{},{}",
                    s.spe,
                    s.t2,
                    s.phi,
                    s.spe_exceeded,
                    s.t2_exceeded,
                    s.phi_exceeded,
                    s.fault,
                    alarm,
                    top,
                    c.basis.as_str()
                )?;
                for v in c
                    .spe
                    .iter()
                    .chain(&c.spe_rbc)
                    .chain(&c.t2_rbc)
                    .chain(&c.phi_rbc)
                {
                    write!(out, ",{v}")?;
                }
                writeln!(out)?;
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

fn score(a: ScoreArgs) -> anyhow::Result<()> {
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
    let mut stats = Vec::new();
    let mut failure = None;
    if model
        .score_batch_into(&table.values, &mut scratch, &mut stats)
        .is_err()
    {
        stats.clear();
        for (r, x) in table.values.chunks_exact(width).enumerate() {
            match model.score_into(x, &mut scratch) {
                Ok(s) => stats.push(s),
                Err(e) => {
                    failure = Some(anyhow::Error::new(e).context(cannot(r)));
                    break;
                }
            }
        }
    }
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
    for (r, s) in stats.iter().enumerate() {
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
