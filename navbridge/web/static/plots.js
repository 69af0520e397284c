// The rolling history plots: the last five minutes of attitude, speeds and altitudes.
import { DEG, byTestId } from "./format.js";

const HISTORY_SECONDS = 300;
const HISTORY_STEP = 0.2; // s between two points kept

const history = []; // {t, roll, pitch, speed, climb, alt, baro, gps}

export function rememberHistory(nav) {
  const t = Date.now() / 1000;
  const last = history[history.length - 1];
  if (!last || t - last.t >= HISTORY_STEP) {
    history.push({
      t,
      roll: nav.roll * DEG,
      pitch: nav.pitch * DEG,
      speed: Math.hypot(nav.velocity_n, nav.velocity_e),
      climb: -nav.velocity_d,
      alt: nav.alt,
      baro: nav.alt_baro,
      gps: nav.alt_gps,
    });
    while (history.length && history[0].t < t - HISTORY_SECONDS) history.shift();
  }
}

function drawPlot(canvas, series, unit) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, left = 44, bottom = 16;
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, w, h);
  const now = Date.now() / 1000;
  let lo = Infinity, hi = -Infinity;
  for (const s of series) {
    for (const p of history) {
      const v = p[s.key];
      if (v !== null && Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
  }
  ctx.font = "11px sans-serif";
  if (lo === Infinity) {
    ctx.fillStyle = "#5b6475";
    ctx.fillText("no data yet", left, 20);
    return;
  }
  if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
  const pad = (hi - lo) * 0.08;
  lo -= pad; hi += pad;
  const x = (t) => left + ((t - (now - HISTORY_SECONDS)) / HISTORY_SECONDS) * (w - left - 4);
  const y = (v) => 4 + (1 - (v - lo) / (hi - lo)) * (h - bottom - 8);
  ctx.strokeStyle = "#e2e5ea";
  ctx.fillStyle = "#5b6475";
  ctx.beginPath();
  for (const v of [lo + pad, (lo + hi) / 2, hi - pad]) {
    ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v));
    ctx.fillText(v.toFixed(Math.abs(hi - lo) < 10 ? 1 : 0), 2, y(v) + 4);
  }
  ctx.stroke();
  ctx.fillText(`−5 min`, left, h - 3);
  ctx.fillText(`now · ${unit}`, w - 70, h - 3);
  let lx = left + 60;
  for (const s of series) {
    ctx.strokeStyle = s.color;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let started = false;
    for (const p of history) {
      const v = p[s.key];
      if (v === null || !Number.isFinite(v)) { started = false; continue; }
      if (started) ctx.lineTo(x(p.t), y(v)); else { ctx.moveTo(x(p.t), y(v)); started = true; }
    }
    ctx.stroke();
    ctx.fillStyle = s.color;
    ctx.fillText(s.label, lx, h - 3);
    lx += ctx.measureText(s.label).width + 12;
  }
}

export function drawPlots() {
  drawPlot(byTestId("plot-attitude"), [
    { key: "roll", label: "roll", color: "#1f6feb" },
    { key: "pitch", label: "pitch", color: "#d97706" },
  ], "°");
  drawPlot(byTestId("plot-speeds"), [
    { key: "speed", label: "ground speed", color: "#1a7f37" },
    { key: "climb", label: "climb", color: "#8250df" },
  ], "m/s");
  drawPlot(byTestId("plot-altitudes"), [
    { key: "alt", label: "INS", color: "#1f6feb" },
    { key: "baro", label: "baro", color: "#d97706" },
    { key: "gps", label: "GPS", color: "#1a7f37" },
  ], "m");
}
