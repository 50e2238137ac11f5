#!/usr/bin/env python3
"""Writes crates/doorwatch-server/src/openapi.json, the OpenAPI 3 description of the
doorwatch service API. Run after changing the API; tests/service/openapi.rs checks every
route and every response field of the running service against the file.

    python3 crates/doorwatch-server/tools/gen_openapi.py
"""
import json
import pathlib

def ref(name):
    return {"$ref": f"#/components/schemas/{name}"}

def nullable(schema):
    return {**schema, "nullable": True}

NUM = {"type": "number"}
INT = {"type": "integer"}
STR = {"type": "string"}
BOOL = {"type": "boolean"}
TIME = {"type": "string", "format": "date-time", "description": "RFC 3339 UTC, milliseconds"}

def obj(props, required=None, description=None):
    o = {"type": "object", "additionalProperties": False, "properties": props,
         "required": sorted(props) if required is None else required}
    if description:
        o["description"] = description
    return o

VERDICT = {"type": "string", "enum": ["healthy", "fault", "undetermined"]}

diagnosis_props = {
    "operation_id": STR,
    "door_id": STR,
    "profile_s": {**NUM, "description": "EDCU open/close time setting, s"},
    "verdict": VERDICT,
    "class": {**STR, "description": "`normal`, a trained fault class (`roller`, `nut`, ...) or `unknown`"},
    "reason": nullable({**STR, "description": "why `undetermined`, or remarks"}),
    "params": nullable(ref("OperationParams")),
    "offsets": nullable({"type": "array", "items": NUM, "minItems": 6, "maxItems": 6,
                          "description": "relative offsets from the healthy reference, Table 2 order J_c, alpha_c, beta_c, J_o, alpha_o, beta_o"}),
    "spe": nullable({**NUM, "description": "squared prediction error (Q)"}),
    "t2": nullable({**NUM, "description": "Hotelling T²"}),
    "phi": nullable({**NUM, "description": "combined index φ"}),
    "limits": ref("Limits"),
    "top_contributor": nullable(STR),
    "contributions": {"type": "array", "description": "(variable, contribution) pairs, Table 2 order",
                      "items": {"type": "array", "minItems": 2, "maxItems": 2,
                                "items": {"oneOf": [STR, NUM]}}},
    "rules": {"type": "array", "items": STR, "description": "identification rules that matched"},
    "method": {**STR, "description": "identification method that produced `class`"},
}

stroke = obj({k: {"type": "array", "items": NUM} for k in ["time_s", "current_a", "voltage_v", "angle_rad"]},
             description="One stroke's samples, all arrays of equal length (50 to `--max-samples`, default 1000000), time strictly increasing, mean sample period 1 µs – 1 s.")

summary_props = {
    "seq": {**INT, "description": "insertion number, increasing over the database (a paging cursor)"},
    "door_id": STR,
    "operation_id": STR,
    "received_at": TIME,
    "source": {"type": "string", "enum": ["http", "mqtt", "nats"]},
    "profile_s": NUM,
    "label": nullable({**STR, "description": "the label the sender gave (known condition), if any"}),
    "verdict": VERDICT,
    "class": STR,
    "reason": nullable(STR),
    "spe": nullable(NUM),
    "t2": nullable(NUM),
    "phi": nullable(NUM),
    "limits": ref("StoredLimits"),
    "params": nullable(ref("SixParams")),
    "top_contributor": nullable(STR),
    "started_at": nullable({**TIME, "description": "when the operation started (null: not sent)"}),
    "late": {**BOOL, "description": "judged as a late arrival: started before the door's latest operation; the door's state was not changed"},
    "alarm_id": nullable({**INT, "description": "the alarm a fault verdict opened or was counted on"}),
    "door": nullable(ref("DoorReport")),
}

door_report = obj({
    "door_state": {"type": "string", "enum": ["commissioning", "monitoring"]},
    "operations_in_reference": INT,
    "health_index": nullable({**NUM, "description": "estimated fault magnitude along the highest class (1 = the mean training fault)"}),
    "health_class": nullable(STR),
    "trend": nullable({**NUM, "description": "slope of the health index per operation"}),
    "ops_to_limit": nullable(NUM),
    "days_to_limit": nullable(NUM),
    "days_lo": nullable(NUM),
    "days_hi": nullable({**NUM, "description": "null: unbounded"}),
    "confidence": NUM,
    "trend_alarm": BOOL,
}, description="What the door's state said with a diagnosis (per-door state only)")

PARAMS6 = obj({k: NUM for k in ["J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o"]})
CHANGE = obj({"by": nullable(STR), "at": TIME})
EVENT_KIND = {"type": "string", "enum": ["maintenance", "replacement", "inspection"]}
ALARM_STATE = {"type": "string", "enum": ["open", "acknowledged", "closed"]}

schemas = {
    "Operation": {
        "type": "object", "additionalProperties": False,
        "description": "One door operation (the JSON form of the interchange format). Unknown fields are refused.",
        "required": ["operation_id", "door_id", "profile_s", "strokes"],
        "properties": {
            "operation_id": {**STR, "description": "unique per door; 1–64 bytes of ASCII letters, digits and `-_.:`, not `.` or `..`"},
            "door_id": {**STR, "description": "e.g. `T01-D3` (train `T01`); 1–64 bytes of ASCII letters, digits and `-_.:`, not `.` or `..`"},
            "profile_s": {**NUM, "description": "EDCU open/close time setting, s (> 0)"},
            "label": nullable({**STR, "description": "the known condition, if any; the alphabet and length of the ids"}),
            "started_at": nullable({**STR, "format": "date-time",
                                    "description": "when the operation started, RFC 3339 with `Z` or an offset; orders a door's operations for its per-door state"}),
            "ambient_c": nullable({**NUM, "description": "ambient temperature, °C (temperature compensation)"}),
            "strokes": ref("Strokes"),
        },
    },
    "Strokes": obj({"open": ref("Stroke"), "close": ref("Stroke")}),
    "Stroke": stroke,
    "StrokeParams": obj({"J": NUM, "alpha": NUM, "beta": NUM}),
    "OperationParams": obj({"close": ref("StrokeParams"), "open": ref("StrokeParams")}),
    "SixParams": obj({k: NUM for k in ["J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o"]},
                     description="The six estimated parameters by their Table 2 names"),
    "Limits": obj({"spe": NUM, "t2": NUM, "phi": NUM}),
    "StoredLimits": obj({"spe": nullable(NUM), "t2": nullable(NUM), "phi": nullable(NUM)},
                        description="The limits in force (null where not finite)"),
    "Diagnosis": obj(diagnosis_props),
    "Ingested": obj({**diagnosis_props,
                     "seq": INT,
                     "received_at": TIME,
                     "duplicate": {**BOOL, "description": "true: this operation was already stored (idempotent retry); nothing new was written"},
                     "door": ref("DoorReport"),
                     "alarm_id": {**INT, "description": "the alarm a fault verdict opened or was counted on"},
                     "late": {**BOOL, "description": "started before the door's latest operation: judged against the door's current state, which it left unchanged"}},
                    required=sorted(set(diagnosis_props) | {"seq", "received_at", "duplicate"}),
                    description="The diagnosis of an accepted operation and where it is stored; `door`, `alarm_id` and `late` only when they apply"),
    "DoorReport": door_report,
    "DoorState": obj({
        "phase": {"type": "string", "enum": ["commissioning", "monitoring"]},
        "operations": INT,
        "operations_in_reference": INT,
        "commissionings": INT,
        "reference": nullable({**PARAMS6, "description": "the door's healthy reference at reference_profile_s (and the calibration's t0_c)"}),
        "reference_profile_s": nullable(NUM),
        "temperature": nullable(obj({"t0_c": NUM, "coef": PARAMS6, "se": PARAMS6})),
        "trend": nullable(obj({
            "health_index": nullable(NUM), "health_class": nullable(STR), "slope": nullable(NUM),
            "ops_to_limit": nullable(NUM), "days_to_limit": nullable(NUM), "days_lo": nullable(NUM),
            "days_hi": nullable(NUM), "confidence": NUM, "trend_alarm": BOOL})),
    }, description="A door's per-door state"),
    "DoorDetail": obj({"door_id": STR, "train": STR, "latest": ref("LatestOperation"), "counts": ref("Counts"),
                       "state": nullable(ref("DoorState"))}),
    "Event": obj({"kind": EVENT_KIND, "at": {**STR, "description": "RFC 3339 or Unix seconds"},
                  "note": nullable(STR), "by": nullable(STR)},
                 required=["kind", "at"], description="A maintenance event to record (note and by at most 1024 bytes)"),
    "EventRecord": obj({"event_id": INT, "door_id": STR, "kind": EVENT_KIND, "at": TIME, "note": nullable(STR),
                        "by": nullable(STR), "received_at": TIME,
                        "recommissioned": {**BOOL, "description": "the event started a new commissioning of the door"}}),
    "AlarmChange": obj({"finding": nullable({**STR, "description": "closing only: a fault class, `false_alarm` or `no_fault_found`"}),
                        "note": nullable(STR), "by": nullable(STR)}, required=[]),
    "AlarmRecord": obj({
        "alarm_id": INT, "door_id": STR, "state": ALARM_STATE, "opened_at": TIME, "opened_seq": INT,
        "class": STR, "severity": obj({"spe": nullable(NUM), "t2": nullable(NUM), "phi": nullable(NUM)}),
        "health_index": nullable(NUM), "trend": nullable(NUM), "trend_alarm": BOOL, "faults": INT,
        "last_seq": INT, "last_fault_at": TIME, "acknowledged": nullable(CHANGE), "closed": nullable(CHANGE),
        "finding": nullable(STR), "note": nullable(STR)},
        description="One alarm: opened by a door's fault verdict, counting its further faults until a maintainer closes it"),
    "OperationSummary": obj(summary_props),
    "OperationDetail": obj({**summary_props,
                            "diagnosis": ref("Diagnosis"),
                            "samples": nullable(ref("Strokes"))}),
    "Counts": obj({k: INT for k in ["operations", "healthy", "fault", "undetermined"]}),
    "LatestOperation": obj({"seq": INT, "operation_id": STR, "received_at": TIME, "verdict": VERDICT, "class": STR}),
    "DoorSummary": obj({"door_id": STR, "train": STR, "latest": ref("LatestOperation"), "counts": ref("Counts")}),
    "RejectedRecord": obj({
        "rejected_id": INT,
        "received_at": TIME,
        "origin": {"type": "string", "enum": ["mqtt", "http", "nats"]},
        "topic": nullable({**STR, "description": "the MQTT topic, escaped"}),
        "topic_door": nullable({**STR, "description": "the door id the topic names (the filter's + level), escaped"}),
        "door_id": nullable({**STR, "description": "the payload's door_id as given, escaped; null when it could not be read"}),
        "code": {**STR, "description": "bad_json, invalid, empty, too_large, door_mismatch, conflict or internal"},
        "message": STR,
        "payload_bytes": {**INT, "minimum": 0},
        "payload_head": {**STR, "description": "the payload's first bytes (at most 1024) as text, invalid UTF-8 replaced"},
    }),
    "Token": obj({
        "token_id": {**STR, "description": "the public part of the token (`dw_<token_id>_…`)"},
        "name": STR,
        "scopes": {"type": "array", "items": {"type": "string", "enum": ["ingest", "read", "maintain", "admin"]}},
        "doors": nullable({**STR, "description": "door-id patterns an ingest token may write (`T01-*`, comma-separated); null: every door"}),
        "created_at": TIME,
        "revoked_at": nullable(TIME),
    }, description="An API token, without its secret (the history keeps only its SHA-256)"),
    "Health": obj({
        "status": {"type": "string", "enum": ["ok"]},
        "version": STR,
        "model": STR,
        "db": STR,
        "schema_version": INT,
        "keep_samples": BOOL,
        "max_body_bytes": INT,
        "started_at": TIME,
        "uptime_s": NUM,
        "last_seq": {**INT, "description": "seq of the newest stored operation; changes when anything new is stored"},
        "totals": obj({"operations": INT, "doors": INT, "with_samples": INT}),
        "counters": obj({k: INT for k in ["stored", "duplicates", "rejected_http", "rejected_mqtt", "mqtt_acked", "rejected_nats", "nats_acked", "store_errors", "commits"]}),
        "transport": {**obj({k: INT for k in ["busy", "timeouts", "body_timeouts", "connections_refused", "idle_closed", "tls_failed"]}),
                      "description": "counters of the transport's limits since start"},
        "mqtt": nullable(obj({"url": STR, "subscription": STR, "connected": BOOL})),
        "nats": nullable({**obj({"url": STR, "stream": STR, "partitions": INT, "instance": STR, "connected": BOOL,
                                 "owned": {"type": "array", "items": INT}}),
                          "description": "NATS JetStream ingestion: the partitions this instance owns now (leases)"}),
    }, required=["status"], description="Without a token that may read: only `status`"),
    "Error": obj({
        "status": INT,
        "code": {"type": "string", "enum": ["empty", "too_large", "bad_json", "invalid", "bad_body", "conflict",
                                             "not_found", "bad_query", "method_not_allowed", "unavailable",
                                             "store_error", "internal", "illegal_transition",
                                             "unsupported_media_type", "unauthorized", "forbidden", "bad_host", "door_mismatch",
                                             "busy", "timeout", "body_timeout"]},
        "message": {**STR, "description": "what is wrong, naming the JSON path / parameter"},
    }),
}

def resp(desc, schema):
    return {"description": desc, "content": {"application/json": {"schema": schema}}}

ERR = ref("Error")
def errors(*codes):
    text = {400: "bad request (bad JSON or CBOR, bad query parameter)", 404: "not found", 409: "conflict",
            401: "no token, or a token that is unknown, revoked or malformed (header WWW-Authenticate)",
            403: "the token lacks the route's scope, may not write this door, or a session write lacks X-CSRF-Token",
            408: "the body did not arrive within the body timeout (`body_timeout`)",
            413: "body too large", 415: "`Content-Type` is not `application/json` (nor `application/cbor` where accepted)",
            422: "well-formed but breaks a rule of the format or of the service (ids, label, sample count, sample period)",
            503: "temporarily unavailable, retry after the `Retry-After` header: `busy` (too many requests in flight, "
                 "writer queue full), `timeout` (no answer within the request timeout), or the database failed"}
    return {str(c): resp(text[c], ERR) for c in codes}

def q(name, desc, schema):
    return {"name": name, "in": "query", "required": False, "description": desc, "schema": schema}

def p(name, desc):
    return {"name": name, "in": "path", "required": True, "description": desc, "schema": STR}

SINCE = q("since", "only operations received at or after this time: RFC 3339 (`2026-05-01T12:00:00Z`) or Unix seconds", STR)
LIMIT = lambda d: q("limit", f"at most this many rows (1–100000, default {d})", {**INT, "minimum": 1, "maximum": 100000})

paths = {
    "/health": {"get": {"operationId": "health", "summary": "Service status, totals and counters",
                        "responses": {"200": resp("the service is up", ref("Health")), **errors(503)}}},
    "/operations": {"post": {
        "operationId": "postOperation", "summary": "Submit one operation; answers its diagnosis after it is committed",
        "requestBody": {"required": True,
                        "description": "the operation as JSON, or as CBOR (RFC 8949) with the same fields: each sample column a "
                                       "plain array of numbers or an RFC 8746 typed array (a byte string under tag 85: float32 "
                                       "little-endian, 86: float64 little-endian, 81/82: the big-endian forms); other tags are refused",
                        "content": {"application/json": {"schema": ref("Operation")},
                                    "application/cbor": {"schema": ref("Operation")}}},
        "responses": {"201": resp("stored (header Location: its detail URL)", ref("Ingested")),
                      "200": resp("already stored with the same content: the stored diagnosis, nothing written", ref("Ingested")),
                      **errors(400, 408, 409, 413, 415, 422, 503)}}},
    "/operations/{door_id}/{operation_id}": {"get": {
        "operationId": "getOperation", "summary": "One stored operation in full (samples if kept)",
        "parameters": [p("door_id", "the door"), p("operation_id", "the operation"),
                       q("samples", "include the raw samples (default true; null when not kept)", BOOL)],
        "responses": {"200": resp("the operation", ref("OperationDetail")), **errors(400, 404, 503)}}},
    "/doors": {"get": {"operationId": "listDoors", "summary": "The doors with their latest verdict and counts, by door id, a page at a time",
                       "parameters": [q("after", "only doors whose id sorts after this one (paging cursor: pass the last door_id seen)", STR),
                                      LIMIT(1000)],
                       "responses": {"200": resp("doors by id", {"type": "array", "items": ref("DoorSummary")}), **errors(400, 503)}}},
    "/doors/{door_id}": {"get": {"operationId": "getDoor", "summary": "One door's latest verdict, counts and per-door state",
                                 "parameters": [p("door_id", "the door")],
                                 "responses": {"200": resp("the door", ref("DoorDetail")), **errors(400, 404, 503)}}},
    "/doors/{door_id}/events": {
        "get": {"operationId": "listDoorEvents", "summary": "A door's maintenance events, in time order",
                "parameters": [p("door_id", "the door")],
                "responses": {"200": resp("events", {"type": "array", "items": ref("EventRecord")}), **errors(400, 503)}},
        "post": {"operationId": "postDoorEvent",
                 "summary": "Record maintenance, a replacement or an inspection; maintenance and replacement re-commission the door",
                 "parameters": [p("door_id", "the door")],
                 "requestBody": {"required": True, "content": {"application/json": {"schema": ref("Event")}}},
                 "responses": {"201": resp("stored", ref("EventRecord")), **errors(400, 408, 413, 415, 422, 503)}}},
    "/doors/{door_id}/operations": {"get": {
        "operationId": "listDoorOperations", "summary": "A door's diagnoses, oldest first",
        "parameters": [p("door_id", "the door"), SINCE,
                       q("after_seq", "only rows with seq greater than this (paging cursor: pass the last seq seen)", {**INT, "minimum": 0}),
                       LIMIT(1000),
                       q("latest", "true: the most recent `limit` rows (still oldest first) instead of the first `limit`", BOOL)],
        "responses": {"200": resp("diagnoses, oldest first", {"type": "array", "items": ref("OperationSummary")}),
                      **errors(400, 404, 503)}}},
    "/alarms": {"get": {
        "operationId": "listAlarms", "summary": "Alarm records, newest first",
        "parameters": [q("state", "only alarms in this state", ALARM_STATE),
                       q("since", "only alarms whose latest fault started at or after this time: RFC 3339 or Unix seconds", STR),
                       q("door", "only this door", STR), LIMIT(100)],
        "responses": {"200": resp("alarms, newest first", {"type": "array", "items": ref("AlarmRecord")}), **errors(400, 503)}}},
    "/alarms/{alarm_id}/acknowledge": {"post": {
        "operationId": "acknowledgeAlarm", "summary": "Acknowledge an open alarm",
        "parameters": [p("alarm_id", "the alarm")],
        "requestBody": {"required": False, "content": {"application/json": {"schema": ref("AlarmChange")}}},
        "responses": {"200": resp("the alarm after the change", ref("AlarmRecord")), **errors(400, 404, 408, 409, 413, 415, 422, 503)}}},
    "/alarms/{alarm_id}/close": {"post": {
        "operationId": "closeAlarm", "summary": "Close an open or acknowledged alarm with the finding",
        "parameters": [p("alarm_id", "the alarm")],
        "requestBody": {"required": True, "content": {"application/json": {"schema": ref("AlarmChange")}}},
        "responses": {"200": resp("the alarm after the change", ref("AlarmRecord")), **errors(400, 404, 408, 409, 413, 415, 422, 503)}}},
    "/export/labelled": {"get": {
        "operationId": "exportLabelled",
        "summary": "Closed alarms' operations labelled with their finding, and healthy operations of the same doors, as JSON Lines for `doorwatch train`",
        "parameters": [q("since", "only alarms closed at or after this time: RFC 3339 or Unix seconds", STR),
                       q("healthy", "healthy operations per alarm (its door's latest before it opened; 0–10000, default 20)", {**INT, "minimum": 0, "maximum": 10000}),
                       q("limit", "at most this many operations (1–100000, default 10000)", {**INT, "minimum": 1, "maximum": 100000})],
        "responses": {"200": {"description": "one Operation per line (ids DOOR__OPERATION). Headers X-Doorwatch-Alarms, "
                                              "X-Doorwatch-Without-Samples (left out: stored without samples; run serve --keep-samples), X-Doorwatch-Truncated",
                              "content": {"application/x-ndjson": {"schema": ref("Operation")}}},
                      **errors(400, 503)}}},
    "/tokens": {"get": {"operationId": "listTokens", "summary": "Every API token (never the secrets)",
                        "responses": {"200": resp("tokens, oldest first", {"type": "array", "items": ref("Token")}), **errors(400, 503)}}},
    "/rejected": {"get": {
        "operationId": "listRejected",
        "summary": "Dead letters: MQTT messages refused for a reason other than the store, newest first",
        "description": "A message refused for bad JSON, invalid content, a door_id that differs from its topic's door, an id conflict or a diagnosis failure is kept here (the newest 10000) and acknowledged. Texts are escaped (control characters as \\n, \\u{1b}) and bounded; payload_head is the payload's first 1 KiB at most.",
        "parameters": [q("limit", "at most this many rows (1–1000, default 100)", {**INT, "minimum": 1, "maximum": 1000}),
                       q("after", "paging: only the rows listed after this rejected_id (older ones, rejected_id < after)", {**INT, "minimum": 1})],
        "responses": {"200": resp("dead letters, newest first", {"type": "array", "items": ref("RejectedRecord")}), **errors(400, 503)}}},
    "/openapi.json": {"get": {"operationId": "openapi", "summary": "This description",
                              "responses": {"200": {"description": "OpenAPI 3 document",
                                                    "content": {"application/json": {"schema": {"type": "object"}}}}}}},
}

# What each route needs (the router's API_ROUTES; the tests check both agree).
SCOPES = {
    ("get", "/health"): "public", ("get", "/openapi.json"): "public",
    ("post", "/operations"): "ingest", ("post", "/doors/{door_id}/events"): "ingest",
    ("post", "/alarms/{alarm_id}/acknowledge"): "maintain", ("post", "/alarms/{alarm_id}/close"): "maintain",
    ("get", "/tokens"): "admin",
}
for path, ops in paths.items():
    for method, op in ops.items():
        scope = SCOPES.get((method, path), "read")
        op["x-scope"] = scope
        if scope == "public":
            op["security"] = []
        else:
            op["security"] = [{"bearer": []}]
            op["responses"].update(errors(401, 403))
            op["description"] = (op.get("description", "") + f" Needs a token with the `{scope}` scope.").strip()

doc = {
    "openapi": "3.0.3",
    "info": {"title": "doorwatch door-health service", "version": "1",
             "description": "Every operation (an opening and a closing stroke of one door) is checked, diagnosed, "
                            "stored in SQLite and answered only after its commit. Errors are JSON "
                            "`{status, code, message}`; unknown query parameters are refused. See docs/service.md."},
    "servers": [{"url": "/api/v1"}],
    "paths": paths,
    "security": [{"bearer": []}],
    "components": {"schemas": schemas,
                   "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer",
                                                  "description": "an API token `dw_…` from `doorwatch token create`; "
                                                                 "each operation's `x-scope` names the scope it needs"}}},
}

out = pathlib.Path(__file__).resolve().parent.parent / "src" / "openapi.json"
out.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
print(f"wrote {out}")
