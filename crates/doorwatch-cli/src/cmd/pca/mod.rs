//! `doorwatch pca fit|score|show`: PCA monitoring of any numeric table. Fitting and
//! showing a model are here; scoring a table and printing its rows is in [`score`].

mod score;

use super::common::{Format, progress};
use anyhow::{Context, bail};
use doorwatch::dataset::{Table, TableFile};
use doorwatch::detect::{
    AlarmRule, Components, PcaConfig, PcaModel, Persistence, SpeLimit, T2Limit, ZeroVariance,
};
use std::io::Write;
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
    /// Scale the SPE limit by the training rows' leave-one-out SPE over their in-sample
    /// SPE (≥ 1): with few rows the residual eigenvalues understate a new row's residual
    /// variance, and new healthy rows exceed the limit more often than 1 − α.
    #[arg(long)]
    pub spe_cv: bool,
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
        Command::Score(a) => score::score(a),
        Command::Show(a) => show(a),
    }
}

// ------------------------------------------------------------------ the CSV table

/// Reads the table at `path` (the library's table reader); `select(file)` gives the
/// column indices to parse as numbers (in the order wanted) and those kept as text.
pub(super) fn read_table(
    path: &Path,
    select: impl FnOnce(&TableFile) -> anyhow::Result<(Vec<usize>, Vec<usize>)>,
) -> anyhow::Result<(Table, Vec<usize>, Vec<usize>)> {
    let bytes = read_file(path).with_context(|| format!("cannot read {}", path.display()))?;
    let file = TableFile::parse(&bytes, path)?;
    let (numeric, textual) = select(&file).with_context(|| format!("{}", path.display()))?;
    let pb = progress(file.body_len() as u64, "reading");
    let table = file.read(&numeric, &textual, &mut |done| pb.set_position(done))?;
    pb.finish_and_clear();
    Ok((table, numeric, textual))
}

/// Files from this size on are read by every thread of the pool, each its own part.
const PARALLEL_READ: u64 = 8 << 20;

/// The whole file, as `std::fs::read` gives it; a large file is read in parallel parts
/// (the copy from the page cache and the first touch of the buffer's pages cost as much
/// as parsing a quarter of it on one thread). A file that shrinks while it is read is an
/// error; bytes it gained are read too.
fn read_file(path: &Path) -> std::io::Result<Vec<u8>> {
    use rayon::prelude::*;
    use std::io::{Read, Seek, SeekFrom};
    let len = std::fs::metadata(path)?.len();
    if len < PARALLEL_READ {
        return std::fs::read(path);
    }
    let size = usize::try_from(len).map_err(|_| std::io::Error::other("file too large"))?;
    let mut buf = vec![0u8; size];
    let part = size / rayon::current_num_threads().max(1) + 1;
    buf.par_chunks_mut(part)
        .enumerate()
        .try_for_each(|(i, chunk)| -> std::io::Result<()> {
            let mut f = std::fs::File::open(path)?;
            f.seek(SeekFrom::Start((i * part) as u64))?;
            f.read_exact(chunk)
        })?;
    let mut f = std::fs::File::open(path)?;
    f.seek(SeekFrom::Start(len))?;
    f.read_to_end(&mut buf)?;
    Ok(buf)
}

pub(super) fn note_ignored(path: &Path, header: &[String], used: &[usize]) {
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
        spe_cv: a.spe_cv,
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
pub(super) fn sig(x: f64) -> String {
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
