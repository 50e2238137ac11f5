//! The evaluation report: SVG plots and an `index.html` that shows them with the
//! tables — self-contained and offline (no scripts, no fonts, no CDN).
//!
//! Files: `spe.svg`, `t2.svg` (control charts against the limits, coloured by true
//! class), `offsets.svg` (the six relative offsets by class), `confusion-METHOD.svg`
//! (one per identification method), `traces.svg` (one opening stroke per class: current,
//! speed and power-change rate), `index.html`; for a history, `fleet.html` ([`write_fleet`]).

use anyhow::Context;
use doorwatch::Operation;
use doorwatch::dataset::Direction;
use doorwatch::diagnose::evaluate::{
    Evaluation, PAPER_CLASSES, PAPER_TABLE4, PAPER_TABLE7, PAPER_TABLE7_AVERAGE, Record,
};
use doorwatch::diagnose::{DoorModel, OperationParams};
use doorwatch::identify::FeatureScratch;
use doorwatch_chart::{Axes, PALETTE, Svg, esc, legend};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

fn colour(e: &Evaluation, class: &str) -> &'static str {
    let i = e.classes.iter().position(|c| c == class).unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

fn legend_items(e: &Evaluation) -> Vec<(String, &'static str)> {
    e.classes
        .iter()
        .map(|c| (c.clone(), colour(e, c)))
        .collect()
}

/// A control chart of one statistic against its limit (log y), operations in dataset
/// order.
fn control_chart(
    e: &Evaluation,
    records: &[Record],
    name: &str,
    limit: f64,
    value: impl Fn(&Record) -> Option<f64>,
) -> String {
    let (w, h) = (900.0, 360.0);
    let mut s = Svg::new(w, h);
    let vals: Vec<(usize, f64, &str)> = records
        .iter()
        .enumerate()
        .filter_map(|(i, r)| value(r).map(|v| (i, v, r.truth.as_str())))
        .collect();
    let pos: Vec<f64> = vals.iter().map(|v| v.1).filter(|v| *v > 0.0).collect();
    let lo = pos
        .iter()
        .copied()
        .fold(limit, f64::min)
        .max(1e-6 * limit)
        .log10()
        .floor();
    let hi = pos
        .iter()
        .copied()
        .fold(limit, f64::max)
        .log10()
        .ceil()
        .max(lo + 1.0);
    let ax = Axes {
        x0: 70.0,
        y0: 40.0,
        w: w - 90.0,
        h: h - 100.0,
        xr: (0.0, records.len().max(1) as f64),
        yr: (lo, hi),
        log: true,
    };
    ax.draw(&mut s, "operation (dataset order)", name, true);
    for (i, v, t) in &vals {
        s.dot(ax.px(*i as f64 + 0.5), ax.py(*v), 2.6, colour(e, t));
    }
    let y = ax.py(limit);
    s.line((ax.x0, y), (ax.x0 + ax.w, y), "#c00", 1.5, "6,3");
    s.text(
        ax.x0 + ax.w - 4.0,
        y - 5.0,
        11.0,
        "end",
        &format!("limit {limit:.3}"),
    );
    let above = vals.iter().filter(|v| v.1 > limit).count();
    s.text(
        ax.x0,
        22.0,
        14.0,
        "start",
        &format!(
            "{name} per operation ({above} of {} above the limit)",
            vals.len()
        ),
    );
    legend(&mut s, ax.x0, h - 12.0, &legend_items(e));
    s.finish()
}

/// The six relative offsets by true class (strip plots).
fn offsets_chart(e: &Evaluation, records: &[Record]) -> String {
    let (pw, ph) = (290.0, 230.0);
    let (w, h) = (3.0 * pw + 20.0, 2.0 * ph + 70.0);
    let mut s = Svg::new(w, h);
    s.text(
        20.0,
        22.0,
        14.0,
        "start",
        "Relative parameter offsets x/x_ref − 1 (%) by true class (Table 2 order)",
    );
    let nc = e.classes.len().max(1) as f64;
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        let (col, row) = ((k % 3) as f64, (k / 3) as f64);
        let vals: Vec<(usize, f64)> = records
            .iter()
            .filter_map(|r| {
                let o = r.offsets?[k] * 100.0;
                let c = e.classes.iter().position(|c| *c == r.truth)?;
                o.is_finite().then_some((c, o))
            })
            .collect();
        let lo = vals.iter().map(|v| v.1).fold(0.0, f64::min);
        let hi = vals.iter().map(|v| v.1).fold(0.0, f64::max);
        let pad = 0.05 * (hi - lo).max(1.0);
        let ax = Axes {
            x0: 20.0 + col * pw + 55.0,
            y0: 40.0 + row * ph + 10.0,
            w: pw - 75.0,
            h: ph - 50.0,
            xr: (0.0, nc),
            yr: (lo - pad, hi + pad),
            log: false,
        };
        ax.draw(&mut s, "", &format!("{name} offset, %"), false);
        let z = ax.py(0.0);
        s.line((ax.x0, z), (ax.x0 + ax.w, z), "#888", 1.0, "3,3");
        let mut seen = vec![0usize; e.classes.len()];
        for (c, v) in &vals {
            // Deterministic jitter inside the class's column.
            let j = (seen[*c] as f64 * 0.618_034).fract();
            seen[*c] += 1;
            let x = ax.px(*c as f64 + 0.2 + 0.6 * j);
            s.dot(x, ax.py(*v), 1.8, colour(e, &e.classes[*c]));
        }
        for (c, name) in e.classes.iter().enumerate() {
            s.text(
                ax.px(c as f64 + 0.5),
                ax.y0 + ax.h + 14.0,
                10.0,
                "middle",
                name,
            );
        }
    }
    s.finish()
}

/// A confusion matrix as a heat map.
fn confusion_chart(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return Svg::new(10.0, 10.0).finish();
    };
    let c = &m.confusion;
    let cols: Vec<usize> = (0..c.predicted.len())
        .filter(|&j| c.counts.iter().any(|r| r[j] > 0) || j < e.trained_classes.len())
        .collect();
    let cell = 64.0;
    let (x0, y0) = (130.0, 70.0);
    let w = x0 + cell * cols.len() as f64 + 20.0;
    let h = y0 + cell * c.truth.len() as f64 + 50.0;
    let mut s = Svg::new(w.max(360.0), h);
    s.text(
        10.0,
        22.0,
        14.0,
        "start",
        &format!("Confusion matrix — {method}"),
    );
    s.text(
        x0 + cell * cols.len() as f64 / 2.0,
        46.0,
        12.0,
        "middle",
        "answer",
    );
    s.vtext(
        16.0,
        y0 + cell * c.truth.len() as f64 / 2.0,
        12.0,
        "true class",
    );
    for (i, t) in c.truth.iter().enumerate() {
        let total: usize = c.counts[i].iter().sum();
        s.text(x0 - 6.0, y0 + cell * (i as f64 + 0.55), 12.0, "end", t);
        for (jj, &j) in cols.iter().enumerate() {
            let n = c.counts[i][j];
            let f = if total > 0 {
                n as f64 / total as f64
            } else {
                0.0
            };
            let shade = (255.0 - 200.0 * f) as u8;
            let fill = format!("rgb({shade},{shade},255)");
            let x = x0 + cell * jj as f64;
            let y = y0 + cell * i as f64;
            s.rect(x, y, cell, cell, &fill, "#fff");
            let ink = if f > 0.6 { "white" } else { "black" };
            s.raw(&format!(
                r#"<text x="{:.1}" y="{:.1}" font-size="14" text-anchor="middle" fill="{ink}">{n}</text>
"#,
                x + cell / 2.0,
                y + cell / 2.0 + 5.0
            ));
        }
    }
    for (jj, &j) in cols.iter().enumerate() {
        s.text(
            x0 + cell * (jj as f64 + 0.5),
            y0 + cell * c.truth.len() as f64 + 16.0,
            11.0,
            "middle",
            &c.predicted[j],
        );
    }
    s.finish()
}

/// One opening stroke per class: current, speed and power-change rate.
fn traces_chart(
    e: &Evaluation,
    model: &DoorModel,
    samples: &BTreeMap<String, Operation>,
) -> String {
    let classes: Vec<&String> = e
        .classes
        .iter()
        .filter(|c| samples.contains_key(*c))
        .collect();
    let (pw, ph) = (300.0, 170.0);
    let w = 60.0 + pw * classes.len().max(1) as f64;
    let h = 60.0 + 3.0 * ph;
    let mut s = Svg::new(w, h);
    s.text(
        20.0,
        22.0,
        14.0,
        "start",
        "One opening stroke per true class: motor current, speed, normalised power-change rate (eq. 18)",
    );
    let mut fs = FeatureScratch::default();
    let pr = model.power_rate();
    for (ci, class) in classes.iter().enumerate() {
        let op = &samples[*class];
        let st = op.strokes.get(Direction::Open);
        let n = st.len();
        if n < 10 {
            continue;
        }
        let t = &st.time_s;
        let sgn = (st.angle_rad[n - 1] - st.angle_rad[0]).signum();
        let m = 5usize.min(n / 4).max(1);
        let speed: Vec<(f64, f64)> = (m..n - m)
            .map(|k| {
                (
                    t[k],
                    sgn * (st.angle_rad[k + m] - st.angle_rad[k - m]) / (t[k + m] - t[k - m]),
                )
            })
            .collect();
        let current: Vec<(f64, f64)> = (0..n).map(|k| (t[k], sgn * st.current_a[k])).collect();
        let mut out = vec![0.0; pr.len()];
        let rate: Vec<(f64, f64)> = match pr.compute_into(st, &mut fs, &mut out) {
            Ok(_) => {
                let seg = fs.segment();
                let f = fs.normalisation();
                seg.clone()
                    .zip(fs.rate().iter())
                    .map(|(k, r)| (t[k], r * f))
                    .collect()
            }
            Err(_) => Vec::new(),
        };
        let series: [(&str, &Vec<(f64, f64)>); 3] = [
            ("current, A", &current),
            ("speed, rad/s", &speed),
            ("dp/dτ (normalised)", &rate),
        ];
        for (ri, (label, pts)) in series.iter().enumerate() {
            if pts.is_empty() {
                continue;
            }
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for p in pts.iter() {
                lo = lo.min(p.1);
                hi = hi.max(p.1);
            }
            if ri == 2 {
                // The rate has spikes at the ends; show its central 98 %.
                let mut v: Vec<f64> = pts.iter().map(|p| p.1).collect();
                v.sort_by(f64::total_cmp);
                lo = v[v.len() / 100];
                hi = v[v.len() - 1 - v.len() / 100];
            }
            let pad = 0.05 * (hi - lo).max(1e-9);
            let ax = Axes {
                x0: 60.0 + pw * ci as f64,
                y0: 40.0 + ph * ri as f64 + 10.0,
                w: pw - 70.0,
                h: ph - 50.0,
                xr: (t[0], t[n - 1]),
                yr: (lo - pad, hi + pad),
                log: false,
            };
            let ylabel = if ci == 0 { *label } else { "" };
            ax.draw(&mut s, if ri == 2 { "time, s" } else { "" }, ylabel, true);
            let step = (pts.len() / 600).max(1);
            let poly: Vec<(f64, f64)> = pts
                .iter()
                .step_by(step)
                .map(|p| (ax.px(p.0), ax.py(p.1)))
                .collect();
            s.polyline(&poly, colour(e, class), 1.0);
            if ri == 0 {
                s.text(
                    ax.x0 + ax.w / 2.0,
                    ax.y0 - 6.0,
                    13.0,
                    "middle",
                    &format!(
                        "{class} (operation {}, {} s)",
                        op.operation_id, op.profile_s
                    ),
                );
            }
        }
    }
    s.finish()
}

fn pct_cell(v: Option<f64>) -> String {
    v.map_or("–".to_string(), |x| format!("{x:.1}"))
}

fn table7_html(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return String::new();
    };
    let mut s = String::from("<table><tr><th>O/C time</th>");
    for c in &e.classes {
        let _ = write!(s, "<th>{}</th>", esc(c));
    }
    s.push_str("<th class=\"sep\"></th>");
    for c in PAPER_CLASSES {
        let _ = write!(s, "<th class=\"paper\">paper {c}</th>");
    }
    s.push_str("</tr>\n");
    for (i, p) in e.settings.iter().enumerate() {
        let _ = write!(s, "<tr><td>{p} s</td>");
        for (j, v) in m.table7[i].iter().enumerate() {
            let n = m.counts[i][j];
            let _ = write!(s, "<td title=\"{n} operations\">{}</td>", pct_cell(*v));
        }
        s.push_str("<td class=\"sep\"></td>");
        match PAPER_TABLE7.iter().find(|r| (r.0 - p).abs() < 1e-9) {
            Some(r) => {
                for v in r.1 {
                    let _ = write!(s, "<td class=\"paper\">{v:.0}</td>");
                }
            }
            None => s.push_str("<td class=\"paper\" colspan=\"3\">–</td>"),
        }
        s.push_str("</tr>\n");
    }
    s.push_str("<tr class=\"avg\"><td>Average</td>");
    for v in &m.average {
        let _ = write!(s, "<td>{}</td>", pct_cell(*v));
    }
    s.push_str("<td class=\"sep\"></td>");
    for v in PAPER_TABLE7_AVERAGE {
        let _ = write!(s, "<td class=\"paper\">{v}</td>");
    }
    s.push_str("</tr></table>\n");
    s
}

fn table4_html(e: &Evaluation, kt: f64) -> String {
    let t = &e.table4;
    let mut s = String::from("<table><tr><th></th>");
    for c in &t.conditions {
        let _ = write!(s, "<th>{}</th>", esc(c));
    }
    s.push_str("<th class=\"sep\"></th>");
    for c in PAPER_CLASSES {
        let _ = write!(s, "<th class=\"paper\">paper {c}</th>");
    }
    s.push_str("</tr>\n");
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        let _ = write!(s, "<tr><td>{name}</td>");
        for row in &t.mean {
            let _ = write!(
                s,
                "<td>{}</td>",
                row[k].map_or("–".to_string(), |v| format!("{v:.5}"))
            );
        }
        s.push_str("<td class=\"sep\"></td>");
        for v in PAPER_TABLE4[k] {
            let _ = write!(s, "<td class=\"paper\">{v}</td>");
        }
        s.push_str("</tr>\n");
    }
    let _ = write!(
        s,
        "</table>\n<p class=\"note\">Means over {} operations per condition; J in kg m², α in N m s/rad, β in N m, at the recorded shaft with Kt = {kt} N m/A (the paper's values are at its spindle).</p>\n",
        t.operations
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(" / ")
    );
    s
}

/// Writes the report into `dir` (created if needed).
pub fn write(
    dir: &Path,
    title: &str,
    model: &DoorModel,
    e: &Evaluation,
    records: &[Record],
    samples: &BTreeMap<String, Operation>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let put = |name: &str, text: String| -> anyhow::Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))
    };
    let lim = model.pca().limits();
    put(
        "spe.svg",
        control_chart(e, records, "SPE", lim.spe, |r| r.spe),
    )?;
    put("t2.svg", control_chart(e, records, "T²", lim.t2, |r| r.t2))?;
    put("offsets.svg", offsets_chart(e, records))?;
    for m in &e.methods {
        put(&format!("confusion-{m}.svg"), confusion_chart(e, m))?;
    }
    put("traces.svg", traces_chart(e, model, samples))?;
    let d = &e.detection;
    let rate = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.2} %"));
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>doorwatch evaluation</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; max-width: 1100px; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 3px 10px; text-align: right; }}
th {{ background: #f4f4f4; }}
td:first-child {{ text-align: left; }}
.paper {{ color: #777; background: #fafafa; }}
.sep {{ border: none; width: 12px; background: white; }}
tr.avg td {{ font-weight: bold; }}
.note {{ color: #555; font-size: 90%; }}
img {{ max-width: 100%; border: 1px solid #eee; margin: 0.5em 0; }}
</style></head><body>
<h1>doorwatch evaluation</h1>
<p>{}</p>
<p>{} operations; classes trained: {}; methods: {} (the model's: <b>{}</b>).</p>
<h2>Detection</h2>
<p>False alarms: {} of {} healthy operations ({}). Missed detections: {} of {} faulty operations ({}). Undetermined: {}.
PCA on the six relative offsets, {} components, α = {}, rule {}; limits SPE {:.3}, T² {:.3}.</p>
"#,
        esc(title),
        e.operations,
        esc(&e.trained_classes.join(", ")),
        esc(&e.methods.join(", ")),
        esc(&e.primary),
        d.false_alarms,
        d.healthy,
        rate(d.false_alarm_rate),
        d.missed,
        d.faulty,
        rate(d.missed_rate),
        d.undetermined,
        model.pca().components(),
        model.pca().config().alpha,
        model.pca().rule(),
        lim.spe,
        lim.t2
    );
    h.push_str("<img src=\"spe.svg\" alt=\"SPE control chart\">\n<img src=\"t2.svg\" alt=\"T² control chart\">\n");
    for m in &e.methods {
        let me = e.method(m);
        let _ = write!(
            h,
            "<h2>Table 7 — accuracy (%) with <code>{}</code>{}</h2>\n<p>{:.2} % of all operations correct. A fault class the model was not trained on is correct when answered <code>unknown</code>.</p>\n",
            esc(m),
            if *m == e.primary {
                " (the model's method)"
            } else {
                ""
            },
            me.map_or(0.0, |x| x.overall)
        );
        h.push_str(&table7_html(e, m));
        let _ = writeln!(
            h,
            "<img src=\"confusion-{}.svg\" alt=\"confusion matrix {}\">",
            esc(m),
            esc(m)
        );
    }
    h.push_str("<h2>Table 4 — mean estimated parameters per condition</h2>\n");
    h.push_str(&table4_html(e, model.torque_constant()));
    h.push_str("<img src=\"offsets.svg\" alt=\"offsets by class\">\n");
    h.push_str("<h2>Signals</h2>\n<img src=\"traces.svg\" alt=\"stroke traces per class\">\n");
    let _ = write!(
        h,
        "<p class=\"note\">Written by doorwatch {}. All files are local; open index.html in any browser.</p>\n</body></html>\n",
        env!("CARGO_PKG_VERSION")
    );
    put("index.html", h)?;
    Ok(())
}

/// One faulty door's health index over its operations.
pub struct DoorTrend {
    /// The door.
    pub door_id: String,
    /// Its fault class (the answers').
    pub label: String,
    /// `(health index, fault verdict)` per operation, in time order.
    pub points: Vec<(Option<f64>, bool)>,
}

/// The fleet page of a history's evaluation: `fleet.html` with the fleet figures (as
/// `evaluate` prints them) and a chart (inline SVG) of each faulty door's health index
/// over its operations (1 = the mean size of the class's training faults; dots where the
/// verdict was a fault).
pub fn write_fleet(
    dir: &Path,
    title: &str,
    figures: &str,
    trends: &[DoorTrend],
) -> anyhow::Result<()> {
    use doorwatch_chart::{HLine, Series, Style, chart};
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut series = Vec::new();
    for (k, t) in trends.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()].to_string();
        // One line per run of operations with a health index (none while the door
        // re-commissions after a repair), the legend on the first; dots: fault verdicts.
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for (i, (h, _)) in t.points.iter().enumerate() {
            match h {
                Some(h) => runs.last_mut().map_or((), |r| r.push((i as f64, *h))),
                None if runs.last().is_some_and(|r| !r.is_empty()) => runs.push(Vec::new()),
                None => {}
            }
        }
        for (j, run) in runs.into_iter().filter(|r| !r.is_empty()).enumerate() {
            series.push(Series {
                name: if j == 0 {
                    format!("{} ({})", t.door_id, t.label)
                } else {
                    String::new()
                },
                points: run,
                color: color.clone(),
                point_colors: None,
                style: Style::Line,
            });
        }
        series.push(Series {
            name: String::new(),
            points: t
                .points
                .iter()
                .enumerate()
                .filter_map(|(i, (h, f))| h.filter(|_| *f).map(|h| (i as f64, h)))
                .collect(),
            color,
            point_colors: None,
            style: Style::Points,
        });
    }
    let svg = chart(
        "health index",
        "operation of the door",
        &series,
        &[HLine {
            y: 1.0,
            label: "mean training fault".into(),
            color: "#c00".into(),
        }],
        900.0,
        380.0,
    );
    let html = format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>doorwatch fleet evaluation</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; max-width: 1100px; }}
pre {{ background: #f8f8f8; padding: 1em; }}
.chart {{ background: #fff; max-width: 100%; height: auto; }}
.chart .plot {{ fill: #fafafa; stroke: #cfd8dc; }}
.chart .grid {{ stroke: #eceff1; }} .chart .tick {{ font-size: 11px; fill: #546e7a; }}
.chart .axis {{ font-size: 11px; fill: #546e7a; }} .chart .ct {{ font-size: 13px; font-weight: 600; fill: #222; }}
.chart .series {{ fill: none; stroke-width: 1.4; }} .chart .limit {{ stroke-width: 1.4; stroke-dasharray: 6 4; }}
.chart .limtext {{ font-size: 11px; }} .chart .legend {{ font-size: 11px; fill: #222; }} .chart .empty {{ fill: #90a4ae; }}
</style></head><body>
<h1>doorwatch fleet evaluation</h1>
<p>{}</p>
<p>Every door judged against its own healthy reference (per-door state), beside the
static rig-trained model judging each operation on its own. The chart: each faulty
door's health index over its operations (1 = the mean size of the class's training
faults; dots where the verdict was a fault; gaps while a repaired door re-commissions).</p>
<pre>{}</pre>
{svg}
</body></html>
"#,
        esc(title),
        esc(figures)
    );
    let p = dir.join("fleet.html");
    std::fs::write(&p, html).with_context(|| format!("cannot write {}", p.display()))
}
