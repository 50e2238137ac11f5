//! `doorwatch roughset`: rough-set analysis of any decision table in CSV.

use super::common::Format;
use anyhow::{Context, bail};
use doorwatch::identify::roughset::{ReductLimits, Rule};
use doorwatch::identify::{DecisionTable, RuleKind};
use std::path::PathBuf;

const LONG_HELP: &str = "\
Computes consistency, the dependency degree γ, the core, all reducts (exactly: \
discernibility function → minimal hitting sets, with a size guard), Johnson's greedy \
reduct, and decision rules with support, accuracy and coverage.

TABLE.csv has a header row. Every column except the decision (and the optional --id \
column) is a condition attribute; all values are taken as strings (so `1` and `1.0` \
differ). Reducts preserve the positive region, so inconsistent tables work too. Rows \
are numbered from 1 in file order (the header is not a row).

The paper's reducts (Table 5) and its 18 rules (Table 6) are those of its fault-only \
objects 4–9:

  doorwatch roughset table5.csv --decision Fault --id Sample --rows 4..9
  doorwatch roughset table5.csv -d Fault --id Sample --drop-decision 0 --format json
  doorwatch roughset big.csv -d class --reducts greedy --rules minimal";

/// Arguments of `doorwatch roughset`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// The decision table (CSV with a header row).
    pub table: PathBuf,
    /// Name of the decision column.
    #[arg(long, short = 'd')]
    pub decision: String,
    /// Name of a column of object names (kept out of the condition attributes).
    #[arg(long)]
    pub id: Option<String>,
    /// Use only these rows (1-based): e.g. `4..9`, `1,3,5-7`. Default: all.
    #[arg(long)]
    pub rows: Option<String>,
    /// Drop the rows whose decision is VALUE (repeatable), e.g. `--drop-decision 0` to
    /// keep only the fault classes.
    #[arg(long, value_name = "VALUE")]
    pub drop_decision: Vec<String>,
    /// Which rules to print: `reduct` (the table projected on each reduct, the paper's
    /// Table 6), `minimal` (value-reduced minimal rules), or `none`.
    #[arg(long, default_value = "reduct", value_parser = ["reduct", "minimal", "none"])]
    pub rules: String,
    /// Compute all reducts exactly (`all`) or only Johnson's greedy reduct (`greedy`,
    /// for large tables). Reduct rules then use the greedy reduct.
    #[arg(long, default_value = "all", value_parser = ["all", "greedy"])]
    pub reducts: String,
    /// Guard of the exact computation: the most (intermediate) candidate reducts.
    #[arg(long, default_value_t = ReductLimits::default().max_reducts)]
    pub max_reducts: usize,
    /// Output format: `table` (readable) or `json`.
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
}

/// Parses `4..9`, `4-9`, `1,3,5..7` into sorted 0-based row indices.
pub fn parse_rows(spec: &str, n: usize) -> anyhow::Result<Vec<usize>> {
    let mut out = Vec::new();
    for part in spec.split(',').map(str::trim) {
        let (a, b) = match part.split_once("..").or_else(|| part.split_once('-')) {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let parse = |s: &str| -> anyhow::Result<usize> {
            let v: usize = s.parse().with_context(|| {
                format!(
                    "--rows: `{s}` in `{spec}` is not a row number (expected e.g. 4..9 or 1,3,5-7)"
                )
            })?;
            if v == 0 || v > n {
                bail!("--rows: row {v} does not exist (the table has rows 1..{n})");
            }
            Ok(v)
        };
        let (a, b) = (parse(a)?, parse(b)?);
        if a > b {
            bail!("--rows: range `{part}` is empty (start after end)");
        }
        out.extend((a - 1)..b);
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

fn set_text(names: &[String]) -> String {
    format!("{{{}}}", names.join(", "))
}

/// Runs `doorwatch roughset`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !matches!(args.format, Format::Table | Format::Json) {
        bail!("--format: `roughset` prints `table` or `json`");
    }
    let path = &args.table;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let full = DecisionTable::from_csv(&text, &args.decision, args.id.as_deref())
        .with_context(|| format!("{}", path.display()))?;
    let mut rows: Vec<usize> = match &args.rows {
        Some(spec) => parse_rows(spec, full.len())?,
        None => (0..full.len()).collect(),
    };
    for v in &args.drop_decision {
        if !full.decision_values().contains(v) {
            bail!(
                "--drop-decision: `{v}` is not a value of `{}` (values: {})",
                args.decision,
                full.decision_values().join(", ")
            );
        }
    }
    rows.retain(|&x| {
        let d = &full.decision_values()[full.decision_code(x) as usize];
        !args.drop_decision.contains(d)
    });
    if rows.is_empty() {
        bail!("no rows left after --rows / --drop-decision");
    }
    let t = full.select(&rows)?;
    // A column with a different value for every object is a key (an object id, a
    // timestamp): it discerns everything and makes itself a one-attribute reduct.
    if t.len() > 2 && args.id.is_none() {
        for (a, name) in t.attributes().iter().enumerate() {
            if t.attribute_values(a).len() == t.len() {
                let mut codes: Vec<u32> = (0..t.len()).map(|x| t.code(x, a)).collect();
                codes.sort_unstable();
                codes.dedup();
                if codes.len() == t.len() {
                    eprintln!(
                        "warning: column `{name}` has a different value in each of the {} \
                         objects, so it alone is a reduct; if it names the objects, pass \
                         `--id {name}` to keep it out of the condition attributes",
                        t.len()
                    );
                }
            }
        }
    }
    let limits = ReductLimits {
        max_reducts: args.max_reducts,
        ..ReductLimits::default()
    };
    let all = t.all_attrs();
    let consistent = t.is_consistent();
    let gamma = t.gamma(&all)?;
    let pos = t.positive_region(&all)?;
    let core = t.core()?;
    let greedy = t.greedy_reduct(&limits)?;
    let reducts: Option<Vec<Vec<usize>>> = match args.reducts.as_str() {
        "all" => Some(t.reducts(&limits)?),
        _ => None,
    };
    let used: Vec<Vec<usize>> = reducts.clone().unwrap_or_else(|| vec![greedy.clone()]);
    // Rules, grouped by the reduct they come from (none for minimal rules).
    let mut rules: Vec<(Option<usize>, Rule)> = Vec::new();
    match args.rules.as_str() {
        "reduct" => {
            for (k, r) in used.iter().enumerate() {
                for rule in t.reduct_rules(r)? {
                    rules.push((Some(k), rule));
                }
            }
        }
        "minimal" => {
            for rule in t.minimal_rules(&limits)? {
                rules.push((None, rule));
            }
        }
        _ => {}
    }
    let kind = if args.rules == "minimal" {
        RuleKind::Minimal
    } else {
        RuleKind::Reduct
    };
    let sizes = t.class_sizes();
    if args.format == Format::Json {
        let obj = serde_json::json!({
            "table": path.display().to_string(),
            "objects": t.objects(),
            "attributes": t.attributes(),
            "decision": t.decision_name(),
            "classes": t.decision_values().iter().zip(&sizes)
                .map(|(v, n)| serde_json::json!({"value": v, "objects": n}))
                .collect::<Vec<_>>(),
            "consistent": consistent,
            "gamma": gamma,
            "positive_region": pos.iter().map(|&x| t.objects()[x].clone()).collect::<Vec<_>>(),
            "core": t.names(&core),
            "reducts": reducts.as_ref().map(|r| r.iter().map(|s| t.names(s)).collect::<Vec<_>>()),
            "greedy_reduct": t.names(&greedy),
            "rule_kind": kind,
            "rules": rules.iter().map(|(k, r)| {
                let mut j = t.rule_json(r);
                if let (Some(k), Some(o)) = (k, j.as_object_mut()) {
                    o.insert("reduct".into(), serde_json::json!(t.names(&used[*k])));
                }
                j
            }).collect::<Vec<_>>(),
        });
        return emit(&format!("{}\n", serde_json::to_string_pretty(&obj)?));
    }
    let mut o = String::new();
    use std::fmt::Write as _;
    writeln!(
        o,
        "{}: {} objects, {} condition attributes, decision `{}` ({})",
        path.display(),
        t.len(),
        t.attributes().len(),
        t.decision_name(),
        t.decision_values()
            .iter()
            .zip(&sizes)
            .map(|(v, n)| format!("{v}: {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    if args.rows.is_some() || !args.drop_decision.is_empty() {
        writeln!(o, "objects used: {}", t.objects().join(" "))?;
    }
    writeln!(
        o,
        "consistent: {}    dependency γ = {gamma:.4} ({} of {} objects in the positive region)",
        if consistent { "yes" } else { "no" },
        pos.len(),
        t.len()
    )?;
    writeln!(o, "core: {}", set_text(&t.names(&core)))?;
    match &reducts {
        Some(r) => {
            writeln!(o, "reducts ({}):", r.len())?;
            for (k, s) in r.iter().enumerate() {
                writeln!(o, "  R{}  {}", k + 1, set_text(&t.names(s)))?;
            }
        }
        None => writeln!(o, "reducts: not computed (--reducts greedy)")?,
    }
    writeln!(
        o,
        "greedy reduct (Johnson): {}",
        set_text(&t.names(&greedy))
    )?;
    if !rules.is_empty() {
        writeln!(
            o,
            "rules ({}, {}):   support / matches, accuracy, coverage",
            rules.len(),
            if kind == RuleKind::Minimal {
                "minimal"
            } else {
                "from each reduct"
            }
        )?;
        let texts: Vec<String> = rules.iter().map(|(_, r)| t.rule_text(r)).collect();
        let w = texts.iter().map(|s| s.chars().count()).max().unwrap_or(0);
        let mut last = None;
        for (n, ((k, r), text)) in rules.iter().zip(&texts).enumerate() {
            if *k != last {
                if let Some(k) = k {
                    writeln!(o, "  from R{} {}", k + 1, set_text(&t.names(&used[*k])))?;
                }
                last = *k;
            }
            writeln!(
                o,
                "  Rule{:<3} {text:<w$}   {:>3}/{:<3} {:>5.3} {:>5.3}",
                n + 1,
                r.support,
                r.matches,
                r.accuracy,
                r.coverage
            )?;
        }
    }
    emit(&o)
}

/// Writes to stdout; a closed pipe (`| head`) is not an error.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}
