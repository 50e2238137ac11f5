//! The rows `doorwatch estimate` writes: the columns, one CSV line or JSON object per
//! stroke, the table of a dataset in memory, and the accuracy summary against truth.

use super::super::common::{Format, csv_field};
use super::Row;
use doorwatch::dataset::Truth;
use doorwatch::estimate::EstimateConfig;
use doorwatch::estimate::accuracy::{AccuracyRow, EstimatedStroke};
use std::io::Write;

pub(super) const COLUMNS: [&str; 23] = [
    "operation_id",
    "door_id",
    "profile_s",
    "direction",
    "label",
    "J",
    "alpha",
    "beta",
    "se_J",
    "se_alpha",
    "se_beta",
    "rows",
    "residual_rms",
    "r2",
    "condition",
    "identifiable",
    "lif_window",
    "sample_period_s",
    "start_s",
    "end_s",
    "solver",
    "window",
    "error",
];

pub(super) const TRUTH_COLUMNS: [&str; 7] = [
    "J_true",
    "alpha_true",
    "beta_true",
    "Ke_true",
    "err_J",
    "err_alpha",
    "err_beta",
];

pub(super) fn row_json(
    r: &EstimatedStroke,
    truth: Option<&Truth>,
    kt: f64,
    with_truth: bool,
) -> serde_json::Value {
    let mut o = serde_json::json!({
        "operation_id": r.operation_id,
        "door_id": r.door_id,
        "profile_s": r.profile_s,
        "direction": r.direction,
        "label": r.label,
    });
    if let Some(m) = o.as_object_mut() {
        match &r.result {
            Ok(e) => {
                let d = &e.diagnostics;
                for (k, v) in [
                    ("J", e.params.j),
                    ("alpha", e.params.alpha),
                    ("beta", e.params.beta),
                    ("se_J", d.se_j),
                    ("se_alpha", d.se_alpha),
                    ("se_beta", d.se_beta),
                    ("residual_rms", d.residual_rms),
                    ("r2", d.r2),
                    ("condition", d.condition),
                    ("sample_period_s", d.sample_period_s),
                    ("start_s", d.start_s),
                    ("end_s", d.end_s),
                ] {
                    m.insert(k.into(), serde_json::json!(v));
                }
                m.insert("rows".into(), serde_json::json!(d.rows));
                m.insert("identifiable".into(), serde_json::json!(d.identifiable));
                m.insert("lif_window".into(), serde_json::json!(d.lif_window));
                m.insert("solver".into(), serde_json::json!(d.solver));
                m.insert("window".into(), serde_json::json!(d.window));
                m.insert("error".into(), serde_json::Value::Null);
            }
            Err(msg) => {
                m.insert("error".into(), serde_json::json!(msg.to_string()));
            }
        }
        if with_truth {
            if let Some(t) = truth {
                m.insert("J_true".into(), serde_json::json!(t.j));
                m.insert("alpha_true".into(), serde_json::json!(t.alpha));
                m.insert("beta_true".into(), serde_json::json!(t.beta));
                m.insert("Ke_true".into(), serde_json::json!(t.ke));
            }
            if let Some(e) = truth.and_then(|t| r.errors(t, kt)) {
                m.insert("err_J".into(), serde_json::json!(e[0]));
                m.insert("err_alpha".into(), serde_json::json!(e[1]));
                m.insert("err_beta".into(), serde_json::json!(e[2]));
            }
        }
    }
    o
}

/// One CSV line of `r` (without the line end).
pub(super) fn csv_line(
    r: &EstimatedStroke,
    truth: Option<&Truth>,
    kt: f64,
    with_truth: bool,
) -> String {
    let mut f: Vec<String> = vec![
        csv_field(&r.operation_id),
        csv_field(&r.door_id),
        r.profile_s.to_string(),
        r.direction.to_string(),
        csv_field(r.label.as_deref().unwrap_or("")),
    ];
    match &r.result {
        Ok(e) => {
            let d = &e.diagnostics;
            f.extend(
                [
                    e.params.j,
                    e.params.alpha,
                    e.params.beta,
                    d.se_j,
                    d.se_alpha,
                    d.se_beta,
                ]
                .map(|v| v.to_string()),
            );
            f.push(d.rows.to_string());
            f.extend([d.residual_rms, d.r2, d.condition].map(|v| v.to_string()));
            f.push(d.identifiable.to_string());
            f.push(d.lif_window.to_string());
            f.extend([d.sample_period_s, d.start_s, d.end_s].map(|v| v.to_string()));
            f.push(d.solver.to_string());
            f.push(d.window.to_string());
            f.push(String::new());
        }
        Err(msg) => {
            f.extend(std::iter::repeat_n(String::new(), 17));
            f.push(csv_field(&msg.to_string()));
        }
    }
    if with_truth {
        match truth {
            Some(t) => f.extend([t.j, t.alpha, t.beta, t.ke].map(|v| v.to_string())),
            None => f.extend(std::iter::repeat_n(String::new(), 4)),
        }
        match truth.and_then(|t| r.errors(t, kt)) {
            Some(e) => f.extend(e.map(|v| v.to_string())),
            None => f.extend(std::iter::repeat_n(String::new(), 3)),
        }
    }
    f.join(",")
}

pub(super) fn write_rows(
    w: &mut impl Write,
    rows: &[Row],
    format: Format,
    cfg: &EstimateConfig,
    with_truth: bool,
    problems: &[String],
) -> anyhow::Result<()> {
    let kt = cfg.torque_constant;
    match format {
        Format::Csv => {
            let mut header: Vec<&str> = COLUMNS.to_vec();
            if with_truth {
                header.extend(TRUTH_COLUMNS);
            }
            writeln!(w, "{}", header.join(","))?;
            for r in rows {
                writeln!(
                    w,
                    "{}",
                    csv_line(&r.stroke, r.truth.as_ref(), kt, with_truth)
                )?;
            }
        }
        Format::Table => {
            write!(
                w,
                "{:<12} {:<9} {:>4} {:<5} {:>10} {:>10} {:>8} {:>6} {:>8} {:>9} {:>5}",
                "operation",
                "door",
                "O/C",
                "dir",
                "J",
                "alpha",
                "beta",
                "rows",
                "r2",
                "cond",
                "ident"
            )?;
            if with_truth {
                write!(w, " {:>7} {:>7} {:>7}", "eJ%", "ealpha%", "ebeta%")?;
            }
            writeln!(w)?;
            for r in rows {
                let s = &r.stroke;
                write!(
                    w,
                    "{:<12} {:<9} {:>4} {:<5} ",
                    s.operation_id, s.door_id, s.profile_s, s.direction
                )?;
                match &s.result {
                    Ok(e) => {
                        let d = &e.diagnostics;
                        write!(
                            w,
                            "{:>10.4e} {:>10.4e} {:>8.4} {:>6} {:>8.5} {:>9.2e} {:>5}",
                            e.params.j,
                            e.params.alpha,
                            e.params.beta,
                            d.rows,
                            d.r2,
                            d.condition,
                            if d.identifiable { "yes" } else { "NO" }
                        )?;
                        if let Some(er) = r.errors(kt).filter(|_| with_truth) {
                            write!(
                                w,
                                " {:>7.3} {:>7.3} {:>7.3}",
                                100.0 * er[0],
                                100.0 * er[1],
                                100.0 * er[2]
                            )?;
                        }
                    }
                    Err(msg) => write!(w, "error: {msg}")?,
                }
                writeln!(w)?;
            }
            let failed = rows.iter().filter(|r| r.stroke.result.is_err()).count();
            let unid = rows
                .iter()
                .filter(|r| matches!(&r.stroke.result, Ok(e) if !e.diagnostics.identifiable))
                .count();
            writeln!(
                w,
                "{} strokes: {} estimated ({} not identifiable), {} failed; Kt = {} N m/A, \
                 window {}, solver {}",
                rows.len(),
                rows.len() - failed,
                unid,
                failed,
                kt,
                cfg.window,
                cfg.solver
            )?;
        }
        Format::Json | Format::Jsonl => {
            let objs: Vec<serde_json::Value> = rows
                .iter()
                .map(|r| row_json(&r.stroke, r.truth.as_ref(), kt, with_truth))
                .collect();
            if format == Format::Json {
                let doc = serde_json::json!({
                    "config": cfg,
                    "strokes": objs,
                    "skipped": problems,
                });
                writeln!(w, "{}", serde_json::to_string_pretty(&doc)?)?;
            } else {
                for o in objs {
                    writeln!(w, "{o}")?;
                }
            }
        }
    }
    Ok(())
}

pub(super) fn period_label(ts: Option<f64>) -> String {
    match ts {
        None => "-".into(),
        Some(t) if t >= 1e-3 && (t * 1e3).fract().abs() < 1e-9 => format!("{} ms", t * 1e3),
        Some(t) => format!("{} µs", (t * 1e6).round()),
    }
}

pub(super) fn write_accuracy(
    w: &mut impl Write,
    acc: &[AccuracyRow],
    format: Format,
    cfg: &EstimateConfig,
) -> anyhow::Result<()> {
    match format {
        Format::Table => {
            writeln!(
                w,
                "accuracy vs truth.csv (|relative error| of J/Kt, α/Kt, β/Kt; window {}, solver {}, {})",
                cfg.window,
                cfg.solver,
                match cfg.lif_window {
                    Some(l) => format!("L = {l}"),
                    None => format!("L = {} s / Ts", cfg.lif_span_s),
                }
            )?;
            writeln!(
                w,
                "{:<6} {:>7} {:>7} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
                "dir",
                "Ts",
                "strokes",
                "failed",
                "unid",
                "J med",
                "J p90",
                "α med",
                "α p90",
                "β med",
                "β p90"
            )?;
            let pct = |x: f64| {
                if x.is_finite() {
                    format!("{:.3}%", 100.0 * x)
                } else {
                    "-".into()
                }
            };
            for a in acc {
                writeln!(
                    w,
                    "{:<6} {:>7} {:>7} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
                    a.direction,
                    period_label(a.sample_period_s),
                    a.strokes,
                    a.failed,
                    a.unidentifiable,
                    pct(a.median_err_j),
                    pct(a.p90_err_j),
                    pct(a.median_err_alpha),
                    pct(a.p90_err_alpha),
                    pct(a.median_err_beta),
                    pct(a.p90_err_beta)
                )?;
            }
        }
        Format::Csv => {
            writeln!(
                w,
                "direction,sample_period_s,strokes,estimated,failed,unidentifiable,\
                 median_err_J,p90_err_J,median_err_alpha,p90_err_alpha,median_err_beta,p90_err_beta"
            )?;
            for a in acc {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{},{},{},{}",
                    a.direction,
                    a.sample_period_s.map(|t| t.to_string()).unwrap_or_default(),
                    a.strokes,
                    a.estimated,
                    a.failed,
                    a.unidentifiable,
                    a.median_err_j,
                    a.p90_err_j,
                    a.median_err_alpha,
                    a.p90_err_alpha,
                    a.median_err_beta,
                    a.p90_err_beta
                )?;
            }
        }
        Format::Json => {
            let doc = serde_json::json!({ "config": cfg, "accuracy": acc });
            writeln!(w, "{}", serde_json::to_string_pretty(&doc)?)?;
        }
        Format::Jsonl => {
            for a in acc {
                writeln!(w, "{}", serde_json::to_string(a)?)?;
            }
        }
    }
    Ok(())
}
