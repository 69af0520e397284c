// navbridge web console: the state from the daemon's WebSocket (docs/web.md), drawn by hand on
// canvases. No framework and nothing from the internet: this file, index.html and style.css.
"use strict";

const HISTORY_SECONDS = 300; // the rolling plots
const HISTORY_STEP = 0.2; // s between two points kept
const TRACK_POINTS = 5000;
const DEG = 180 / Math.PI;
const MESSAGE_SECONDS = 6; // how long a command's answer stays on the message line
const ERROR_SECONDS = 15; // a refusal or an error, longer

const $ = (selector) => document.querySelector(selector);
const byTestId = (id) => document.querySelector(`[data-testid="${id}"]`);

let latest = null; // the latest state
let socket = null;
let history = []; // {t, roll, pitch, heading, speed, climb, alt, baro, gps}
let track = []; // {lat, lon}
let recordingsShown = "";
let messageTimers = [];
// A calibration command's answer: the calibration state when it was shown, and whether one has
// run since; null when the message line shows something else.
let messageCalibration = null;

// -- formatting -------------------------------------------------------------------------------

function num(value, digits) {
  return value === null || value === undefined || Number.isNaN(value) ? "–" : value.toFixed(digits);
}

function deg(rad, digits = 1) {
  return rad === null || rad === undefined ? "–" : (rad * DEG).toFixed(digits);
}

function heading(rad) {
  if (rad === null || rad === undefined) return "–";
  return (((rad * DEG) % 360 + 360) % 360).toFixed(1);
}

function words(key) {
  return key === null || key === undefined ? "–" : String(key).replace(/_/g, " ");
}

function duration(seconds) {
  const s = Math.floor(seconds);
  const h = Math.floor(s / 3600);
  const m = Math.floor((s % 3600) / 60);
  return `${h}:${String(m).padStart(2, "0")}:${String(s % 60).padStart(2, "0")}`;
}

function size(bytes) {
  if (bytes < 1024) return `${bytes} B`;
  if (bytes < 1024 * 1024) return `${(bytes / 1024).toFixed(1)} kB`;
  return `${(bytes / 1024 / 1024).toFixed(1)} MB`;
}

function setText(id, text) {
  const el = byTestId(id);
  if (el) setTextOf(el, text);
}

function setTextOf(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

// The answer to the latest command, faded out after a while: it is about that moment, and the
// state shown below it moves on (a calibration finishes, a recording stops).
function message(text, error = false) {
  const el = $("#message");
  messageTimers.forEach(clearTimeout);
  messageCalibration = null;
  el.textContent = text;
  el.classList.toggle("error", error);
  el.classList.remove("faded");
  const seconds = error ? ERROR_SECONDS : MESSAGE_SECONDS;
  messageTimers = [
    setTimeout(() => el.classList.add("faded"), seconds * 1000),
    setTimeout(() => { el.textContent = ""; }, (seconds + 1) * 1000), // after the CSS fade
  ];
}

// A calibration command's answer also goes once the calibration is over: when the state has
// run and ended, or has moved to another end ("Cancel calibration: accepted", then cancelled).
function calibrationMessage(text) {
  message(text);
  const state = latest && latest.calibration ? latest.calibration.state : null;
  messageCalibration = { state, ran: false };
}

function calibrationMoved(state) {
  const m = messageCalibration;
  if (!m) return;
  if (state === "running" || state === "waiting") {
    m.ran = true;
  } else if (m.ran || state !== m.state) {
    messageTimers.forEach(clearTimeout);
    messageCalibration = null;
    $("#message").textContent = "";
  }
}

// -- the state, shown --------------------------------------------------------------------------

function show(state) {
  latest = state;
  const nav = state.nav;
  const w = state.words || {};
  const status = state.status || {};
  const device = status.device || {};
  const counters = status.counters || {};
  if (nav) {
    setText("roll", deg(nav.roll));
    setText("pitch", deg(nav.pitch));
    setText("heading", heading(nav.yaw));
    // HDT 0 with no deviation: no dual-antenna module (or none fitted) says so.
    const dual = nav.HDT !== null && (nav.HDT !== 0 || nav.HDG_Dev);
    setText("dual-heading", dual ? `${heading(nav.HDT)} °` : "none");
    setText("latitude", num(nav.lat, 7));
    setText("longitude", num(nav.lon, 7));
    setText("satellites", String(nav.satellite_num));
    setText("hdop", num(nav.hdop, 2));
    setText("vdop", num(nav.vdop, 2));
    setText("ground-speed", num(Math.hypot(nav.velocity_n, nav.velocity_e), 2));
    setText("climb", num(-nav.velocity_d, 2));
    setText("alt-ins", num(nav.alt, 2));
    setText("alt-baro", num(nav.alt_baro, 2));
    setText("alt-gps", num(nav.alt_gps, 2));
    setText("temperature", String(nav.temperature));
    setText("compass-needs-calibration", nav.compass_needs_calibration ? "needed" : "OK");
    const faults = ["compass", "gyro", "accel", "baro"].filter((k) => nav[`${k}_fault`]);
    setText("faults", faults.length ? faults.join(", ") : "none");
    remember(nav);
  }
  setText("fix", w.gps_fix || words(device.gps_fix));
  setText("ahrs", w.ahrs || words(device.ahrs));
  setText("accel-source", w.accel_source || "–");
  setText("gyro-source", w.gyro_source || "–");
  setText("compass-source", w.compass_source || "–");
  setText("gps-source", w.gps_source || "–");
  setText("frame-rate", num(device.frame_rate_hz, 1));
  setText("frame-length", device.frame_length ? String(device.frame_length) : "–");
  for (const key of ["frames_decoded", "bad_checksum", "bad_length", "unknown_id", "bytes_skipped"]) {
    setText(key.replace(/_/g, "-"), counters[key] === undefined ? "–" : String(counters[key]));
  }
  showBridge(state.bridge, device);
  showCalibration(state.calibration);
  showLog(state.log);
  drawAttitude(byTestId("attitude"), nav);
  drawTrack(byTestId("track"), state.tile_url);
  drawPlots();
  showAccess(state); // last: the rate rows it disables are made by showBridge
}

// Who may command: the banner and the login form say it.
function commandsRefused(state) {
  return state.read_only || (state.login_required && !state.logged_in);
}

// Refused commands are disabled (not only greyed), so that a screen reader says so, and the
// reason stands in words beside them (each button is described by it).
function showAccess(state) {
  const banner = byTestId("read-only-banner");
  const refused = commandsRefused(state);
  banner.hidden = !refused;
  let reason = "";
  if (state.read_only) {
    banner.textContent = "Read-only: this console listens beyond this machine without a " +
      "password (web.password_file), so it takes no commands.";
    reason = "Unavailable: this console is read-only (no password is set on the daemon).";
  } else if (refused) {
    banner.textContent = "Read-only until you log in: commands need the password.";
    reason = "Unavailable until you log in (Password, at the top).";
  }
  document.body.classList.toggle("refused", refused);
  for (const control of document.querySelectorAll(".command")) {
    if (control.disabled !== refused) control.disabled = refused;
  }
  for (const el of document.querySelectorAll(".refusal")) {
    el.hidden = !refused;
    if (el.textContent !== reason) el.textContent = reason;
  }
  $("#login").hidden = !(state.login_required && !state.logged_in);
  $("#logout").hidden = !(state.login_required && state.logged_in);
}

function showBridge(bridge, device) {
  if (!bridge) return;
  const serial = bridge.serial;
  setText("serial-port", `${serial.port} at ${serial.baud} baud${serial.connected ? "" : " (closed)"}`);
  setText("version", bridge.version);
  setText("uptime", duration(bridge.uptime));
  setText("mqtt", bridge.mqtt === null ? "off" : bridge.mqtt.connected ? "connected" : "not connected");
  setText("signing", bridge.signing ? "on" : "off");
  setText("pages", `${bridge.web.clients} (${bridge.web.dropped} updates dropped)`);
  const rec = bridge.recording;
  const now = [rec.capture, rec.tlog].filter(Boolean).join(", ");
  setText("recording-now", now || "not recording");
  showRecordingButton(Boolean(now));

  const endpoints = byTestId("endpoints");
  const text = bridge.endpoints.map((ep) => {
    const peers = ep.peers.length ? ep.peers.join(", ") : "no peer yet";
    return `${ep.name}: ${peers}; ${ep.datagrams_out} datagrams, ${ep.send_errors} errors`;
  });
  if (endpoints.dataset.shown !== text.join("\n")) {
    endpoints.dataset.shown = text.join("\n");
    endpoints.replaceChildren(...text.map((line) => {
      const li = document.createElement("li");
      li.textContent = line;
      return li;
    }));
  }
  showRates(bridge.rates);
}

// Start when not recording, Stop when recording; the focus follows the button that replaces
// the one just clicked.
function showRecordingButton(recording) {
  const start = $("#rec-start"), stop = $("#rec-stop");
  if (stop.hidden === !recording) return;
  const focused = document.activeElement === start || document.activeElement === stop;
  start.hidden = recording;
  stop.hidden = !recording;
  if (focused) (recording ? stop : start).focus();
}

function showRates(rates) {
  const body = byTestId("rates").tBodies[0];
  for (const [name, hz] of Object.entries(rates)) {
    let row = body.querySelector(`tr[data-name="${name}"]`);
    if (!row) {
      row = document.createElement("tr");
      row.dataset.name = name;
      const label = document.createElement("th");
      label.scope = "row";
      label.textContent = name;
      const input = document.createElement("input");
      input.type = "number";
      input.step = "any";
      input.min = "-1";
      input.className = "command";
      input.setAttribute("aria-label", `${name} Hz`);
      const button = document.createElement("button");
      button.type = "button";
      button.className = "command";
      button.setAttribute("aria-describedby", "rates-refused");
      button.textContent = "Set";
      button.setAttribute("aria-label", `Set ${name}`);
      button.addEventListener("click", () => setRate(name, input.value));
      input.addEventListener("keydown", (e) => { if (e.key === "Enter") setRate(name, input.value); });
      const cells = [label, document.createElement("td"), document.createElement("td")];
      cells[1].append(input);
      cells[2].append(button);
      row.append(...cells);
      body.append(row);
    }
    const input = row.querySelector("input");
    if (document.activeElement !== input) input.value = String(hz);
  }
}

function showCalibration(cal) {
  if (!cal) return;
  calibrationMoved(cal.state);
  setText("calibration-status", words(cal.state) + (cal.attempt ? `, attempt ${cal.attempt}` : ""));
  setText("calibration-result", calibrationResult(cal));
  const last = cal.last_command;
  setText("calibration-command", last ? `${last.action} from ${last.source}: ${words(last.result)}` : "–");
  const box = $("#compasses");
  // A new START drops the compasses until the unit names them: so do the bars.
  const ids = new Set(cal.compasses.map((c) => String(c.id)));
  for (const el of box.querySelectorAll("[data-compass]")) {
    if (!ids.has(el.dataset.compass)) el.remove();
  }
  // After a cancel the payload still carries each compass's last progress: shown as stale.
  const cancelled = cal.state === "cancelled";
  for (const compass of cal.compasses) {
    let el = box.querySelector(`[data-compass="${compass.id}"]`);
    if (!el) {
      el = compassElement(compass.id);
      box.append(el);
    }
    const pct = compass.completion_pct ?? 0;
    const what = compassWords(compass, pct, cancelled);
    const bar = el.querySelector("[role=progressbar]");
    bar.setAttribute("aria-valuenow", String(pct));
    bar.setAttribute("aria-valuetext", what);
    bar.firstChild.style.width = `${pct}%`;
    bar.classList.toggle("done", !cancelled && compass.result === "success");
    bar.classList.toggle("failed", !cancelled && compass.result === "failed");
    bar.classList.toggle("stale", cancelled);
    el.classList.toggle("stale", cancelled);
    setTextOf(el.querySelector(".what"), what);
    const sphere = el.querySelector("canvas");
    sphere.dataset.sections = String(compass.sections);
    drawSphere(sphere, compass.mask, cancelled ? null : compass.direction, cancelled);
  }
}

function compassWords(compass, pct, cancelled) {
  if (cancelled) {
    // A result the cancel threw away (one awaiting Accept) or a calibration cut short.
    return compass.result ? `cancelled after ${compass.result}, not saved` : `cancelled at ${pct} %`;
  }
  return `${words(compass.status)}${compass.attempt ? `, attempt ${compass.attempt}` : ""}, ${pct} %` +
    (compass.result ? `: ${compass.result}${compass.saved ? ", saved" : ""}` : "");
}

function calibrationResult(cal) {
  switch (cal.state) {
    case "success":
      if (cal.saved) return "success: saved";
      return cal.awaiting_accept ? "success: waiting for Accept" : "success";
    case "failed": return "failed: try again, turning the unit through every direction";
    case "cancelled": return "cancelled";
    case "running": return "running: turn the unit slowly through every direction";
    case "waiting": return "waiting for the unit to start";
    default: {
      const reports = cal.reports || [];
      if (!reports.length) return "none yet";
      return reports.map((r) => `compass ${r.compass_id}: ${words(r.cal_status)}` +
        (r.autosaved ? ", saved" : "")).join("; ");
    }
  }
}

function compassElement(id) {
  const el = document.createElement("div");
  el.className = "compass";
  el.dataset.compass = String(id);
  const title = document.createElement("h3");
  title.textContent = `Compass ${id}`;
  const bar = document.createElement("div");
  bar.className = "bar";
  bar.setAttribute("role", "progressbar");
  bar.setAttribute("aria-label", `Compass ${id}`);
  bar.setAttribute("aria-valuemin", "0");
  bar.setAttribute("aria-valuemax", "100");
  bar.setAttribute("aria-valuenow", "0");
  bar.append(document.createElement("div"));
  const what = document.createElement("p");
  what.className = "what";
  what.dataset.testid = "compass-status-" + id;
  const sphere = document.createElement("canvas");
  sphere.width = 300;
  sphere.height = 150;
  sphere.dataset.testid = "sphere-" + id;
  sphere.setAttribute("aria-label", `Compass ${id} coverage: upper and lower half of the sphere`);
  el.append(title, bar, what, sphere);
  return el;
}

function showLog(lines) {
  const el = byTestId("log");
  const text = (lines || []).join("\n");
  if (el.textContent !== text) {
    const atEnd = el.scrollTop + el.clientHeight >= el.scrollHeight - 4;
    el.textContent = text;
    if (atEnd) el.scrollTop = el.scrollHeight;
  }
}

// -- history ----------------------------------------------------------------------------------

function remember(nav) {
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
  if (nav.position_valid && nav.lat !== null && nav.lon !== null) {
    const prev = track[track.length - 1];
    if (!prev || prev.lat !== nav.lat || prev.lon !== nav.lon) {
      track.push({ lat: nav.lat, lon: nav.lon, yaw: nav.yaw });
      if (track.length > TRACK_POINTS) track.shift();
    }
  }
}

// -- drawing ----------------------------------------------------------------------------------

function drawAttitude(canvas, nav) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, r = Math.min(w, h) / 2 - 4;
  ctx.clearRect(0, 0, w, h);
  ctx.save();
  ctx.translate(w / 2, h / 2);
  ctx.beginPath();
  ctx.arc(0, 0, r, 0, 2 * Math.PI);
  ctx.clip();
  const roll = nav ? nav.roll : 0, pitch = nav ? nav.pitch : 0;
  const perDeg = r / 45; // 45 degrees of pitch from the centre to the rim
  ctx.save();
  ctx.rotate(-roll);
  ctx.translate(0, pitch * DEG * perDeg);
  ctx.fillStyle = "#4a90d9";
  ctx.fillRect(-2 * r, -4 * r, 4 * r, 4 * r);
  ctx.fillStyle = "#8b5a2b";
  ctx.fillRect(-2 * r, 0, 4 * r, 4 * r);
  ctx.strokeStyle = "#fff";
  ctx.fillStyle = "#fff";
  ctx.lineWidth = 1.5;
  ctx.font = "11px sans-serif";
  ctx.beginPath();
  ctx.moveTo(-2 * r, 0);
  ctx.lineTo(2 * r, 0);
  for (let p = -40; p <= 40; p += 10) {
    if (p === 0) continue;
    const y = -p * perDeg, half = p % 20 === 0 ? r * 0.3 : r * 0.15;
    ctx.moveTo(-half, y);
    ctx.lineTo(half, y);
    if (p % 20 === 0) ctx.fillText(String(Math.abs(p)), half + 4, y + 4);
  }
  ctx.stroke();
  ctx.restore();
  // The roll scale, fixed, and the pointer that turns with the horizon.
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 2;
  for (const a of [-60, -45, -30, -20, -10, 0, 10, 20, 30, 45, 60]) {
    const t = (a - 90) / DEG, inner = a % 30 === 0 ? r * 0.82 : r * 0.88;
    ctx.beginPath();
    ctx.moveTo(Math.cos(t) * inner, Math.sin(t) * inner);
    ctx.lineTo(Math.cos(t) * r * 0.95, Math.sin(t) * r * 0.95);
    ctx.stroke();
  }
  ctx.save();
  ctx.rotate(-roll);
  ctx.fillStyle = "#ffd400";
  ctx.beginPath();
  ctx.moveTo(0, -r * 0.8);
  ctx.lineTo(-7, -r * 0.68);
  ctx.lineTo(7, -r * 0.68);
  ctx.fill();
  ctx.restore();
  // The aircraft, fixed.
  ctx.strokeStyle = "#ffd400";
  ctx.lineWidth = 4;
  ctx.beginPath();
  ctx.moveTo(-r * 0.5, 0);
  ctx.lineTo(-r * 0.15, 0);
  ctx.lineTo(0, r * 0.08);
  ctx.lineTo(r * 0.15, 0);
  ctx.lineTo(r * 0.5, 0);
  ctx.stroke();
  ctx.restore();
  ctx.strokeStyle = "#1d2330";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.arc(w / 2, h / 2, r, 0, 2 * Math.PI);
  ctx.stroke();
}

// Local metres east and north of the first point of the track.
function local(point, origin) {
  const north = (point.lat - origin.lat) * 111132.954;
  const east = (point.lon - origin.lon) * 111319.488 * Math.cos(origin.lat / DEG);
  return [east, north];
}

const tiles = new Map(); // url -> Image

function drawTrack(canvas, tileUrl) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.fillStyle = "#fbfbfc";
  ctx.fillRect(0, 0, w, h);
  if (!track.length) {
    ctx.fillStyle = "#5b6475";
    ctx.font = "14px sans-serif";
    ctx.fillText("no position yet", 12, 24);
    return;
  }
  const origin = track[0];
  const points = track.map((p) => local(p, origin));
  let minE = Infinity, maxE = -Infinity, minN = Infinity, maxN = -Infinity;
  for (const [e, n] of points) {
    minE = Math.min(minE, e); maxE = Math.max(maxE, e);
    minN = Math.min(minN, n); maxN = Math.max(maxN, n);
  }
  const span = Math.max(maxE - minE, maxN - minN, 20) * 1.15; // at least 20 m across
  const scale = Math.min(w, h) / span; // px per metre
  const cE = (minE + maxE) / 2, cN = (minN + maxN) / 2;
  const x = (e) => w / 2 + (e - cE) * scale;
  const y = (n) => h / 2 - (n - cN) * scale;
  if (tileUrl) drawTiles(ctx, tileUrl, origin, cE, cN, scale, w, h);
  // A grid at a round number of metres, labelled.
  const step = niceStep(span / 5);
  ctx.strokeStyle = "#e2e5ea";
  ctx.fillStyle = "#5b6475";
  ctx.font = "11px sans-serif";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let e = Math.ceil((cE - w / 2 / scale) / step) * step; x(e) < w; e += step) {
    ctx.moveTo(x(e), 0); ctx.lineTo(x(e), h);
  }
  for (let n = Math.ceil((cN - h / 2 / scale) / step) * step; y(n) > 0; n += step) {
    ctx.moveTo(0, y(n)); ctx.lineTo(w, y(n));
  }
  ctx.stroke();
  ctx.fillText(`grid ${step} m · N up`, 6, h - 6);
  ctx.strokeStyle = "#1f6feb";
  ctx.lineWidth = 2;
  ctx.beginPath();
  points.forEach(([e, n], i) => (i ? ctx.lineTo(x(e), y(n)) : ctx.moveTo(x(e), y(n))));
  ctx.stroke();
  // Where it is now, pointing where it heads.
  const [e, n] = points[points.length - 1];
  const yaw = track[track.length - 1].yaw || 0;
  ctx.save();
  ctx.translate(x(e), y(n));
  ctx.rotate(yaw);
  ctx.fillStyle = "#b3261e";
  ctx.beginPath();
  ctx.moveTo(0, -10);
  ctx.lineTo(6, 7);
  ctx.lineTo(-6, 7);
  ctx.fill();
  ctx.restore();
}

function niceStep(raw) {
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

// Web Mercator tiles under the track, when [web] tile_url names a tile server.
function drawTiles(ctx, template, origin, cE, cN, scale, w, h) {
  const lat = origin.lat + cN / 111132.954;
  const lon = origin.lon + cE / (111319.488 * Math.cos(origin.lat / DEG));
  const metresPerPxZ0 = 156543.034 * Math.cos(lat / DEG);
  const z = Math.max(0, Math.min(19, Math.round(Math.log2(metresPerPxZ0 * scale))));
  const n = Math.pow(2, z);
  const tx = ((lon + 180) / 360) * n;
  const ty = ((1 - Math.log(Math.tan(lat / DEG) + 1 / Math.cos(lat / DEG)) / Math.PI) / 2) * n;
  const size = 256 * (scale * metresPerPxZ0 / n);
  for (let dx = -2; dx <= 2; dx++) {
    for (let dy = -2; dy <= 2; dy++) {
      const ix = Math.floor(tx) + dx, iy = Math.floor(ty) + dy;
      if (iy < 0 || iy >= n) continue;
      const url = template.replace("{z}", z).replace("{x}", ((ix % n) + n) % n).replace("{y}", iy);
      let img = tiles.get(url);
      if (!img) {
        img = new Image();
        img.src = url;
        tiles.set(url, img);
      }
      if (img.complete && img.naturalWidth) {
        ctx.drawImage(img, w / 2 + (ix - tx) * size, h / 2 + (iy - ty) * size, size, size);
      }
    }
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

function drawPlots() {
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

// The sphere's 80 sections as two discs, the upper and the lower half seen from above and from
// below: 4 rings of 10 sections each. A section is filled when the unit's mask has its bit;
// the dot is the direction the unit points in now. Stale (after a cancel): grey, no dot.
function drawSphere(canvas, maskHex, direction, stale = false) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, r = Math.min(w / 4, h / 2) - 6;
  ctx.clearRect(0, 0, w, h);
  const bits = maskBits(maskHex);
  for (let half = 0; half < 2; half++) {
    const cx = w / 4 + (half * w) / 2, cy = h / 2;
    for (let ring = 0; ring < 4; ring++) {
      for (let sector = 0; sector < 10; sector++) {
        const bit = half * 40 + ring * 10 + sector;
        const a0 = (sector / 10) * 2 * Math.PI - Math.PI / 2, a1 = a0 + (2 * Math.PI) / 10;
        ctx.beginPath();
        ctx.arc(cx, cy, (r * (ring + 1)) / 4, a0, a1);
        ctx.arc(cx, cy, (r * ring) / 4, a1, a0, true);
        ctx.closePath();
        ctx.fillStyle = bits[bit] ? (stale ? "#9aa3b2" : "#1a7f37") : "#e6e9ef";
        ctx.fill();
        ctx.strokeStyle = "#fff";
        ctx.stroke();
      }
    }
    ctx.fillStyle = "#5b6475";
    ctx.font = "11px sans-serif";
    ctx.fillText(half ? "lower" : "upper", cx - 14, h - 1);
  }
  if (direction) {
    const [dx, dy, dz] = direction;
    const norm = Math.hypot(dx, dy, dz) || 1;
    const half = dz / norm > 0 ? 1 : 0; // body z points down: positive z is the lower half
    const cx = w / 4 + (half * w) / 2, cy = h / 2;
    ctx.fillStyle = "#b3261e";
    ctx.beginPath();
    ctx.arc(cx + (dy / norm) * r, cy - (dx / norm) * r, 5, 0, 2 * Math.PI);
    ctx.fill();
  }
}

function maskBits(hex) {
  const bits = new Array(80).fill(false);
  if (!hex) return bits;
  for (let i = 0; i < hex.length / 2 && i < 10; i++) {
    const byte = parseInt(hex.substr(i * 2, 2), 16);
    for (let b = 0; b < 8; b++) bits[i * 8 + b] = Boolean(byte & (1 << b));
  }
  return bits;
}

// -- talking to the daemon --------------------------------------------------------------------

async function post(path, body) {
  const response = await fetch(path, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  let data = {};
  try { data = await response.json(); } catch (e) { /* 204: no body */ }
  if (!response.ok) throw new Error(data.error || `${response.status} ${response.statusText}`);
  return data;
}

async function command(what, path, body) {
  try {
    const data = await post(path, body);
    const text = `${what}: ${data.result || "done"}`;
    if (path === "/api/calibration") calibrationMessage(text);
    else message(text);
    return data;
  } catch (e) {
    message(`${what}: ${e.message}`, true);
    return null;
  }
}

async function setRate(name, value) {
  const hz = Number(value);
  if (value === "" || !Number.isFinite(hz)) {
    message(`${name}: not a number`, true);
    return;
  }
  const data = await command(name, "/api/rates", { name, value: hz });
  if (data) message(`${name}: now ${data.value} Hz`);
}

async function refreshRecordings() {
  try {
    const response = await fetch("/api/recordings");
    const list = await response.json();
    const key = JSON.stringify(list.map((r) => [r.name, r.size]));
    if (key === recordingsShown) return;
    recordingsShown = key;
    const body = byTestId("recordings").tBodies[0];
    body.replaceChildren(...list.map((r) => {
      const row = document.createElement("tr");
      const file = document.createElement("a");
      file.href = `/recordings/${encodeURIComponent(r.name)}`;
      file.download = r.name;
      file.textContent = r.name;
      const cells = [document.createElement("td"), document.createElement("td"), document.createElement("td")];
      cells[0].append(file);
      cells[1].textContent = size(r.size);
      if (r.kind === "capture") {
        const csv = document.createElement("a");
        csv.href = `/recordings/${encodeURIComponent(r.name)}.csv`;
        csv.download = `${r.name}.csv`;
        csv.textContent = "CSV";
        cells[2].append(csv);
      }
      row.append(...cells);
      return row;
    }));
  } catch (e) {
    /* the daemon is away: the connection status says so */
  }
}

function connect() {
  const conn = byTestId("connection");
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${scheme}://${location.host}/ws`);
  let opened = false;
  socket.onopen = () => {
    opened = true;
    conn.textContent = "live";
    conn.classList.add("live");
  };
  socket.onmessage = (e) => {
    const msg = JSON.parse(e.data);
    if (msg.type === "state") show(msg);
    else if (msg.type === "event" && msg.event === "CalibrationChanged") refreshRecordings();
  };
  socket.onclose = () => {
    conn.classList.remove("live");
    // Refused (too many pages open) or gone: show the state now and then, and try again.
    conn.textContent = opened ? "reconnecting" : "not live (too many pages open?)";
    socket = null;
    poll();
    setTimeout(connect, opened ? 1000 : 5000);
  };
}

async function poll() {
  try {
    const response = await fetch("/api/state");
    if (response.ok) show(await response.json());
  } catch (e) {
    byTestId("connection").textContent = "daemon not reachable";
  }
}

function reconnect() {
  if (socket) socket.close(); // onclose connects again, with the new cookie
}

function setup() {
  $("#cal-start").addEventListener("click", () =>
    command("Start calibration", "/api/calibration", { action: "start", autosave: $("#autosave").checked }));
  $("#cal-cancel").addEventListener("click", () =>
    command("Cancel calibration", "/api/calibration", { action: "cancel" }));
  $("#cal-accept").addEventListener("click", () =>
    command("Accept calibration", "/api/calibration", { action: "accept" }));
  $("#rec-start").addEventListener("click", async () => {
    const data = await command("Start recording", "/api/recording", { action: "start", tlog: $("#rec-tlog").checked });
    if (data) message(`recording to ${data.recording.join(", ")}`);
    refreshRecordings();
  });
  $("#rec-stop").addEventListener("click", async () => {
    const data = await command("Stop recording", "/api/recording", { action: "stop" });
    if (data) message(`recorded ${data.stopped.join(", ")}`);
    refreshRecordings();
  });
  $("#login").addEventListener("submit", async (e) => {
    e.preventDefault();
    try {
      await post("/api/login", { password: $("#password").value });
      $("#password").value = "";
      message("logged in");
      reconnect();
      poll();
    } catch (err) {
      message(`Log in: ${err.message}`, true);
    }
  });
  $("#logout").addEventListener("click", async () => {
    await command("Log out", "/api/logout", {});
    reconnect();
    poll();
  });
  poll();
  connect();
  refreshRecordings();
  setInterval(refreshRecordings, 3000);
}

document.addEventListener("DOMContentLoaded", setup);
