"""The daemon's subcommands of ``rig``: ``daemon``, ``submit``, ``status``, ``queue``,
``pause``, ``continue`` (`resume_daemon`: the paused job and held queue go on),
``abort``, ``cancel``, ``confirm``, ``clear``, ``logs [-f]``.

Exit codes: 0 done, 1 refused by the daemon (the message says why), 2 bad input (an
invalid protocol: its file:line problems), 3 no daemon runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from rig.cli.helptext import verb
from rig.daemon.client import ApiRefused, Client, NoDaemon, NoToken
from rig.errors import EXIT_ENVIRONMENT, EXIT_FAULTED, EXIT_INTERRUPTED, EXIT_INVALID, EXIT_OK

EXIT_REFUSED, EXIT_NO_DAEMON = EXIT_FAULTED, EXIT_ENVIRONMENT
#: The exit codes of a client verb: done, refused by the daemon, no daemon.
CLIENT_EXITS = (EXIT_OK, EXIT_REFUSED, EXIT_NO_DAEMON)
COMMANDS = ("daemon", "submit", "status", "queue", "pause", "abort", "cancel", "confirm",
            "clear", "logs")


def add_parsers(sub: Any) -> None:
    from rig.daemon.service import add_arguments

    d = verb(sub, "daemon", "run the acquisition daemon in the foreground",
             details="One process owns the rig: a persistent queue of protocols, a local API\n"
                     "(127.0.0.1:8473 by default) and a dashboard; stop it with Ctrl-C or\n"
                     "SIGTERM (the rig is left safe, the run resumable).",
             examples=["rig daemon --sim", "rig daemon --rig my-lab.yaml --on-failure continue"],
             exits=(EXIT_OK, EXIT_INVALID, EXIT_ENVIRONMENT, EXIT_INTERRUPTED))
    add_arguments(d)

    def client(name: str, purpose: str, examples: list[str],
               exits: tuple[int, ...] = CLIENT_EXITS) -> argparse.ArgumentParser:
        p = verb(sub, name, purpose, examples=examples, exits=exits,
                 details="Talks to the daemon of the state dir (--state-dir, else "
                         "$SONORIG_STATE_DIR,\nelse ~/.local/state/sonorig).")
        p.add_argument("--state-dir", type=Path, default=None,
                       help="the daemon's state dir (default $SONORIG_STATE_DIR or "
                            "~/.local/state/sonorig)")
        return p

    p = client("submit", "queue a protocol on the daemon (validated first)",
               ["rig submit protocols/paper-wire.yaml", "rig submit my-sweep.yaml --seed 7"],
               (EXIT_OK, EXIT_FAULTED, EXIT_INVALID, EXIT_ENVIRONMENT))
    p.add_argument("protocol", type=Path, help="protocol YAML")
    p.add_argument("--seed", type=int, default=None, help="order seed")
    p = client("status", "what the daemon is doing: state, job, unit, progress, ETA",
               ["rig status", "rig status --json | jq .state"])
    p.add_argument("--json", action="store_true", help="the API's answer as JSON")
    p = client("queue", "queued, running and waiting jobs, then the history",
               ["rig queue", "rig queue -n 50"])
    p.add_argument("--json", action="store_true", help="the API's answer as JSON")
    p.add_argument("-n", type=int, default=10, help="history entries")
    client("pause", "pause the running job at its next unit boundary; hold the queue",
           ["rig pause", "rig continue   # afterwards"])
    client("continue", "let the daemon's paused job and held queue go on",
           ["rig continue"])
    p = client("abort", "abort the running job in the safe state; hold the queue",
               ["rig abort --reason 'lid knocked'"])
    p.add_argument("--reason", default="aborted by the operator (rig abort)",
                   help="recorded in the run file and the log")
    p = client("cancel", "remove a queued or waiting job", ["rig cancel 3"])
    p.add_argument("job", type=int, help="the job's id (see rig queue)")
    p = client("confirm", "answer the operator step the run waits for",
               ["rig confirm", "rig confirm --prompt 12"])
    p.add_argument("--prompt", type=int, default=None, help="the prompt's id (see status)")
    client("clear", "clear the fault that stopped the queue", ["rig clear"])
    p = client("logs", "the daemon's log", ["rig logs -f", "rig logs -n 200"])
    p.add_argument("-f", "--follow", action="store_true", help="keep printing new entries")
    p.add_argument("-n", type=int, default=50, help="last entries to show first")


def run(args: argparse.Namespace) -> int:
    """Run the subcommand in ``args.command`` (one of `COMMANDS`)."""
    if args.command == "daemon":
        from rig.daemon.service import serve

        return serve(args)
    try:
        c = Client.find(getattr(args, "state_dir", None))
        return int(_HANDLERS[args.command](c, args))
    except NoDaemon as exc:
        print(f"rig {args.command}: {exc}", file=sys.stderr)
        return EXIT_NO_DAEMON
    except NoToken as exc:
        print(f"rig {args.command}: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except ApiRefused as exc:
        print(f"rig {args.command}: {exc}", file=sys.stderr)
        for p in exc.data.get("problems", []):
            print(f"  {p}", file=sys.stderr)
        return EXIT_INVALID if exc.status in (400, 422) else EXIT_REFUSED


def resume_daemon(args: argparse.Namespace) -> int:
    """``rig continue``: the daemon's paused job and waiting runs go on."""
    ns = argparse.Namespace(command="continue", state_dir=getattr(args, "state_dir", None))
    return run(ns)


def _submit(c: Client, args: argparse.Namespace) -> int:
    body: dict[str, Any] = {"protocol": str(Path(args.protocol).expanduser().resolve())}
    if args.seed is not None:
        body["seed"] = args.seed
    job = c.post("/api/jobs", body)
    print(f"job {job['id']} queued: {job['name']} ({job['units_total']} units, about "
          f"{_duration(job['estimated_s'])} of rig time)")
    return 0


def _status(c: Client, args: argparse.Namespace) -> int:
    from scipy.constants import g as STANDARD_GRAVITY  # rig.config's g; it loads drivers

    s = c.get("/api/status")
    if args.json:
        print(json.dumps(s, indent=1))
        return 0
    d = s.get("daemon", {})
    where = d.get('url') or c.where
    print(f"daemon {where}  {d.get('rig', '')}  up {_duration(d.get('uptime_s', 0))}")
    print(f"state {s.get('activity_label', s['state'])}  queue {s['queue_state']}  "
          f"({s['queued']} queued, "
          f"{s['waiting']} waiting)  on failure: {s['on_failure']}")
    if s.get("fault_job"):
        print(f"FAULT: job {s['fault_job']} failed and stopped the queue (rig clear)")
    job, p = s.get("job"), s.get("progress")
    if job:
        shown = s.get("activity", job["status"]) if job["status"] == "running" else \
            job["status"]
        print(f"job {job['id']} {job['name']} ({shown}): {job['protocol']}")
        if job.get("run_file"):
            print(f"  run file {job['run_file']}")
    if p:
        eta = "?" if p.get("eta_wall_s") is None else _duration(p["eta_wall_s"])
        if s.get("eta_frozen"):
            eta += f" (frozen: {s.get('activity', 'not running').replace('_', ' ')})"
        print(f"  unit {p['units_done']}/{p['units_total']} {p.get('unit_id') or ''} "
              f"{p.get('unit_label') or ''}")
        print(f"  rig time {_duration(p['rig_time_s'])}, {_duration(p['remaining_rig_s'])} "
              f"to go, ETA {eta}")
        last = [f"force {p['last_force_n']:.4g} N" if p.get("last_force_n") is not None else "",
                f"lid {p['last_lid_m'] * 1e3:.4f} mm" if p.get("last_lid_m") is not None else "",
                f"accel rms {p['last_accel_rms_m_s2'] / STANDARD_GRAVITY:.3g} g"
                if p.get("last_accel_rms_m_s2") is not None else ""]
        if any(last):
            print("  last " + ", ".join(x for x in last if x))
        if p.get("suspended"):
            print(f"  SUSPENDED on {p['suspended']} (resumes by itself when it clears)")
        for line in p.get("unsafe") or []:
            print(f"  NOT SAFE: {line}: check it before touching the cell")
    for f in s.get("recent_faults") or []:
        when = time.strftime("%H:%M:%S", time.localtime(f["wall"]))
        print(f"  {when} {f['kind']}: {f['message']}")
    if s.get("prompt"):
        pr = s["prompt"]
        print(f"OPERATOR (prompt {pr['id']}): {pr['message']}  -> rig confirm")
        if pr.get("safety"):
            print(f"  the rig confirmed: {pr['safety']}")
    return 0


def _queue(c: Client, args: argparse.Namespace) -> int:
    q = c.get(f"/api/jobs?limit={args.n}")
    if args.json:
        print(json.dumps(q, indent=1))
        return 0
    if not q["active"]:
        print("queue empty")
    for j in q["active"]:
        print(_job_line(j))
    if q["history"]:
        print("history:")
        for j in q["history"]:
            print(_job_line(j))
    return 0


def _job_line(j: dict[str, Any]) -> str:
    when = time.strftime("%m-%d %H:%M", time.localtime(j["submitted"]))
    reason = f"  {j['reason']}" if j.get("reason") else ""
    status = j.get("activity") or j["status"]  # the running job as it is (paused ...)
    return f"  {j['id']:>4} {status:<11} {when} {j['name']:<20} {j['protocol']}{reason}"


def _message(path: str, body: dict[str, Any] | None = None) -> Any:
    def handler(c: Client, args: argparse.Namespace) -> int:
        print(c.post(path, body if body is not None else _body(args))["message"])
        return 0
    return handler


def _body(args: argparse.Namespace) -> dict[str, Any]:
    if args.command == "abort":
        return {"reason": args.reason}
    if args.command == "confirm" and args.prompt is not None:
        return {"prompt": args.prompt}
    return {}


def _cancel(c: Client, args: argparse.Namespace) -> int:
    j = c.post(f"/api/jobs/{args.job}/cancel")
    print(f"job {j['id']} {j['status']}")
    return 0


def _logs(c: Client, args: argparse.Namespace) -> int:
    entries = c.get(f"/api/logs?limit={args.n}")["entries"]
    last = 0
    for e in entries:
        _print_log(e)
        last = e["id"]
    if not args.follow:
        return 0
    try:
        while True:
            time.sleep(0.5)
            try:
                new = c.get(f"/api/logs?after={last}&limit=1000")["entries"]
            except NoDaemon:
                print("rig logs: the daemon stopped", file=sys.stderr)
                return EXIT_NO_DAEMON
            for e in new:
                _print_log(e)
                last = e["id"]
    except KeyboardInterrupt:
        return 0


def _print_log(e: dict[str, Any]) -> None:
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(e["wall"]))
    job = f" job {e['job']}" if e.get("job") is not None else ""
    print(f"{when}{job} {e['kind']}: {e['message']}", flush=True)


def _duration(s: float) -> str:
    s = float(s or 0.0)
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


_HANDLERS: dict[str, Any] = {
    "submit": _submit, "status": _status, "queue": _queue,
    "pause": _message("/api/pause"), "continue": _message("/api/resume"),
    "abort": _message("/api/abort"), "confirm": _message("/api/confirm"),
    "clear": _message("/api/clear"), "cancel": _cancel, "logs": _logs,
}
