"""The OpenAPI 3.1 description served at ``/openapi.json``."""

from __future__ import annotations

from typing import Any

from rig import __version__

_ERR = {"description": "error", "content": {"application/json": {"schema": {
    "$ref": "#/components/schemas/Error"}}}}
_AUTH_ERRS = {"401": {**_ERR, "description": "no token"},
              "403": {**_ERR, "description": "wrong token"}}
#: any request: slow to arrive, or a Host header that is not a name of the daemon
_EVERY_ERRS = {
    "408": {**_ERR, "description": "the request line, headers and body did not all arrive "
                                   "within the daemon's --request-timeout"},
    "421": {**_ERR, "description": "Misdirected Request: the Host header names another "
                                   "site (DNS rebinding); use http://127.0.0.1:PORT/"}}
#: a request with a body: refused from its headers, before any of it is read
_BODY_ERRS = {
    "411": {**_ERR, "description": "a chunked body: send a Content-Length"},
    "413": {**_ERR, "description": "a body larger than 1 MiB (a protocol is sent as its "
                                   "path)"}}


def _ok(desc: str, schema: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"description": desc, "content": {"application/json": {
        "schema": schema or {"$ref": "#/components/schemas/Message"}}}}


def _control(summary: str, body: dict[str, Any] | None = None,
             extra: dict[str, Any] | None = None) -> dict[str, Any]:
    op: dict[str, Any] = {"summary": summary, "security": [{"bearer": []}],
                          "responses": {"200": _ok("done"), "400": _ERR, "409": {
                              **_ERR, "description": "not allowed in the current state"},
                              **_AUTH_ERRS, **_BODY_ERRS, **(extra or {})}}
    if body is not None:
        op["requestBody"] = {"required": False, "content": {"application/json": {
            "schema": body}}}
    return {"post": op}


def _job_path(summary: str) -> dict[str, Any]:
    op = _control(summary)
    op["post"]["parameters"] = [{"name": "job", "in": "path", "required": True,
                                 "schema": {"type": "integer"}}]
    op["post"]["responses"]["200"] = _ok("the job", {"$ref": "#/components/schemas/Job"})
    op["post"]["responses"]["404"] = {**_ERR, "description": "unknown job"}
    return op


def spec() -> dict[str, Any]:
    out = _spec()
    for ops in out["paths"].values():
        for op in ops.values():
            op["responses"].update(_EVERY_ERRS)
    return out


def _spec() -> dict[str, Any]:
    job_param = [{"name": "job", "in": "path", "required": True, "schema": {"type": "integer"}}]
    return {
        "openapi": "3.1.0",
        "info": {"title": "sonorig daemon", "version": __version__,
                 "description": "Queue, control and live state of the rig. Control needs "
                                "'Authorization: Bearer <token>' (the token file in the "
                                "daemon's state dir); reads are open on loopback. Every request "
                                "needs a Host header naming the daemon (127.0.0.1, "
                                "localhost, [::1] or its --host): 421 otherwise."},
        "components": {
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}},
            "schemas": {
                "Error": {"type": "object", "required": ["error"], "properties": {
                    "error": {"type": "string"},
                    "problems": {"type": "array", "items": {"type": "string"},
                                 "description": "file:line key: message, as rig validate"}}},
                "Message": {"type": "object", "properties": {"message": {"type": "string"}}},
                "Job": {"type": "object", "properties": {
                    "id": {"type": "integer"}, "protocol": {"type": "string"},
                    "name": {"type": "string"}, "sha256": {"type": "string"},
                    "status": {"type": "string", "enum": [
                        "queued", "running", "waiting", "interrupted", "done", "faulted",
                        "aborted", "cancelled"]},
                    "resume": {"type": "boolean"}, "run_file": {"type": ["string", "null"]},
                    "reason": {"type": "string"}, "submitted": {"type": "number"},
                    "started": {"type": ["number", "null"]},
                    "ended": {"type": ["number", "null"]},
                    "exit_code": {"type": ["integer", "null"]},
                    "counts": {"type": "object"}, "options": {"type": "object"},
                    "units_total": {"type": "integer"}, "estimated_s": {"type": "number"}}},
                "Submit": {"type": "object", "required": ["protocol"],
                           "additionalProperties": False, "properties": {
                               "protocol": {"type": "string",
                                            "description": "absolute path on the daemon's host"},
                               "seed": {"type": "integer"}}},
            },
        },
        "paths": {
            "/api/status": {"get": {"summary": "state, current job and unit, progress, ETA, "
                                               "last values, suspension, operator prompt",
                                    "responses": {"200": _ok("status", {"type": "object"})}}},
            "/api/jobs": {
                "get": {"summary": "the queue (active) and the history",
                        "parameters": [{"name": "limit", "in": "query",
                                        "schema": {"type": "integer"}}],
                        "responses": {"200": _ok("jobs", {"type": "object"}), "400": _ERR}},
                "post": {"summary": "submit a protocol; validated before it is queued",
                         "security": [{"bearer": []}],
                         "requestBody": {"required": True, "content": {"application/json": {
                             "schema": {"$ref": "#/components/schemas/Submit"}}}},
                         "responses": {"201": _ok("queued", {"$ref": "#/components/schemas/Job"}),
                                       "400": _ERR, **_AUTH_ERRS, **_BODY_ERRS,
                                       "422": {**_ERR, "description": "invalid protocol, "
                                               "or its validation ran past the daemon's "
                                               "--validate-timeout or --validate-memory"},
                                       "503": {**_ERR, "description": "every protocol "
                                               "validator is busy: try again (Retry-After)"
                                               }}}},
            "/api/jobs/{job}": {"get": {"summary": "one job", "parameters": job_param,
                                        "responses": {"200": _ok("the job", {
                                            "$ref": "#/components/schemas/Job"}),
                                            "404": _ERR}}},
            "/api/jobs/{job}/cancel": _job_path("cancel a queued or waiting job"),
            "/api/jobs/{job}/resume": _job_path("queue an interrupted, aborted or faulted "
                                                "job's run to continue"),
            "/api/pause": _control("hold the queue; the running job pauses at its next unit "
                                   "boundary"),
            "/api/resume": _control("release the hold; the paused job and waiting runs go on"),
            "/api/abort": _control("abort the running job (safe state) and hold the queue; "
                                   "409 when no job runs or its run has already ended",
                                   {"type": "object", "properties": {
                                       "reason": {"type": "string"}}}),
            "/api/confirm": _control("answer the waiting operator step",
                                     {"type": "object", "properties": {
                                         "prompt": {"type": "integer"}}}),
            "/api/clear": _control("clear the fault that stopped the queue"),
            "/api/logs": {"get": {"summary": "the daemon's log",
                                  "parameters": [
                                      {"name": "after", "in": "query",
                                       "schema": {"type": "integer"}},
                                      {"name": "limit", "in": "query",
                                       "schema": {"type": "integer"}}],
                                  "responses": {"200": _ok("entries", {"type": "object"}),
                                                "400": _ERR}}},
            "/api/stream": {"get": {"summary": "server-sent events: status, sample, point, "
                                               "event (read-only, decimated)",
                                    "responses": {"200": {"description": "text/event-stream",
                                                          "content": {"text/event-stream": {
                                                              "schema": {"type": "string"}}}}}}},
        },
    }
