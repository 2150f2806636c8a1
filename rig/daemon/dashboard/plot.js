// Minimal canvas plots: a line trace with autoscaled axes, and a scatter with a log x.
"use strict";
const Plot = (() => {
  // The x label sits below the tick labels, outside the frame: no text over the data.
  const PAD = { l: 58, r: 10, t: 8, b: 34 };

  function ticks(lo, hi, n) {
    if (!(hi > lo)) { return [lo]; }
    const step0 = (hi - lo) / n;
    const mag = Math.pow(10, Math.floor(Math.log10(step0)));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0) || step0;
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12 * step; v += step) { out.push(v); }
    return out;
  }

  function fmt(v, step) {
    // as many decimals as the tick step needs, so close ticks never print alike
    const a = Math.abs(v);
    if (a === 0) { return "0"; }
    if (a >= 1e5 || a < 1e-4) { return v.toExponential(step ? 2 : 1); }
    const dec = step ? Math.max(0, Math.min(8, -Math.floor(Math.log10(step)))) : 3;
    return v.toFixed(dec);
  }

  function range(vals) {
    let lo = Infinity, hi = -Infinity;
    for (const v of vals) { if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; } }
    if (!Number.isFinite(lo)) { return null; }
    if (hi === lo) { const d = Math.abs(lo) * 0.05 || 1e-9; lo -= d; hi += d; }
    const m = (hi - lo) * 0.05;
    return [lo - m, hi + m];
  }

  function frame(ctx, w, h, xr, yr, xlabel, xlog) {
    ctx.clearRect(0, 0, w, h);
    ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#555"; ctx.font = "11px sans-serif";
    ctx.strokeRect(PAD.l, PAD.t, w - PAD.l - PAD.r, h - PAD.t - PAD.b);
    const X = (v) => PAD.l + ((xlog ? Math.log10(v) : v) - xr[0]) / (xr[1] - xr[0]) * (w - PAD.l - PAD.r);
    const Y = (v) => h - PAD.b - (v - yr[0]) / (yr[1] - yr[0]) * (h - PAD.t - PAD.b);
    ctx.textAlign = "right";
    const yt = ticks(yr[0], yr[1], 4);
    const ystep = yt.length > 1 ? yt[1] - yt[0] : 0;
    for (const t of yt) { ctx.fillText(fmt(t, ystep), PAD.l - 4, Y(t) + 4); }
    ctx.textAlign = "center";
    const xt = ticks(xr[0], xr[1], 6);
    const xstep = xt.length > 1 ? xt[1] - xt[0] : 0;
    for (const t of xt) {
      const v = xlog ? Math.pow(10, t) : t;
      ctx.fillText(xlog ? String(Number(v.toPrecision(2))) : fmt(v, xstep), X(v), h - PAD.b + 13);
    }
    ctx.textAlign = "right"; ctx.fillText(xlabel, w - PAD.r, h - 3);
    return { X, Y };
  }

  function line(canvas, xs, ys, xlabel) {
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    const xr = range(xs), yr = range(ys);
    if (!xr || !yr) { ctx.clearRect(0, 0, w, h); return; }
    const { X, Y } = frame(ctx, w, h, xr, yr, xlabel, false);
    ctx.strokeStyle = "#1f6fb4"; ctx.lineWidth = 1.5; ctx.beginPath();
    let pen = false;
    for (let i = 0; i < xs.length; i++) {
      if (!Number.isFinite(ys[i])) { pen = false; continue; }
      if (pen) { ctx.lineTo(X(xs[i]), Y(ys[i])); } else { ctx.moveTo(X(xs[i]), Y(ys[i])); pen = true; }
    }
    ctx.stroke();
  }

  function scatter(canvas, pts, xlabel, legend) {
    // pts: [{x, y, group}] with x > 0 on a log axis
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    const good = pts.filter((p) => p.x > 0 && Number.isFinite(p.y));
    const xr = range(good.map((p) => Math.log10(p.x))), yr = range(good.map((p) => p.y));
    if (!xr || !yr) { ctx.clearRect(0, 0, w, h); ctx.fillStyle = "#999"; ctx.fillText("no finished pull yet", 200, 90); return; }
    const { X, Y } = frame(ctx, w, h, xr, yr, xlabel, true);
    const colours = ["#1f6fb4", "#d9541e", "#2a9d3a", "#8e44ad", "#b8860b"];
    const groups = [...new Set(good.map((p) => p.group))];
    for (const p of good) {
      ctx.beginPath(); ctx.arc(X(p.x), Y(p.y), 4, 0, 2 * Math.PI);
      if (p.steady === false) {  // not steady: hollow and faded, never like a measurement
        ctx.globalAlpha = 0.6; ctx.strokeStyle = colours[groups.indexOf(p.group) % colours.length];
        ctx.lineWidth = 1.5; ctx.stroke(); ctx.globalAlpha = 1;
      } else {
        ctx.fillStyle = colours[groups.indexOf(p.group) % colours.length]; ctx.fill();
      }
    }
    // The legend beside the plot, in the page, never over the data.
    if (legend) {
      legend.textContent = "";
      groups.forEach((g, i) => {
        const span = document.createElement("span");
        span.style.color = colours[i % colours.length];
        span.textContent = "● vibration " + g + "  ";
        legend.appendChild(span);
      });
      const bad = good.filter((p) => p.steady === false).length;
      if (bad) {
        const span = document.createElement("span");
        span.className = "not-steady";
        span.style.color = "#777";
        span.textContent = "○ hollow: not steady (" + bad + "), left out of the report's fits";
        legend.appendChild(span);
      }
    }
  }

  return { line, scatter };
})();
