"""The acquisition daemon: one long-running process owns the rig, runs a persistent
queue of protocols through the engine (the same `run_plan` as ``rig run``), answers on a
local HTTP+JSON API and serves a read-only live dashboard.

Modules: ``state`` (SQLite queue + history), ``token`` (bearer token), ``worker`` (the
job thread, crash recovery), ``stream`` (server-sent events, drop-on-full), ``api``
(HTTP), ``service`` (process: lock, signals, start-up), ``client`` (its HTTP client;
the ``rig`` verbs that use it are ``rig.cli.daemon``).
"""

DEFAULT_PORT = 8473
