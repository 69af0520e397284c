// The bridge itself: version, uptime, links, endpoints, message rates and the daemon's log.
import { byTestId, duration, setText } from "./format.js";
import { feedback, message, post } from "./commands.js";
import { showRecording } from "./recording.js";

export function showBridge(bridge) {
  if (!bridge) return;
  const serial = bridge.serial;
  setText("serial-port", `${serial.port} at ${serial.baud} baud${serial.connected ? "" : " (closed)"}`);
  setText("version", bridge.version);
  setText("uptime", duration(bridge.uptime));
  setText("mqtt", bridge.mqtt === null ? "off" : bridge.mqtt.connected ? "connected" : "not connected");
  setText("signing", bridge.signing ? "on" : "off");
  setText("pages", `${bridge.web.clients} (${bridge.web.dropped} updates dropped)`);
  // The longest the daemon's event loop was busy without reading the serial port or sockets.
  const loop = bridge.loop;
  setText("loop-lag", loop ? `${(loop.lag * 1000).toFixed(1)} ms (10 s), ${(loop.lag_max * 1000).toFixed(1)} ms since start` : "–");
  showRecording(bridge.recording);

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
  showRates(bridge.rates, bridge.rate_keys || {}, bridge.uptime);
}

// Each rate by its [mavlink.rates] key ("attitude"), the parameter a ground station sets
// (RATE_ATTITUDE) beside it; -1 (with every frame) shown and typed as the file's "frame".
// A typed value stays, marked "not applied", until Set (or Enter) sends it or Escape puts the
// value in force back: the state's updates never overwrite it, nor does leaving the field. A
// state made before the answer to this page's Set (its uptime no later: one still queued for
// the page or in flight) is older news than the answer, and its rate for that row is not
// shown; the states come in order, so the first newer one ends that. One more than
// QUEUE_SECONDS older than the answer is not a queued state but a restarted daemon's: news.
const QUEUE_SECONDS = 5;

function showRates(rates, keys, uptime) {
  const body = byTestId("rates").tBodies[0];
  for (const [name, hz] of Object.entries(rates)) {
    const key = keys[name] || name;
    let row = body.querySelector(`tr[data-name="${name}"]`);
    if (!row) {
      row = rateRow(name, key);
      body.append(row, row.feedbackRow);
    }
    const answered = row.answeredAt;
    if (answered !== undefined) {
      if (uptime <= answered && answered - uptime < QUEUE_SECONDS) continue;
      row.answeredAt = undefined;
    }
    const input = row.querySelector("input");
    row.dataset.inForce = rateText(hz);
    if (!row.classList.contains("unapplied")) setTextValue(input, rateText(hz));
  }
}

function rateRow(name, key) {
  const row = document.createElement("tr");
  row.dataset.name = name;
  const label = document.createElement("th");
  label.scope = "row";
  label.textContent = key;
  if (key !== name) {
    const param = document.createElement("small");
    param.textContent = ` ${name}`;
    label.append(param);
  }
  const input = document.createElement("input");
  input.type = "text";
  input.inputMode = "decimal";
  input.className = "command";
  input.setAttribute("aria-label", `${key} Hz`);
  const button = document.createElement("button");
  button.type = "button";
  button.className = "command";
  button.setAttribute("aria-describedby", "rates-refused");
  button.textContent = "Set";
  button.setAttribute("aria-label", `Set ${key}`);
  // The answer to this row's Set, and the "not applied" mark, in a row of their own below it.
  const feedbackRow = document.createElement("tr");
  feedbackRow.className = "feedback-row";
  const cell = document.createElement("td");
  cell.colSpan = 3;
  const where = document.createElement("p");
  where.className = "feedback";
  where.dataset.testid = `rate-feedback-${key}`;
  where.setAttribute("role", "status");
  where.hidden = true;
  cell.append(where);
  feedbackRow.append(cell);
  feedbackRow.hidden = true;
  row.feedbackRow = feedbackRow;
  const say = (text, error = false) => {
    feedback(where, text, error);
    feedbackRow.hidden = !text;
  };
  const send = () => setRate(row, name, key, input.value, say);
  button.addEventListener("click", send);
  input.addEventListener("input", () => {
    const typed = input.value.trim() !== row.dataset.inForce;
    row.classList.toggle("unapplied", typed);
    if (typed) say(`${key}: ${input.value} typed, not applied (Set or Enter applies it, Escape puts back ${row.dataset.inForce})`);
    else say("");
  });
  input.addEventListener("keydown", (e) => {
    if (e.key === "Enter") send();
    if (e.key === "Escape") {
      row.classList.remove("unapplied");
      input.value = row.dataset.inForce;
      say("");
    }
  });
  const cells = [label, document.createElement("td"), document.createElement("td")];
  cells[1].append(input);
  cells[2].append(button);
  row.append(...cells);
  return row;
}

function rateText(hz) {
  return hz === -1 ? "frame" : String(hz);
}

function setTextValue(input, text) {
  if (input.value !== text) input.value = text;
}

async function setRate(row, name, key, value, say) {
  const typed = value.trim().toLowerCase();
  const hz = typed === "frame" ? -1 : Number(typed);
  if (typed === "" || !Number.isFinite(hz)) {
    message(`${key}: not a number`, true);
    say(`${key} = ${value}: refused: not a number (a number of Hz, 0 off, or "frame"); not applied`, true);
    return;
  }
  say(`${key}: sending…`);
  try {
    const data = await post("/api/rates", { name, value: hz });
    row.classList.remove("unapplied");
    row.answeredAt = data.uptime;
    row.dataset.inForce = rateText(data.value);
    row.querySelector("input").value = rateText(data.value);
    message(`${key}: now ${rateText(data.value)}`);
    say(`${key}: set, now ${rateText(data.value)}${data.value === -1 ? "" : " Hz"}`);
  } catch (e) {
    // The typed value stays (not applied) beside the reason, to be corrected or put back.
    message(`${key}: ${e.message}`, true);
    say(`${key}: refused: ${e.message}; still ${row.dataset.inForce}, not applied`, true);
  }
}

export function showLog(lines) {
  const el = byTestId("log");
  const text = (lines || []).join("\n");
  if (el.textContent !== text) {
    const atEnd = el.scrollTop + el.clientHeight >= el.scrollHeight - 4;
    el.textContent = text;
    if (atEnd) el.scrollTop = el.scrollHeight;
  }
}
