//! The dashboard's alarms: `/alarms?state=…` lists alarm records with a filter by state,
//! and each active alarm has its acknowledge and close forms. The forms are posted by
//! the served script `/assets/alarms.js` as JSON to the API (no inline script, so a
//! strict Content-Security-Policy holds); without JavaScript the list still shows.

use crate::dashboard::{enc, num, page, read};
use crate::service::Service;
use crate::store::{AlarmQuery, AlarmRecord};
use axum::extract::{Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use doorwatch::door::alarm::AlarmState;
use doorwatch_chart::esc;
use std::fmt::Write;
use std::sync::Arc;

/// The most alarms the page lists.
pub const PAGE_ALARMS: usize = 500;

fn forms(a: &AlarmRecord) -> String {
    if !a.state.is_active() {
        return String::new();
    }
    let mut f = String::new();
    if a.state == AlarmState::Open {
        let _ = write!(
            f,
            r#"<form class="act" data-api="/api/v1/alarms/{id}/acknowledge"><input name="by" placeholder="your name" maxlength="200"><button>Acknowledge</button></form>"#,
            id = a.alarm_id
        );
    }
    let _ = write!(
        f,
        r#"<form class="act" data-api="/api/v1/alarms/{id}/close"><input name="finding" placeholder="roller, false_alarm, no_fault_found" required maxlength="64" list="findings"><input name="note" placeholder="note" maxlength="1000"><input name="by" placeholder="your name" maxlength="200"><button>Close</button></form>"#,
        id = a.alarm_id
    );
    f
}

/// The alarm table; `actions`: with the acknowledge and close forms.
pub fn alarm_table(rows: &[AlarmRecord], actions: bool) -> String {
    if rows.is_empty() {
        return r#"<p class="quiet">No alarms.</p>"#.into();
    }
    let mut t = String::from(
        "<table class=\"ops alarms\"><thead><tr><th>#</th><th>state</th><th>door</th><th>opened</th><th>class</th><th>faults</th><th>latest fault</th><th>SPE</th><th>T²</th><th>health index</th><th>finding</th>",
    );
    if actions {
        t.push_str("<th>action</th>");
    }
    t.push_str("</tr></thead><tbody>");
    for a in rows {
        let _ = write!(
            t,
            r#"<tr class="alarm {st}" id="alarm-{id}"><td>{id}</td><td>{st}{trend}</td><td><a href="/doors/{de}">{d}</a></td><td>{opened}</td><td>{class}</td><td>{faults}</td><td>{last}</td><td>{spe}</td><td>{t2}</td><td>{hi}</td><td>{finding}</td>"#,
            st = a.state.as_str(),
            id = a.alarm_id,
            trend = if a.trend_alarm { " (trend)" } else { "" },
            de = enc(&a.door_id),
            d = esc(&a.door_id),
            opened = esc(&a.opened_at),
            class = esc(&a.class),
            faults = a.faults,
            last = esc(&a.last_fault_at),
            spe = num(a.severity.spe),
            t2 = num(a.severity.t2),
            hi = num(a.health_index),
            finding = esc(a.finding.as_deref().unwrap_or("")),
        );
        if actions {
            let _ = write!(t, "<td>{}</td>", forms(a));
        }
        t.push_str("</tr>");
    }
    t.push_str("</tbody></table>");
    t
}

/// `GET /alarms?state=open|acknowledged|closed`.
pub async fn alarms_page(
    State(s): State<Arc<Service>>,
    Query(q): Query<Vec<(String, String)>>,
) -> Response {
    let want = q
        .iter()
        .find(|(k, _)| k == "state")
        .and_then(|(_, v)| AlarmState::parse(v));
    let classes: Vec<String> = s
        .engine
        .per_door()
        .map(|j| j.model.classes().to_vec())
        .unwrap_or_default();
    let query = AlarmQuery {
        state: want,
        limit: PAGE_ALARMS,
        ..AlarmQuery::default()
    };
    let rows = match read(move || s.store.alarms(&query)).await {
        Ok(r) => r,
        Err(r) => return r,
    };
    let mut b = String::from("<h1>Alarms</h1><p class=\"filters\">");
    for (label, st) in [
        ("all", None),
        ("open", Some(AlarmState::Open)),
        ("acknowledged", Some(AlarmState::Acknowledged)),
        ("closed", Some(AlarmState::Closed)),
    ] {
        let href = st.map_or("/alarms".to_string(), |s| format!("/alarms?state={s}"));
        let cls = if st == want { "on" } else { "" };
        let _ = write!(b, r#"<a class="filter {cls}" href="{href}">{label}</a> "#);
    }
    let _ = write!(
        b,
        "</p><p class=\"quiet\">Newest first, at most {PAGE_ALARMS} (the API pages further). One alarm per fault episode of a door; close it with what you found: the fault class, <code>false_alarm</code> or <code>no_fault_found</code> — closed alarms become training data (<code>doorwatch export</code>).</p><datalist id=\"findings\"><option value=\"false_alarm\"><option value=\"no_fault_found\">"
    );
    for c in classes.iter().filter(|c| c.as_str() != "normal") {
        let _ = write!(b, "<option value=\"{}\">", esc(c));
    }
    b.push_str("</datalist><p id=\"act-error\" class=\"error\"></p>");
    b.push_str(&alarm_table(&rows, true));
    b.push_str(r#"<script src="/assets/alarms.js"></script>"#);
    page("Alarms", &b).into_response()
}

/// `GET /assets/alarms.js`: posts the alarm forms as JSON, then reloads the page.
pub async fn script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        SCRIPT,
    )
        .into_response()
}

const SCRIPT: &str = r#"// The alarm forms: POST their fields as JSON to the API route in data-api.
(function () {
  document.addEventListener('submit', function (ev) {
    var f = ev.target;
    if (!f.dataset || !f.dataset.api) { return; }
    ev.preventDefault();
    var body = {};
    Array.prototype.forEach.call(f.elements, function (el) {
      if (el.name && el.value) { body[el.name] = el.value; }
    });
    // The session's CSRF token (cookie dw_csrf), echoed in a header another site cannot set.
    var m = document.cookie.match(/(?:^|; )dw_csrf=([0-9a-f]+)/);
    var headers = { 'Content-Type': 'application/json' };
    if (m) { headers['X-CSRF-Token'] = m[1]; }
    fetch(f.dataset.api, { method: 'POST', headers: headers,
                           body: JSON.stringify(body), credentials: 'same-origin' })
      .then(function (r) { return r.json().then(function (j) { return [r.ok, j]; }); })
      .then(function (x) {
        if (x[0]) { location.reload(); }
        else { document.getElementById('act-error').textContent = x[1].message || 'refused'; }
      })
      .catch(function (e) { document.getElementById('act-error').textContent = String(e); });
  });
})();
"#;
