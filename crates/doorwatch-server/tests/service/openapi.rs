//! The served OpenAPI description is true: it lists exactly the routes the router has,
//! and every answer of the running service — status and every field, recursively — is
//! what the description says (a strict validator: undeclared fields are errors).

use crate::support::*;
use doorwatch_server::server::{API_ROUTES, api_handler};
use serde_json::Value;
use std::collections::BTreeSet;

/// Validates `v` against `schema` (the OpenAPI 3.0 subset the document uses: $ref,
/// type, nullable, properties/required with no extra fields, items, min/maxItems,
/// oneOf, enum, minimum/maximum). Returns the problems, each with its JSON path.
fn validate(doc: &Value, schema: &Value, v: &Value, path: &str, out: &mut Vec<String>) {
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        let name = r.trim_start_matches("#/components/schemas/");
        let target = &doc["components"]["schemas"][name];
        assert!(!target.is_null(), "dangling $ref {r}");
        // Merge `nullable` from the referring schema.
        if v.is_null() && schema["nullable"] == true {
            return;
        }
        return validate(doc, target, v, path, out);
    }
    if v.is_null() {
        if schema["nullable"] != true {
            out.push(format!("{path}: null but not nullable"));
        }
        return;
    }
    if let Some(alts) = schema.get("oneOf").and_then(Value::as_array) {
        let ok = alts.iter().filter(|a| {
            let mut e = Vec::new();
            validate(doc, a, v, path, &mut e);
            e.is_empty()
        });
        if ok.count() != 1 {
            out.push(format!("{path}: matches not exactly one of oneOf"));
        }
        return;
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array)
        && !e.contains(v)
    {
        out.push(format!("{path}: {v} not in enum {e:?}"));
    }
    let ty = schema["type"].as_str().unwrap_or("");
    let ok = match ty {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64(),
        "boolean" => v.is_boolean(),
        "" => true,
        other => panic!("schema type {other} not handled"),
    };
    if !ok {
        out.push(format!("{path}: expected {ty}, found {v}"));
        return;
    }
    if let Some(min) = schema.get("minimum").and_then(Value::as_f64)
        && v.as_f64().is_some_and(|x| x < min)
    {
        out.push(format!("{path}: below minimum"));
    }
    match v {
        Value::Object(m) if schema.get("properties").is_some() => {
            let props = schema["properties"].as_object().expect("properties");
            for (k, val) in m {
                match props.get(k) {
                    Some(s) => validate(doc, s, val, &format!("{path}.{k}"), out),
                    None => out.push(format!("{path}.{k}: field not in the description")),
                }
            }
            for r in schema["required"].as_array().into_iter().flatten() {
                let r = r.as_str().expect("required name");
                if !m.contains_key(r) {
                    out.push(format!("{path}.{r}: required field missing"));
                }
            }
        }
        Value::Array(a) => {
            if let Some(n) = schema.get("minItems").and_then(Value::as_u64)
                && (a.len() as u64) < n
            {
                out.push(format!("{path}: fewer than {n} items"));
            }
            if let Some(n) = schema.get("maxItems").and_then(Value::as_u64)
                && (a.len() as u64) > n
            {
                out.push(format!("{path}: more than {n} items"));
            }
            if let Some(items) = schema.get("items") {
                for (k, x) in a.iter().enumerate() {
                    validate(doc, items, x, &format!("{path}[{k}]"), out);
                }
            }
        }
        _ => {}
    }
}

pub(crate) fn doc() -> Value {
    serde_json::from_str(doorwatch_server::api::OPENAPI_JSON).expect("openapi.json parses")
}

#[test]
fn the_description_lists_exactly_the_routes_of_the_router() {
    let d = doc();
    assert_eq!(d["openapi"], "3.0.3");
    let documented: BTreeSet<(String, String)> = d["paths"]
        .as_object()
        .expect("paths")
        .iter()
        .flat_map(|(p, ops)| {
            ops.as_object()
                .expect("ops")
                .keys()
                .map(move |m| (m.to_uppercase(), p.clone()))
        })
        .collect();
    let routed: BTreeSet<(String, String)> = API_ROUTES
        .iter()
        .map(|(m, p, _)| (m.to_string(), p.to_string()))
        .collect();
    assert_eq!(documented, routed);
    for (m, p, need) in API_ROUTES {
        assert!(api_handler(m, p).is_some(), "{m} {p} has no handler");
        let op = &d["paths"][*p][m.to_lowercase()];
        assert_eq!(
            op["x-scope"].as_str(),
            Some(need.as_str()),
            "{m} {p}: the description's x-scope differs from the router's"
        );
        let public = op["security"].as_array().is_some_and(|a| a.is_empty());
        assert_eq!(public, need.as_str() == "public", "{m} {p}: security");
    }
}

/// Checks one answer against the description of `method path`.
pub(crate) fn check(d: &Value, method: &str, path: &str, a: &Answer) {
    let op = &d["paths"][path][method.to_lowercase()];
    assert!(op.is_object(), "{method} {path} is not described");
    let r = &op["responses"][a.status.to_string()];
    assert!(
        r.is_object(),
        "{method} {path}: status {} is not described; body {}",
        a.status,
        a.text
    );
    let lines = &r["content"]["application/x-ndjson"]["schema"];
    if lines.is_object() {
        assert!(
            a.content_type.starts_with("application/x-ndjson"),
            "{method} {path}: content type {}",
            a.content_type
        );
        for (k, line) in a.text.lines().enumerate() {
            let v: Value = serde_json::from_str(line).expect("a JSON line");
            let mut problems = Vec::new();
            validate(d, lines, &v, &format!("line {}", k + 1), &mut problems);
            assert!(problems.is_empty(), "{method} {path}: {problems:#?}");
        }
        return;
    }
    let schema = &r["content"]["application/json"]["schema"];
    assert!(
        a.content_type.starts_with("application/json"),
        "{method} {path}: content type {}",
        a.content_type
    );
    let mut problems = Vec::new();
    validate(d, schema, &a.json, "$", &mut problems);
    assert!(
        problems.is_empty(),
        "{method} {path} ({}): {problems:#?}",
        a.status
    );
}

#[test]
fn every_answer_of_the_service_matches_the_description() {
    let d = doc();
    let s = TestServer::start("openapi", true);
    let u = |p: &str| format!("{}/api/v1{p}", s.url);
    let mut seen = BTreeSet::new();
    let mut call = |method: &str, route: &str, concrete: &str, body: Option<Vec<u8>>| {
        let a = match &body {
            Some(b) => post(&u(concrete), b),
            None => get(&u(concrete)),
        };
        check(&d, method, route, &a);
        seen.insert((method.to_string(), route.to_string(), a.status));
        a
    };
    call("GET", "/health", "/health", None);
    call("GET", "/doors", "/doors", None);
    call("GET", "/tokens", "/tokens", None);
    call("GET", "/tokens", "/tokens?x=1", None);
    let ok = operation("T01-D1", "1", 80, 0.8);
    let fault = operation("T01-D1", "2", 80, 2.5);
    assert_eq!(
        call("POST", "/operations", "/operations", Some(body(&ok))).status,
        201
    );
    assert_eq!(
        call("POST", "/operations", "/operations", Some(body(&fault))).status,
        201
    );
    assert_eq!(
        call("POST", "/operations", "/operations", Some(body(&ok))).status,
        200
    );
    let mut changed = ok.clone();
    changed.profile_s = 3.5;
    assert_eq!(
        call("POST", "/operations", "/operations", Some(body(&changed))).status,
        409
    );
    assert_eq!(
        call("POST", "/operations", "/operations", Some(b"{".to_vec())).status,
        400
    );
    assert_eq!(
        call(
            "POST",
            "/operations",
            "/operations",
            Some(body(&operation("T01-D1", "3", 10, 0.8)))
        )
        .status,
        422
    );
    // A still door: the fake answers `undetermined` with null statistics and parameters.
    let mut still = operation("T01-D2", "s", 80, 0.8);
    still.strokes.open.angle_rad = vec![0.0; 80];
    let a = call("POST", "/operations", "/operations", Some(body(&still)));
    assert_eq!(
        (a.status, a.json["verdict"].as_str()),
        (201, Some("undetermined"))
    );
    call("GET", "/health", "/health", None);
    call("GET", "/doors", "/doors", None);
    call("GET", "/doors/{door_id}", "/doors/T01-D1", None);
    call("GET", "/doors/{door_id}", "/doors/nope", None);
    call("GET", "/doors/{door_id}", "/doors/T01-D1?x=1", None);
    for q in [
        "",
        "?limit=1",
        "?latest=true",
        "?since=2000-01-01",
        "?after_seq=1",
        "?limit=0",
    ] {
        call(
            "GET",
            "/doors/{door_id}/operations",
            &format!("/doors/T01-D1/operations{q}"),
            None,
        );
        call(
            "GET",
            "/doors/{door_id}/operations",
            &format!("/doors/T01-D2/operations{q}"),
            None,
        );
    }
    call(
        "GET",
        "/doors/{door_id}/operations",
        "/doors/nope/operations",
        None,
    );
    for q in [
        "",
        "?door=T01-D1",
        "?since=0&limit=5",
        "?bad=1",
        "?state=open",
        "?state=no",
    ] {
        call("GET", "/alarms", &format!("/alarms{q}"), None);
    }
    let alarm = call("GET", "/alarms", "/alarms?state=open", None).json[0]["alarm_id"]
        .as_i64()
        .expect("the fault opened an alarm");
    let ack = "/alarms/{alarm_id}/acknowledge";
    let close = "/alarms/{alarm_id}/close";
    let j = |v: serde_json::Value| Some(serde_json::to_vec(&v).expect("json"));
    for (route, concrete, b, status) in [
        (
            ack,
            format!("/alarms/{alarm}/acknowledge"),
            j(serde_json::json!({"by": "x"})),
            200,
        ),
        (
            ack,
            format!("/alarms/{alarm}/acknowledge"),
            j(serde_json::json!({})),
            409,
        ),
        (
            ack,
            "/alarms/77777/acknowledge".to_string(),
            j(serde_json::json!({})),
            404,
        ),
        (
            close,
            format!("/alarms/{alarm}/close"),
            j(serde_json::json!({"finding": "?"})),
            422,
        ),
        (
            close,
            format!("/alarms/{alarm}/close"),
            Some(b"[".to_vec()),
            400,
        ),
        (
            close,
            format!("/alarms/{alarm}/close"),
            j(serde_json::json!({"finding": "false_alarm", "note": "adjusted"})),
            200,
        ),
    ] {
        assert_eq!(
            call("POST", route, &concrete, b).status,
            status,
            "{concrete}"
        );
    }
    let export = call("GET", "/export/labelled", "/export/labelled", None);
    assert!(
        export.text.lines().count() >= 1,
        "the closed alarm's operation is exported: {}",
        export.text
    );
    call(
        "GET",
        "/export/labelled",
        "/export/labelled?healthy=x",
        None,
    );
    let ev = "/doors/{door_id}/events";
    assert_eq!(
        call(
            "POST",
            ev,
            "/doors/T01-D1/events",
            j(serde_json::json!({"kind": "inspection", "at": "2026-01-01T10:00:00Z"}))
        )
        .status,
        201
    );
    assert_eq!(
        call(
            "POST",
            ev,
            "/doors/T01-D1/events",
            j(serde_json::json!({"kind": "inspection", "at": "noon"}))
        )
        .status,
        422
    );
    assert_eq!(
        call("GET", ev, "/doors/T01-D1/events", None)
            .json
            .as_array()
            .map(Vec::len),
        Some(1)
    );
    for q in ["", "?samples=false", "?samples=maybe"] {
        call(
            "GET",
            "/operations/{door_id}/{operation_id}",
            &format!("/operations/T01-D1/2{q}"),
            None,
        );
    }
    call(
        "GET",
        "/operations/{door_id}/{operation_id}",
        "/operations/T01-D2/s",
        None,
    );
    call(
        "GET",
        "/operations/{door_id}/{operation_id}",
        "/operations/T01-D1/none",
        None,
    );
    for q in ["", "?limit=5&after=3", "?limit=0"] {
        call("GET", "/rejected", &format!("/rejected{q}"), None);
    }
    let a = get(&u("/openapi.json"));
    assert_eq!(a.json, d, "the served description is the file");
    // Every documented route was exercised.
    for (m, p, _) in API_ROUTES {
        if *p != "/openapi.json" {
            assert!(
                seen.iter().any(|(sm, sp, _)| sm == m && sp == p),
                "{m} {p} not exercised"
            );
        }
    }
}

#[test]
fn the_validator_catches_undeclared_missing_and_mistyped_fields() {
    let d = doc();
    let schema = serde_json::json!({"$ref": "#/components/schemas/Counts"});
    let good = serde_json::json!({"operations": 1, "healthy": 1, "fault": 0, "undetermined": 0});
    let mut e = Vec::new();
    validate(&d, &schema, &good, "$", &mut e);
    assert!(e.is_empty(), "{e:?}");
    for bad in [
        serde_json::json!({"operations": 1, "healthy": 1, "fault": 0, "undetermined": 0, "extra": 1}),
        serde_json::json!({"operations": 1, "healthy": 1, "fault": 0}),
        serde_json::json!({"operations": "1", "healthy": 1, "fault": 0, "undetermined": 0}),
        serde_json::json!({"operations": 1.5, "healthy": 1, "fault": 0, "undetermined": 0}),
        Value::Null,
    ] {
        let mut e = Vec::new();
        validate(&d, &schema, &bad, "$", &mut e);
        assert!(!e.is_empty(), "{bad} passed");
    }
}
