//! The door page's state section: phase and reference, the health index over the
//! door's operations with the prognosis band to the limit (days to the limit and its
//! interval), and a time line of the door's maintenance events and alarms.

use crate::dashboard::num;
use crate::maintain::DoorStateView;
use crate::store::{AlarmRecord, EventRecord, OperationSummary};
use crate::time::parse_time_ms;
use doorwatch_chart::{HLine, Series, Style, chart, esc};
use std::fmt::Write;

fn days(v: Option<f64>) -> String {
    match v {
        Some(d) if d.is_finite() => format!("{d:.1} days"),
        _ => "unbounded".into(),
    }
}

/// The health-index chart: the index per operation, and from the latest operation the
/// projection to `limit` with its interval (three dashed lines: lower, central, upper).
fn health_chart(rows: &[OperationSummary], st: &DoorStateView, limit: f64) -> String {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .enumerate()
        .filter_map(|(k, r)| {
            let h = r.door.as_ref()?.health_index?;
            Some(((k + 1) as f64, h))
        })
        .collect();
    let colors: Vec<String> = rows
        .iter()
        .filter(|r| r.door.as_ref().and_then(|d| d.health_index).is_some())
        .map(|r| {
            if r.verdict == doorwatch::diagnose::Verdict::Fault {
                "#c62828".to_string()
            } else {
                "#2e7d32".to_string()
            }
        })
        .collect();
    let mut series = vec![Series {
        name: "health index".into(),
        points: pts.clone(),
        color: "#455a64".into(),
        point_colors: Some(colors),
        style: Style::LinePoints,
    }];
    if let (Some(t), Some(&(x, y))) = (&st.trend, pts.last())
        && let (Some(ops), Some(d)) = (t.ops_to_limit, t.days_to_limit)
        && ops.is_finite()
        && d > 0.0
    {
        let per_day = ops / d;
        let mut band = |name: &str, days: Option<f64>, color: &str| {
            if let Some(days) = days.filter(|v| v.is_finite()) {
                series.push(Series {
                    name: name.into(),
                    points: vec![(x, y), (x + days * per_day, limit)],
                    color: color.into(),
                    point_colors: None,
                    style: Style::Line,
                });
            }
        };
        band("prognosis", Some(d), "#ef6c00");
        band("interval", t.days_lo, "#ffb74d");
        band("", t.days_hi, "#ffb74d");
    }
    let lines = [HLine {
        y: limit,
        label: format!("limit {}", num(Some(limit))),
        color: "#c62828".into(),
    }];
    chart(
        "Health index and prognosis",
        "operation (oldest → newest)",
        &series,
        &lines,
        760.0,
        260.0,
    )
}

/// A time line of the door's operations (span), events (▲) and alarms (bars, from
/// opening to closing or the latest fault), `w` pixels wide.
fn timeline(rows: &[OperationSummary], events: &[EventRecord], alarms: &[AlarmRecord]) -> String {
    let t = |s: &str| parse_time_ms(s).ok().map(|v| v as f64);
    let at = |r: &OperationSummary| r.started_at.as_deref().or(Some(&r.received_at)).and_then(t);
    let mut times: Vec<f64> = rows.iter().filter_map(at).collect();
    times.extend(events.iter().filter_map(|e| t(&e.at)));
    times.extend(alarms.iter().filter_map(|a| t(&a.opened_at)));
    let (Some(lo), Some(hi)) = (
        times.iter().copied().reduce(f64::min),
        times.iter().copied().reduce(f64::max),
    ) else {
        return String::new();
    };
    let (w, h, m) = (760.0, 90.0, 20.0);
    let span = (hi - lo).max(1.0);
    let px = |v: f64| m + (v - lo) / span * (w - 2.0 * m);
    let mut s = format!(
        r##"<svg class="chart timeline" width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img" aria-label="events and alarms over time"><text class="ct" x="{m}" y="16">Events and alarms</text><line class="grid" x1="{m}" y1="60" x2="{}" y2="60" stroke="#90a4ae"/>"##,
        w - m
    );
    for r in rows {
        if let Some(x) = at(r) {
            let _ = write!(
                s,
                r##"<line x1="{0:.1}" y1="56" x2="{0:.1}" y2="64" stroke="#b0bec5"/>"##,
                px(x)
            );
        }
    }
    for a in alarms {
        let (Some(a0), a1) = (
            t(&a.opened_at),
            a.closed
                .as_ref()
                .and_then(|c| t(&c.at))
                .or_else(|| t(&a.last_fault_at)),
        ) else {
            continue;
        };
        let x0 = px(a0);
        let x1 = px(a1.unwrap_or(a0)).max(x0 + 3.0);
        let _ = write!(
            s,
            r##"<rect class="alarm-span" x="{x0:.1}" y="38" width="{:.1}" height="10" fill="#c62828"><title>alarm {} ({}, {}) opened {}</title></rect>"##,
            x1 - x0,
            a.alarm_id,
            esc(&a.class),
            a.state.as_str(),
            esc(&a.opened_at)
        );
    }
    for e in events {
        if let Some(x) = t(&e.at) {
            let x = px(x);
            let _ = write!(
                s,
                r##"<path class="event" d="M{x:.1} 66 l-6 12 h12 z" fill="#1565c0"><title>{} at {}{}</title></path>"##,
                e.kind.as_str(),
                esc(&e.at),
                e.note
                    .as_deref()
                    .map(|n| format!(": {}", esc(n)))
                    .unwrap_or_default()
            );
        }
    }
    let _ = write!(
        s,
        r#"<text class="tick" x="{m}" y="88">{}</text><text class="tick" x="{}" y="88" text-anchor="end">{}</text></svg>"#,
        esc(&crate::time::format_rfc3339_ms(lo as i64)),
        w - m,
        esc(&crate::time::format_rfc3339_ms(hi as i64))
    );
    s
}

/// The section: nothing when the door has no state.
pub fn state_section(
    st: Option<&DoorStateView>,
    rows: &[OperationSummary],
    events: &[EventRecord],
    alarms: &[AlarmRecord],
    limit: f64,
) -> String {
    let mut b = String::new();
    if let Some(st) = st {
        let _ = write!(
            b,
            r#"<h2>Door state</h2><table class="kv" id="door-state"><tr><th>phase</th><td>{}</td></tr><tr><th>operations in reference</th><td>{}</td></tr><tr><th>commissionings</th><td>{}</td></tr>"#,
            st.phase.as_str(),
            st.operations_in_reference,
            st.commissionings
        );
        if let Some(t) = &st.trend {
            let _ = write!(
                b,
                r#"<tr><th>health index</th><td>{} ({})</td></tr><tr><th>trend</th><td>{} per operation</td></tr><tr><th>days to limit</th><td id="days-to-limit">{} (interval {} – {}, {:.0} %)</td></tr>"#,
                num(t.health_index),
                esc(t.health_class.as_deref().unwrap_or("–")),
                num(t.slope),
                days(t.days_to_limit),
                days(t.days_lo),
                days(t.days_hi),
                t.confidence * 100.0
            );
        }
        b.push_str("</table>");
        if st.trend.is_some() {
            b.push_str(&health_chart(rows, st, limit));
        }
    }
    if !events.is_empty() || !alarms.is_empty() {
        b.push_str(&timeline(rows, events, alarms));
    }
    if !events.is_empty() {
        b.push_str("<h2>Events</h2><table class=\"ops\" id=\"events\"><thead><tr><th>at</th><th>kind</th><th>note</th><th>by</th></tr></thead><tbody>");
        for e in events {
            let _ = write!(
                b,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&e.at),
                e.kind.as_str(),
                esc(e.note.as_deref().unwrap_or("")),
                esc(e.by.as_deref().unwrap_or(""))
            );
        }
        b.push_str("</tbody></table>");
    }
    if !alarms.is_empty() {
        b.push_str("<h2>Alarms <a class=\"more\" href=\"/alarms\">all</a></h2>");
        b.push_str(&crate::alarm_page::alarm_table(alarms, false));
    }
    b
}
