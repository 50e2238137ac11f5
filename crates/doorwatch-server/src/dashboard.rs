//! The dashboard: server-rendered HTML with inline SVG charts, no external assets (the
//! machines are offline). A 40-line script polls `/api/v1/health` every 2 s and, when
//! `last_seq` changes, refetches the page and swaps its `<main>` (live update; without
//! JavaScript the pages still work, reloaded by hand).
//!
//! - `/` — the fleet: doors grouped by train, coloured by their latest verdict; recent
//!   alarms.
//! - `/doors/{door_id}` — the door's trends: SPE and T² against their limits, the six
//!   parameters over time, the latest operations.
//! - `/operations/{door_id}/{operation_id}` — one operation: verdict, statistics,
//!   parameters, contribution bars, current and speed traces (if samples are kept).
//! - `/alarms` — alarm records with state filters and the acknowledge and close forms
//!   ([`crate::alarm_page`]).

use crate::service::Service;
use crate::store::{AlarmQuery, DoorSummary, OperationSummary, OpsQuery, SixParams, StoreError};
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use doorwatch::Stroke;
use doorwatch::diagnose::{OperationParams, Verdict};
use doorwatch_chart::{HLine, Series, Style, bars, chart, esc};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Arc;

/// Percent-encodes a path segment.
pub fn enc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// A sort key: text runs with the number that follows each.
pub type NaturalKey = Vec<(String, u64)>;

/// A key that sorts `D2` before `D10`.
pub fn natural_key(s: &str) -> NaturalKey {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut num: Option<u64> = None;
    for c in s.chars() {
        if let Some(d) = c.to_digit(10) {
            num = Some(
                num.unwrap_or(0)
                    .saturating_mul(10)
                    .saturating_add(u64::from(d)),
            );
        } else {
            if let Some(n) = num.take() {
                out.push((std::mem::take(&mut text), n));
            }
            text.push(c);
        }
    }
    out.push((text, num.unwrap_or(0)));
    out
}

fn verdict_color(v: Verdict) -> &'static str {
    match v {
        Verdict::Healthy => "#2e7d32",
        Verdict::Fault => "#c62828",
        Verdict::Undetermined => "#9e9e9e",
    }
}

pub(crate) fn page(title: &str, body: &str) -> Html<String> {
    Html(format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>{t} — doorwatch</title><link rel="stylesheet" href="/assets/style.css"></head>
<body><header><a class="brand" href="/">doorwatch</a><nav><a href="/">Fleet</a><a href="/alarms">Alarms</a><a href="/api/v1/openapi.json">API</a></nav><span id="live-status" class="live">live</span></header>
<main id="live">{body}</main>
<footer>Door health from the PCA (SPE, T²) and rough-set diagnosis of every opening and closing. <span id="updated"></span></footer>
<script src="/assets/live.js"></script></body></html>"#,
        t = esc(title)
    ))
}

fn error_page(status: StatusCode, message: &str) -> Response {
    (
        status,
        page(
            "error",
            &format!(
                r#"<h1>{}</h1><p class="error">{}</p><p><a href="/">Back to the fleet</a></p>"#,
                status.as_u16(),
                esc(message)
            ),
        ),
    )
        .into_response()
}

pub(crate) async fn read<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, StoreError> + Send + 'static,
) -> Result<T, Response> {
    match tokio::task::spawn_blocking(f).await {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(error_page(StatusCode::SERVICE_UNAVAILABLE, &e.to_string())),
        Err(e) => Err(error_page(
            StatusCode::INTERNAL_SERVER_ERROR,
            &e.to_string(),
        )),
    }
}

pub(crate) fn badge(v: Verdict, class: &str) -> String {
    format!(
        r#"<span class="badge {}">{} · {}</span>"#,
        v.as_str(),
        v.as_str(),
        esc(class)
    )
}

pub(crate) fn num(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => {
            if x != 0.0 && !(1e-3..1e5).contains(&x.abs()) {
                format!("{x:.3e}")
            } else {
                format!("{x:.4}")
            }
        }
        _ => "–".into(),
    }
}

/// `GET /` — the fleet.
pub async fn fleet_page(State(s): State<Arc<Service>>) -> Response {
    let st = s.clone();
    let data = read(move || {
        let q = AlarmQuery {
            limit: 15,
            ..AlarmQuery::default()
        };
        Ok((st.store.doors()?, st.store.alarms(&q)?))
    })
    .await;
    let (doors, alarms) = match data {
        Ok(d) => d,
        Err(r) => return r,
    };
    let mut trains: BTreeMap<NaturalKey, (String, Vec<&DoorSummary>)> = BTreeMap::new();
    for d in &doors {
        trains
            .entry(natural_key(&d.train))
            .or_insert_with(|| (d.train.clone(), Vec::new()))
            .1
            .push(d);
    }
    let count = |v: Verdict| doors.iter().filter(|d| d.latest.verdict == v).count();
    let ops: i64 = doors.iter().map(|d| d.counts.operations).sum();
    let mut b = String::new();
    let _ = write!(
        b,
        r#"<h1>Fleet</h1><div class="cards"><div class="card"><b>{}</b> doors</div><div class="card"><b>{ops}</b> operations</div><div class="card fault"><b>{}</b> doors in fault</div><div class="card healthy"><b>{}</b> healthy</div><div class="card undetermined"><b>{}</b> undetermined</div></div>"#,
        doors.len(),
        count(Verdict::Fault),
        count(Verdict::Healthy),
        count(Verdict::Undetermined)
    );
    if doors.is_empty() {
        b.push_str(r#"<p class="quiet">No operations yet. Send some with <code>POST /api/v1/operations</code>, MQTT, or <code>doorwatch replay DATASET --to URL</code>.</p>"#);
    }
    for (train, mut list) in trains.into_values() {
        list.sort_by_key(|d| natural_key(&d.door_id));
        let _ = write!(
            b,
            r#"<section class="train"><h2>Train {}</h2><div class="doors">"#,
            esc(&train)
        );
        for d in list {
            let short = d
                .door_id
                .strip_prefix(&format!("{}-", d.train))
                .unwrap_or(&d.door_id);
            let _ = write!(
                b,
                r#"<a class="door {v}" id="door-{id}" data-door="{raw}" href="/doors/{id}" title="{raw}: latest {v} ({cls}), operation {op} at {at}"><span class="dname">{short}</span><span class="dstate">{v} · {cls}</span><span class="dcounts">{n} ops · {f} fault{fs}</span></a>"#,
                v = d.latest.verdict.as_str(),
                id = enc(&d.door_id),
                raw = esc(&d.door_id),
                cls = esc(&d.latest.class),
                op = esc(&d.latest.operation_id),
                at = esc(&d.latest.received_at),
                short = esc(short),
                n = d.counts.operations,
                f = d.counts.fault,
                fs = if d.counts.fault == 1 { "" } else { "s" }
            );
        }
        b.push_str("</div></section>");
    }
    b.push_str(r#"<h2>Recent alarms <a class="more" href="/alarms">all</a></h2>"#);
    b.push_str(&crate::alarm_page::alarm_table(&alarms, false));
    page("Fleet", &b).into_response()
}

/// The most operations a trend page plots.
pub const TREND_POINTS: usize = 500;

/// `GET /doors/{door_id}` — the door's trends.
pub async fn door_page(State(s): State<Arc<Service>>, Path(door_id): Path<String>) -> Response {
    let id = door_id.clone();
    let st = s.clone();
    let data = read(move || {
        let d = crate::maintain::door_detail(&st, &id)?;
        let q = OpsQuery {
            since_ms: None,
            after_seq: None,
            limit: TREND_POINTS,
            latest: true,
        };
        let alarms = st.store.alarms(&AlarmQuery {
            door_id: Some(id.clone()),
            limit: 100,
            ..AlarmQuery::default()
        })?;
        Ok((
            d,
            st.store.door_operations(&id, q)?,
            st.store.events(&id)?,
            alarms,
        ))
    })
    .await;
    let (detail, rows, events, alarms) = match data {
        Ok(x) => x,
        Err(r) => return r,
    };
    let limit = s.engine.per_door().map_or(1.0, |j| j.config.limit);
    let state = detail.as_ref().and_then(|d| d.state.clone());
    let Some(door) = detail.map(|d| d.summary) else {
        return error_page(
            StatusCode::NOT_FOUND,
            &format!("door `{door_id}` has no stored operations"),
        );
    };
    let colors: Vec<String> = rows
        .iter()
        .map(|r| verdict_color(r.verdict).to_string())
        .collect();
    let xs: Vec<f64> = (1..=rows.len()).map(|k| k as f64).collect();
    let stat = |name: &str, get: &dyn Fn(&OperationSummary) -> Option<f64>, limit: Option<f64>| {
        let series = Series {
            name: String::new(),
            points: xs
                .iter()
                .zip(&rows)
                .map(|(x, r)| (*x, get(r).unwrap_or(f64::NAN)))
                .collect(),
            color: "#455a64".into(),
            point_colors: Some(colors.clone()),
            style: Style::LinePoints,
        };
        let lines: Vec<HLine> = limit
            .map(|y| HLine {
                y,
                label: format!("limit {}", num(Some(y))),
                color: "#c62828".into(),
            })
            .into_iter()
            .collect();
        chart(
            name,
            "operation (oldest → newest)",
            &[series],
            &lines,
            560.0,
            230.0,
        )
    };
    let last_limits = rows.last().map(|r| r.limits);
    let mut b = String::new();
    let _ = write!(
        b,
        r#"<p class="crumbs"><a href="/">Fleet</a> › train {} › door</p><h1 id="door-title">Door {} {}</h1><p>{} operations: {} healthy, {} fault, {} undetermined. Latest: operation <a href="/operations/{}/{}">{}</a> at {}.</p>"#,
        esc(&door.train),
        esc(&door.door_id),
        badge(door.latest.verdict, &door.latest.class),
        door.counts.operations,
        door.counts.healthy,
        door.counts.fault,
        door.counts.undetermined,
        enc(&door.door_id),
        enc(&door.latest.operation_id),
        esc(&door.latest.operation_id),
        esc(&door.latest.received_at)
    );
    b.push_str(&crate::door_state_page::state_section(
        state.as_ref(),
        &rows,
        &events,
        &alarms,
        limit,
    ));
    let _ = write!(
        b,
        r#"<h2>Detection statistics <span class="quiet">(last {} operations; dots coloured by verdict)</span></h2><div class="grid2" id="trend">"#,
        rows.len()
    );
    b.push_str(&stat(
        "SPE (Q)",
        &|r| r.spe,
        last_limits.and_then(|l| l.spe),
    ));
    b.push_str(&stat(
        "Hotelling T²",
        &|r| r.t2,
        last_limits.and_then(|l| l.t2),
    ));
    b.push_str("</div><h2>Estimated parameters</h2><div class=\"grid3\">");
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        let series = Series {
            name: String::new(),
            points: xs
                .iter()
                .zip(&rows)
                .map(|(x, r)| {
                    (
                        *x,
                        r.params
                            .map(|p: SixParams| p.to_array()[k])
                            .unwrap_or(f64::NAN),
                    )
                })
                .collect(),
            color: if k < 3 {
                "#1565c0".into()
            } else {
                "#ef6c00".into()
            },
            point_colors: None,
            style: Style::Line,
        };
        b.push_str(&chart(
            &param_title(name),
            "operation",
            &[series],
            &[],
            370.0,
            190.0,
        ));
    }
    b.push_str("</div><h2>Latest operations</h2><table class=\"ops\"><thead><tr><th>received</th><th>operation</th><th>verdict</th><th>SPE</th><th>T²</th><th>top variable</th></tr></thead><tbody>");
    for r in rows.iter().rev().take(50) {
        let _ = write!(
            b,
            r#"<tr><td>{}</td><td><a href="/operations/{}/{}">{}</a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>"#,
            esc(&r.received_at),
            enc(&r.door_id),
            enc(&r.operation_id),
            esc(&r.operation_id),
            badge(r.verdict, &r.class),
            num(r.spe),
            num(r.t2),
            esc(r.top_contributor.as_deref().unwrap_or("–"))
        );
    }
    b.push_str("</tbody></table>");
    page(&format!("Door {door_id}"), &b).into_response()
}

fn param_title(name: &str) -> String {
    let (sym, unit) = match &name[..name.len() - 2] {
        "J" => ("J", "kg m²"),
        "alpha" => ("α", "N m s/rad"),
        "beta" => ("β", "N m"),
        _ => (name, ""),
    };
    let stroke = if name.ends_with("_c") {
        "closing"
    } else {
        "opening"
    };
    format!("{sym} {stroke} ({unit})")
}

/// Speed by central differences (one-sided at the ends).
pub fn speed(s: &Stroke) -> Vec<f64> {
    let n = s.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let dt = s.time_s[b] - s.time_s[a];
            if dt > 0.0 {
                (s.angle_rad[b] - s.angle_rad[a]) / dt
            } else {
                0.0
            }
        })
        .collect()
}

fn thin(n: usize) -> usize {
    n.div_ceil(1500).max(1)
}

/// `GET /operations/{door_id}/{operation_id}` — one operation.
pub async fn operation_page(
    State(s): State<Arc<Service>>,
    Path((door_id, operation_id)): Path<(String, String)>,
) -> Response {
    let (d, o) = (door_id.clone(), operation_id.clone());
    let detail = match read(move || s.store.operation(&d, &o)).await {
        Ok(Some(x)) => x,
        Ok(None) => {
            return error_page(
                StatusCode::NOT_FOUND,
                &format!("no operation `{operation_id}` stored for door `{door_id}`"),
            );
        }
        Err(r) => return r,
    };
    let sm = &detail.summary;
    let dg = &detail.diagnosis;
    let mut b = String::new();
    let _ = write!(
        b,
        r#"<p class="crumbs"><a href="/">Fleet</a> › <a href="/doors/{}">door {}</a> › operation</p><h1>Operation {} {}</h1>"#,
        enc(&sm.door_id),
        esc(&sm.door_id),
        esc(&sm.operation_id),
        badge(sm.verdict, &sm.class)
    );
    let rules = if dg.rules.is_empty() {
        "–".to_string()
    } else {
        dg.rules
            .iter()
            .map(|r| esc(r))
            .collect::<Vec<_>>()
            .join("<br>")
    };
    let _ = write!(
        b,
        r#"<table class="kv"><tr><th>received</th><td>{}</td><th>source</th><td>{}</td></tr><tr><th>profile</th><td>{} s</td><th>label given</th><td>{}</td></tr><tr><th>SPE</th><td>{} (limit {})</td><th>T²</th><td>{} (limit {})</td></tr><tr><th>φ</th><td>{} (limit {})</td><th>method</th><td>{}</td></tr><tr><th>reason</th><td>{}</td><th>rules</th><td>{}</td></tr></table>"#,
        esc(&sm.received_at),
        esc(&sm.source),
        sm.profile_s,
        esc(sm.label.as_deref().unwrap_or("–")),
        num(sm.spe),
        num(sm.limits.spe),
        num(sm.t2),
        num(sm.limits.t2),
        num(sm.phi),
        num(sm.limits.phi),
        esc(&dg.method),
        esc(sm.reason.as_deref().unwrap_or("–")),
        rules
    );
    if let Some(p) = dg.params {
        b.push_str("<h2>Parameters</h2><table class=\"ops\"><thead><tr><th></th>");
        for n in OperationParams::NAMES {
            let _ = write!(b, "<th>{}</th>", esc(n));
        }
        b.push_str("</tr></thead><tbody><tr><th>estimate</th>");
        for v in p.to_array() {
            let _ = write!(b, "<td>{}</td>", num(Some(v)));
        }
        b.push_str("</tr>");
        if let Some(off) = dg.offsets {
            b.push_str("<tr><th>offset</th>");
            for v in off {
                let _ = write!(b, "<td>{}</td>", num(Some(v)));
            }
            b.push_str("</tr>");
        }
        b.push_str("</tbody></table>");
    }
    b.push_str("<div class=\"grid2\">");
    if !dg.contributions.is_empty() {
        b.push_str(&bars(
            "Contributions to the alarm statistic",
            &dg.contributions,
            460.0,
        ));
    }
    b.push_str("</div>");
    match &detail.samples {
        Some(st) => {
            b.push_str("<h2>Traces</h2><div class=\"grid2\">");
            let mk = |s: &Stroke, ys: &[f64], name: &str, color: &str| {
                let step = thin(s.len());
                Series {
                    name: name.into(),
                    points: s.time_s.iter().zip(ys).step_by(step).map(|(t, y)| (*t, *y)).collect(),
                    color: color.into(),
                    point_colors: None,
                    style: Style::Line,
                }
            };
            let cur = [
                mk(&st.open, &st.open.current_a, "opening", "#1565c0"),
                mk(&st.close, &st.close.current_a, "closing", "#ef6c00"),
            ];
            b.push_str(&chart("Motor current (A)", "time in stroke (s)", &cur, &[], 560.0, 240.0));
            let (so, sc) = (speed(&st.open), speed(&st.close));
            let spd = [mk(&st.open, &so, "opening", "#1565c0"), mk(&st.close, &sc, "closing", "#ef6c00")];
            b.push_str(&chart("Shaft speed (rad/s)", "time in stroke (s)", &spd, &[], 560.0, 240.0));
            b.push_str("</div>");
        }
        None => b.push_str(r#"<p class="quiet">Raw samples are not kept for this operation (start <code>doorwatch serve</code> with <code>--keep-samples</code> to see the current and speed traces).</p>"#),
    }
    let _ = write!(
        b,
        r#"<p><a href="/api/v1/operations/{}/{}">This operation as JSON</a></p>"#,
        enc(&sm.door_id),
        enc(&sm.operation_id)
    );
    page(&format!("Operation {operation_id} of {door_id}"), &b).into_response()
}

/// 404 page.
pub async fn not_found_page(uri: axum::http::Uri) -> Response {
    error_page(StatusCode::NOT_FOUND, &format!("no page `{}`", uri.path()))
}

/// `GET /assets/style.css`.
pub async fn style() -> Response {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE).into_response()
}

/// `GET /assets/live.js`.
pub async fn script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        SCRIPT,
    )
        .into_response()
}

const STYLE: &str = r#"
:root { --healthy: #2e7d32; --fault: #c62828; --undetermined: #9e9e9e; --ink: #263238; }
* { box-sizing: border-box; }
body { margin: 0; font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--ink); background: #f5f7f8; }
header { display: flex; align-items: center; gap: 24px; padding: 10px 24px; background: #263238; color: #fff; }
header a { color: #fff; text-decoration: none; margin-right: 16px; }
.brand { font-weight: 700; font-size: 17px; }
.live { margin-left: auto; font-size: 12px; padding: 2px 8px; border-radius: 10px; background: #37474f; }
.live.on { background: #2e7d32; } .live.off { background: #8d6e63; }
main { padding: 8px 24px 24px; max-width: 1240px; }
h1 { font-size: 22px; margin: 14px 0 10px; } h2 { font-size: 16px; margin: 20px 0 8px; }
a { color: #1565c0; }
.cards { display: flex; gap: 12px; flex-wrap: wrap; }
.card { background: #fff; border-radius: 6px; padding: 10px 16px; border-left: 5px solid #90a4ae; box-shadow: 0 1px 2px #0002; }
.card b { font-size: 20px; margin-right: 4px; }
.card.fault { border-color: var(--fault); } .card.healthy { border-color: var(--healthy); } .card.undetermined { border-color: var(--undetermined); }
.train { background: #fff; border-radius: 6px; padding: 4px 14px 14px; margin-top: 14px; box-shadow: 0 1px 2px #0002; }
.doors { display: flex; flex-wrap: wrap; gap: 10px; }
.door { display: flex; flex-direction: column; width: 128px; padding: 8px 10px; border-radius: 6px; color: #fff; text-decoration: none; box-shadow: 0 1px 3px #0003; }
.door.healthy { background: var(--healthy); } .door.fault { background: var(--fault); } .door.undetermined { background: var(--undetermined); }
.door:hover { outline: 3px solid #ffca28; }
.dname { font-size: 18px; font-weight: 700; } .dstate, .dcounts { font-size: 12px; opacity: .92; }
.badge { font-size: 13px; padding: 2px 9px; border-radius: 10px; color: #fff; vertical-align: middle; font-weight: 600; }
.badge.healthy { background: var(--healthy); } .badge.fault { background: var(--fault); } .badge.undetermined { background: var(--undetermined); }
table { border-collapse: collapse; background: #fff; box-shadow: 0 1px 2px #0002; }
th, td { padding: 4px 10px; border-bottom: 1px solid #eceff1; text-align: left; font-variant-numeric: tabular-nums; }
thead th { background: #eceff1; font-weight: 600; }
.kv th { color: #546e7a; font-weight: 600; }
.grid2, .grid3 { display: flex; flex-wrap: wrap; gap: 12px; }
.chart { background: #fff; border-radius: 6px; box-shadow: 0 1px 2px #0002; }
.chart .plot { fill: #fafafa; stroke: #cfd8dc; }
.chart .grid { stroke: #eceff1; } .chart .tick { font-size: 11px; fill: #546e7a; }
.chart .axis { font-size: 11px; fill: #546e7a; } .chart .ct { font-size: 13px; font-weight: 600; fill: var(--ink); }
.chart .series { fill: none; stroke-width: 1.4; } .chart .limit { stroke-width: 1.4; stroke-dasharray: 6 4; }
.chart .limtext { font-size: 11px; } .chart .legend { font-size: 11px; fill: var(--ink); } .chart .empty { fill: #90a4ae; }
.bars .bar { fill: #78909c; } .bars .bar.top { fill: var(--fault); }
.quiet { color: #607d8b; font-weight: normal; } .error { color: var(--fault); }
.crumbs { margin: 10px 0 0; color: #607d8b; } .more { font-size: 12px; font-weight: normal; margin-left: 8px; }
footer { padding: 12px 24px; color: #78909c; font-size: 12px; }
"#;

const SCRIPT: &str = r#"// Live update: poll the health endpoint; when something new is stored, refetch this
// page and swap its <main>.
(function () {
  var last = null, status = document.getElementById('live-status'), upd = document.getElementById('updated');
  function mark(ok) { status.className = 'live ' + (ok ? 'on' : 'off'); status.textContent = ok ? 'live' : 'offline'; }
  function refresh() {
    fetch(location.href, { cache: 'no-store' }).then(function (r) { return r.text(); }).then(function (html) {
      var doc = new DOMParser().parseFromString(html, 'text/html'), fresh = doc.getElementById('live');
      if (fresh) { document.getElementById('live').innerHTML = fresh.innerHTML; }
      upd.textContent = 'Updated ' + new Date().toLocaleTimeString() + '.';
    }).catch(function () { mark(false); });
  }
  function poll() {
    fetch('/api/v1/health', { cache: 'no-store' }).then(function (r) { return r.json(); }).then(function (h) {
      mark(true);
      if (last !== null && h.last_seq !== last) { refresh(); }
      last = h.last_seq;
    }).catch(function () { mark(false); }).then(function () { setTimeout(poll, 2000); });
  }
  poll();
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_and_encoding() {
        let mut v = vec!["T01-D10", "T01-D2", "T02-D1", "T01-D1"];
        v.sort_by_key(|s| natural_key(s));
        assert_eq!(v, ["T01-D1", "T01-D2", "T01-D10", "T02-D1"]);
        assert_eq!(enc("T01 D3/é"), "T01%20D3%2F%C3%A9");
    }

    #[test]
    fn speed_of_a_ramp_is_its_slope() {
        let s = Stroke {
            time_s: vec![0.0, 0.1, 0.2, 0.3],
            angle_rad: vec![0.0, 0.2, 0.4, 0.6],
            current_a: vec![0.0; 4],
            voltage_v: vec![0.0; 4],
        };
        assert!(speed(&s).iter().all(|v| (v - 2.0).abs() < 1e-12));
    }
}
