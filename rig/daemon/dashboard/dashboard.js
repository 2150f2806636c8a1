// The live dashboard: read-only, fed by /api/stream (server-sent events). Every buffer
// is bounded, so a page left open for a week keeps a constant size.
"use strict";
const MAX_SAMPLES = 600, MAX_POINTS = 500, MAX_EVENTS = 200;
const samples = { t: [], force: [], lid: [], accel: [] };
const points = [];
let nSamples = 0, dirty = false, currentUnit = null, etaFrozen = null, currentJob = null;

const $ = (id) => document.getElementById(id);
// People read accelerations in g and velocities in µm/s, as the paper and the CLI do.
const G = 9.80665, UM = 1e6;

function push(arr, v, max) { arr.push(v); if (arr.length > max) { arr.splice(0, arr.length - max); } }

function duration(s) {
  if (s === null || s === undefined) { return "-"; }
  if (s < 120) { return s.toFixed(0) + " s"; }
  if (s < 7200) { return (s / 60).toFixed(0) + " min"; }
  return (s / 3600).toFixed(1) + " h";
}

function onStatus(s) {
  // The activity, not the bare engine state: paused, suspended, waiting for the
  // operator, safe state not confirmed are each shown as such.
  $("state").textContent = s.activity_label || s.state;
  $("state").className = "badge " + (s.activity || s.state);
  etaFrozen = s.eta_frozen ? (s.activity || "").replace(/_/g, " ") : null;
  $("queue-state").textContent = "queue " + s.queue_state + " (" + s.queued + " queued" +
    (s.waiting ? ", " + s.waiting + " waiting" : "") + ")";
  $("queue-state").className = "badge " + s.queue_state;
  const j = s.job;
  if (j && j.id !== currentJob) {  // a new job: its traces start empty (rig time from 0)
    currentJob = j.id;
    for (const k of Object.keys(samples)) { samples[k].length = 0; }
    points.length = 0; dirty = true;
  }
  const shown = (j && j.status === "running" ? (s.activity || j.status) : (j ? j.status : ""))
    .replace(/_/g, " ");
  $("job").textContent = j ? ("#" + j.id + " " + j.name + " (" + shown + ") " + (j.run_file || "")) : "none";
  if (!j && s.fault_job) {
    $("job").textContent = "#" + s.fault_job + " faulted and stopped the queue (its reason in the queue below; `rig clear` lets the queue go on)";
  }
  const p = s.progress;
  if (p) { onProgress(p); }
  const pr = s.prompt;
  $("prompt").hidden = !pr;
  if (pr) {
    $("prompt").textContent = "OPERATOR (prompt " + pr.id + "): " + pr.message +
      (pr.safety ? " [the rig confirmed: " + pr.safety + "]" : "") +
      " — confirm with `rig confirm`";
  }
  refreshQueue();
}

function onProgress(p) {
  const total = p.units_total || 0, done = p.units_done || 0;
  $("bar-fill").style.width = (total ? 100 * done / total : 0) + "%";
  $("progress-text").textContent = done + " / " + total + " units";
  if (p.unit_id) { currentUnit = p.unit_id; }
  $("unit").textContent = (currentUnit || "-") + "  " + (p.unit_label || "");
  $("eta").textContent = duration(p.eta_wall_s) + (etaFrozen ? " (frozen: " + etaFrozen + ")" : "");
  if (p.rig_time_s !== undefined) { $("rigtime").textContent = duration(p.rig_time_s); }
  $("suspended").textContent = p.suspended ? "SUSPENDED: " + p.suspended : "";
}

function onSample(d) {
  nSamples += 1;
  push(samples.t, d.t_s, MAX_SAMPLES);
  push(samples.force, d.force_n ?? NaN, MAX_SAMPLES);
  push(samples.lid, d.lid_m === null || d.lid_m === undefined ? NaN : d.lid_m * 1e3, MAX_SAMPLES);
  push(samples.accel, d.accel_rms_m_s2 === null || d.accel_rms_m_s2 === undefined ? NaN : d.accel_rms_m_s2 / G, MAX_SAMPLES);
  onProgress({ units_done: d.units_done, units_total: d.units_total, unit_label: d.unit_label,
               eta_wall_s: d.eta_wall_s, rig_time_s: d.t_s, unit_id: null });
  const last = [];
  if (d.force_n !== null && d.force_n !== undefined) { last.push("force " + d.force_n.toPrecision(4) + " N"); }
  if (d.lid_m !== null && d.lid_m !== undefined) { last.push("lid " + (d.lid_m * 1e3).toFixed(4) + " mm"); }
  if (d.accel_rms_m_s2 !== null && d.accel_rms_m_s2 !== undefined) { last.push("accel rms " + (d.accel_rms_m_s2 / G).toPrecision(3) + " g"); }
  $("last").textContent = last.join(", ");
  dirty = true;
}

function onPoint(d) {
  // steady false: the report's rule found no steady state; drawn hollow and grey
  push(points, { x: d.velocity_m_s * UM, y: d.mu_eff ?? d.force_n, group: d.vibration,
                 steady: d.steady !== false }, MAX_POINTS);
  dirty = true;
}

function onEvent(e) {
  if (e.kind === "unit_start" && e.data) { currentUnit = e.data.unit_id; }
  const li = document.createElement("li");
  li.className = e.kind;
  li.textContent = new Date(e.wall * 1000).toLocaleTimeString() + " " + e.kind + ": " + e.message;
  const ol = $("events");
  ol.insertBefore(li, ol.firstChild);
  while (ol.children.length > MAX_EVENTS) { ol.removeChild(ol.lastChild); }
}

function draw() {
  if (dirty) {
    dirty = false;
    // a long run's time axis in hours, as the report's figures give it
    const span = samples.t.length ? samples.t[samples.t.length - 1] - samples.t[0] : 0;
    const hours = span > 2 * 3600;
    const tt = hours ? samples.t.map((v) => v / 3600) : samples.t;
    const tlabel = hours ? "rig time (h)" : "rig time (s)";
    Plot.line($("c-force"), tt, samples.force, tlabel);
    Plot.line($("c-lid"), tt, samples.lid, tlabel);
    Plot.line($("c-accel"), tt, samples.accel, tlabel);
    Plot.scatter($("c-mu"), points, "V (µm/s)", $("mu-legend"));
    const t = samples.t.length ? samples.t[samples.t.length - 1] : null;
    $("trace-info").textContent = "samples received: " + nSamples + (t === null ? "" : ", last at rig time " + (t > 2 * 3600 ? (t / 3600).toFixed(2) + " h" : t.toFixed(1) + " s"));
    $("trace-info").dataset.samples = String(nSamples);
  }
  requestAnimationFrame(draw);
}

let queueTimer = null;
function refreshQueue() {
  if (queueTimer) { return; }
  queueTimer = setTimeout(async () => {
    queueTimer = null;
    try {
      const q = await (await fetch("/api/jobs?limit=10")).json();
      const body = $("queue").querySelector("tbody");
      body.textContent = "";
      for (const j of [...q.active, ...q.history]) {
        const tr = document.createElement("tr");
        for (const v of ["#" + j.id, (j.activity || j.status).replace(/_/g, " "), j.name, j.reason || ""]) {
          const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
        }
        body.appendChild(tr);
      }
    } catch (err) { /* the stream's status says when the daemon is gone */ }
  }, 300);
}

function connect() {
  const es = new EventSource("/api/stream");
  es.onopen = () => { $("conn").textContent = "stream: live"; };
  es.onerror = () => { $("conn").textContent = "stream: reconnecting"; };
  const handle = (fn) => (m) => { try { fn(JSON.parse(m.data)); } catch (err) { console.error(err); } };
  es.addEventListener("status", handle(onStatus));
  es.addEventListener("sample", handle(onSample));
  es.addEventListener("point", handle(onPoint));
  es.addEventListener("event", handle(onEvent));
}

fetch("/api/status").then((r) => r.json()).then((s) => {
  $("rig").textContent = s.daemon ? s.daemon.rig : "";
  onStatus(s);
}).catch(() => {});
connect();
setInterval(refreshQueue, 5000);
requestAnimationFrame(draw);
