// rovapp operator console: renders /api/status (live over /api/events) and posts commands.
// Plain JS, no build step and no network beyond this server: it must work on a bare tether.
"use strict";

const TOKEN_KEY = "rovapp.console.token";
const COMMANDS = ["start", "pause", "resume", "abort", "stop"];
const $ = (id) => document.getElementById(id);

let latest = null; // the newest status snapshot
let live = false; // the event stream is open

function fmt(value, digits = 2, unit = "") {
  if (value === null || value === undefined) return "-";
  if (typeof value === "number") return value.toFixed(digits) + unit;
  return String(value) + unit;
}

function setText(id, text) {
  const el = $(id);
  if (el.textContent !== text) el.textContent = text;
}

function storedToken() {
  try {
    return localStorage.getItem(TOKEN_KEY) || "";
  } catch (e) {
    return "";
  }
}

// -- rendering ----------------------------------------------------------------------------------
function renderLifecycle(data) {
  const lc = data.lifecycle || {};
  const state = lc.state || "unknown";
  setText("state", state.toUpperCase());
  $("state-box").className = "state-box state-" + state;
  const age = typeof lc.since === "number" && typeof data.time === "number" ? data.time - lc.since : null;
  setText("state-since", age === null ? "" : "for " + fmt(Math.max(0, age), 0, " s"));
  setText("state-reason", lc.reason ? "· " + lc.reason : "");
  const allowed = Array.isArray(lc.allowed) ? lc.allowed : [];
  for (const command of COMMANDS) {
    $("btn-" + command).disabled = !allowed.includes(command);
  }
  setText("allowed", allowed.length ? allowed.join(", ") : "none");
  setText("last-command", lc.last_command || "-");
}

function renderVehicle(data) {
  const armed = data.armed;
  setText("mode", data.mode || "unknown");
  setText("armed", armed === null || armed === undefined ? "-" : armed ? "ARMED" : "disarmed");
  $("armed").className = armed ? "warn" : "";
  const v = data.vehicle;
  if (!v) {
    setText("link", "no heartbeat yet");
    $("link").className = "bad";
  } else {
    setText("link", (v.link_up ? "up" : "DOWN") + " · heartbeat " + fmt(v.age_s, 1, " s") + " ago");
    $("link").className = v.link_up ? "ok" : "bad";
  }
  const s = data.safety;
  if (!s) {
    setText("safety", "-");
  } else {
    const active = (s.active || []).join(", ");
    setText("safety", (s.output || "-") + (active ? " · active: " + active : ""));
  }
}

function renderMission(data) {
  const m = data.mission;
  if (!m) {
    for (const id of ["phase", "wall", "circuits", "depth-ref", "wall-distance", "corners"]) setText(id, "-");
    return;
  }
  setText("phase", String(m.phase || "-").toUpperCase() + (m.finished ? " (finished)" : m.aborted ? " (aborted)" : ""));
  setText("wall", m.wall ? String(m.wall) + " · " + m.walls_in_circuit + " in this circuit" : "not on a wall");
  setText("circuits", m.circuits_completed + " / " + m.circuits_planned);
  setText("depth-ref", fmt(m.depth_ref_m, 2, " m") + " (leg " + (m.depth_index + 1) + ")");
  setText("wall-distance", fmt(m.wall_distance_m, 2, " m"));
  setText("corners", m.corners_detected + " detected · " + m.corners_forced + " forced");
}

function renderSensors(data) {
  const body = $("sensors-body");
  const sensors = data.sensors || {};
  const names = Object.keys(sensors).sort();
  const rows = names.map((name) => {
    const s = sensors[name];
    const errors = ["bad_checksums", "timeouts", "reconnects", "rejected"]
      .filter((k) => s[k])
      .map((k) => k.replace("_", " ") + " " + s[k])
      .join(", ");
    return [name, s.state || "?", fmt(s.rate_hz, 1, " Hz"), fmt(s.last_age_s, 2, " s"), errors || "-"];
  });
  const key = JSON.stringify(rows);
  if (body.dataset.key === key) return;
  body.dataset.key = key;
  body.replaceChildren();
  if (!rows.length) {
    const tr = body.insertRow();
    const td = tr.insertCell();
    td.colSpan = 5;
    td.className = "muted";
    td.textContent = "no health reports yet";
    return;
  }
  for (const row of rows) {
    const tr = body.insertRow();
    row.forEach((text, i) => {
      const td = tr.insertCell();
      td.textContent = text;
      if (i === 1) td.className = "sensor-" + text;
    });
  }
}

function renderBehaviours(data) {
  const box = $("behaviours");
  const acts = (data.behaviours && data.behaviours.activations) || {};
  const names = Object.keys(acts).sort();
  if (!names.length) {
    if (!box.querySelector(".muted")) {
      box.replaceChildren();
      const d = document.createElement("div");
      d.className = "muted";
      d.textContent = "no arbiter output yet";
      box.appendChild(d);
    }
    return;
  }
  if (box.dataset.names !== names.join(",")) {
    box.dataset.names = names.join(",");
    box.replaceChildren();
    for (const name of names) {
      const row = document.createElement("div");
      row.className = "bar-row";
      row.id = "beh-" + name;
      const label = document.createElement("span");
      label.className = "bar-label";
      label.textContent = name;
      const track = document.createElement("span");
      track.className = "bar-track";
      const fill = document.createElement("span");
      fill.className = "bar-fill";
      track.appendChild(fill);
      const value = document.createElement("span");
      value.className = "bar-value";
      row.append(label, track, value);
      box.appendChild(row);
    }
  }
  for (const name of names) {
    const a = Math.max(0, Math.min(1, Number(acts[name]) || 0));
    const row = $("beh-" + name);
    row.querySelector(".bar-fill").style.width = (a * 100).toFixed(1) + "%";
    row.querySelector(".bar-value").textContent = a.toFixed(2);
  }
}

// The sector in the vehicle frame: the paper's 90° is the bow (up), 180° abeam towards the wall
// (left: a port-side wall, the clockwise circuit). Each beam is a ray to its range.
function renderSonar(data) {
  const canvas = $("sonar");
  const scan = data.sonar;
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth;
  const h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(h * dpr);
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const style = getComputedStyle(document.body);
  const ink = style.getPropertyValue("--ink").trim() || "#ddd";
  const faint = style.getPropertyValue("--faint").trim() || "#555";
  const accent = style.getPropertyValue("--accent").trim() || "#4cf";
  if (!scan || !scan.angles_deg || !scan.angles_deg.length) {
    setText("sonar-ranges", "no scan yet");
    setText("sonar-age", "");
    return;
  }
  const ranges = scan.ranges_m.map((r) => (typeof r === "number" && isFinite(r) ? r : null));
  const maxRange = Math.max(2, ...ranges.filter((r) => r !== null).map((r) => Math.ceil(r + 0.5)));
  const dirs = scan.angles_deg.map((a) => {
    const t = ((a - 90) * Math.PI) / 180;
    return [-Math.sin(t), -Math.cos(t)]; // screen x right, y down
  });
  // The sector's outer arc spans the beams plus a margin; angles are taken around the mean
  // direction so a sector across ±180° does not wrap.
  const mean = Math.atan2(
    dirs.reduce((s, d) => s + d[1], 0),
    dirs.reduce((s, d) => s + d[0], 0)
  );
  const offsets = dirs.map(([dx, dy]) => {
    let o = Math.atan2(dy, dx) - mean;
    while (o > Math.PI) o -= 2 * Math.PI;
    while (o <= -Math.PI) o += 2 * Math.PI;
    return o;
  });
  const margin = (8 * Math.PI) / 180;
  const a0 = mean + Math.min(...offsets) - margin;
  const a1 = mean + Math.max(...offsets) + margin;
  // Fit the vehicle (origin) and the outer arc into the canvas.
  let minX = 0, maxX = 0, minY = 0, maxY = 0;
  for (let i = 0; i <= 24; i++) {
    const a = a0 + ((a1 - a0) * i) / 24;
    minX = Math.min(minX, Math.cos(a) * maxRange);
    maxX = Math.max(maxX, Math.cos(a) * maxRange);
    minY = Math.min(minY, Math.sin(a) * maxRange);
    maxY = Math.max(maxY, Math.sin(a) * maxRange);
  }
  const pad = 22;
  const scale = Math.min((w - 2 * pad) / Math.max(maxX - minX, 0.5), (h - 2 * pad) / Math.max(maxY - minY, 0.5));
  const ox = pad + (-minX) * scale + ((w - 2 * pad) - (maxX - minX) * scale) / 2;
  const oy = pad + (-minY) * scale + ((h - 2 * pad) - (maxY - minY) * scale) / 2;
  ctx.lineWidth = 1;
  ctx.font = "11px system-ui, sans-serif";
  ctx.strokeStyle = faint;
  ctx.fillStyle = faint;
  ctx.beginPath();
  ctx.moveTo(ox, oy);
  ctx.arc(ox, oy, maxRange * scale, a0, a1);
  ctx.closePath();
  ctx.stroke();
  for (let r = 1; r < maxRange; r++) {
    ctx.beginPath();
    ctx.arc(ox, oy, r * scale, a0, a1);
    ctx.stroke();
  }
  ctx.fillStyle = style.getPropertyValue("--muted").trim() || "#999";
  for (let r = 1; r <= maxRange; r++) {
    const lx = ox + Math.cos(a1) * r * scale;
    const ly = oy + Math.sin(a1) * r * scale;
    ctx.fillText(r + " m", lx - 10, ly + (Math.sin(a1) >= 0 ? 14 : -4));
  }
  dirs.forEach(([dx, dy], i) => {
    const r = ranges[i];
    ctx.lineWidth = 1;
    ctx.setLineDash([4, 4]);
    ctx.strokeStyle = r === null ? ink : faint;
    ctx.beginPath();
    ctx.moveTo(ox, oy);
    ctx.lineTo(ox + dx * maxRange * scale, oy + dy * maxRange * scale);
    ctx.stroke();
    ctx.setLineDash([]);
    const label = (text, x, y) => {
      const width = ctx.measureText(text).width;
      ctx.fillText(text, dx < 0 ? x - width - 8 : x + 8, y - 4);
    };
    if (r === null) {
      ctx.fillStyle = ink;
      label("no return", ox + dx * maxRange * scale, oy + dy * maxRange * scale);
      return;
    }
    const x = ox + dx * r * scale;
    const y = oy + dy * r * scale;
    ctx.strokeStyle = accent;
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.moveTo(ox, oy);
    ctx.lineTo(x, y);
    ctx.stroke();
    ctx.fillStyle = accent;
    ctx.beginPath();
    ctx.arc(x, y, 4, 0, 2 * Math.PI);
    ctx.fill();
    ctx.fillStyle = ink;
    label(r.toFixed(2) + " m", x, y);
  });
  // The vehicle, bow up.
  ctx.fillStyle = ink;
  ctx.beginPath();
  ctx.moveTo(ox, oy - 9);
  ctx.lineTo(ox - 6, oy + 7);
  ctx.lineTo(ox + 6, oy + 7);
  ctx.closePath();
  ctx.fill();
  setText(
    "sonar-ranges",
    scan.angles_deg.map((a, i) => a.toFixed(0) + "°: " + (ranges[i] === null ? "no return" : ranges[i].toFixed(2) + " m")).join(" · ")
  );
  setText("sonar-age", scan.age_s === null || scan.age_s === undefined ? "" : fmt(scan.age_s, 1, " s ago"));
}

function render(data) {
  latest = data;
  renderLifecycle(data);
  renderVehicle(data);
  renderMission(data);
  renderSensors(data);
  renderBehaviours(data);
  renderSonar(data);
  $("token-open").hidden = !(data.console && data.console.auth === "token");
}

function showAnswer(answer) {
  const el = $("last-answer");
  if (!answer || !answer.command) return;
  const reasons = (answer.reasons || []).join("; ");
  el.textContent =
    answer.command.toUpperCase() +
    (answer.accepted ? " accepted" : " refused") +
    (answer.state ? " → " + answer.state : "") +
    (reasons ? " (" + reasons + ")" : "") +
    (answer.who ? " · " + answer.who : "");
  el.className = answer.accepted ? "ok" : "bad";
}

// -- commands -----------------------------------------------------------------------------------
async function send(command) {
  const headers = { Accept: "application/json" };
  const token = storedToken();
  if (token) headers.Authorization = "Bearer " + token;
  let response;
  try {
    response = await fetch("api/mission/" + encodeURIComponent(command), { method: "POST", headers });
  } catch (e) {
    showAnswer({ command, accepted: false, reasons: ["no answer: " + e] });
    return;
  }
  let body = {};
  try {
    body = await response.json();
  } catch (e) {
    body = {};
  }
  if (response.status === 401) {
    showTokenPanel(token ? "The saved token was refused. Paste the right one." : "Commands need the console's token.");
    showAnswer({ command, accepted: false, reasons: [body.error || "not authorised"] });
    return;
  }
  if (response.status === 403 || response.status === 404 || response.status >= 500) {
    showAnswer({ command, accepted: false, reasons: [body.error || "HTTP " + response.status] });
    return;
  }
  showAnswer(body);
}

function ask(command) {
  if (command !== "start") {
    send(command);
    return;
  }
  const dialog = $("confirm");
  dialog.returnValue = "";
  dialog.showModal();
}

function showTokenPanel(message) {
  $("token-panel").hidden = false;
  setText("token-msg", message || "");
  $("token-input").focus();
}

function setupToken() {
  $("token-open").addEventListener("click", () => showTokenPanel(storedToken() ? "A token is saved in this browser." : ""));
  $("token-save").addEventListener("click", () => {
    const value = $("token-input").value.trim();
    if (!value) {
      setText("token-msg", "Paste the token first.");
      return;
    }
    try {
      localStorage.setItem(TOKEN_KEY, value);
    } catch (e) {
      setText("token-msg", "This browser would not store it: " + e);
      return;
    }
    $("token-input").value = "";
    setText("token-msg", "Saved in this browser. Press the command again.");
    $("token-panel").hidden = true;
  });
  $("token-clear").addEventListener("click", () => {
    try {
      localStorage.removeItem(TOKEN_KEY);
    } catch (e) {
      /* nothing stored */
    }
    setText("token-msg", "Forgotten.");
  });
}

// -- live updates -------------------------------------------------------------------------------
function setLive(up) {
  live = up;
  const el = $("conn");
  el.textContent = up ? "live" : "reconnecting…";
  el.className = "conn " + (up ? "conn-up" : "conn-down");
}

function connect() {
  const events = new EventSource("api/events");
  events.addEventListener("open", () => setLive(true));
  events.addEventListener("error", () => setLive(false)); // EventSource retries by itself
  events.addEventListener("status", (e) => {
    setLive(true);
    render(JSON.parse(e.data));
  });
  events.addEventListener("command", (e) => showAnswer(JSON.parse(e.data)));
}

async function firstStatus() {
  try {
    const response = await fetch("api/status", { headers: { Accept: "application/json" } });
    if (response.ok && !latest) render(await response.json());
  } catch (e) {
    setLive(false);
  }
}

function setup() {
  for (const command of COMMANDS) {
    $("btn-" + command).addEventListener("click", () => ask(command));
  }
  $("confirm").addEventListener("close", () => {
    if ($("confirm").returnValue === "yes") send("start");
  });
  setupToken();
  window.addEventListener("resize", () => latest && renderSonar(latest));
  firstStatus();
  connect();
}

document.addEventListener("DOMContentLoaded", setup);
