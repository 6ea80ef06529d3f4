// clusterspace operator console: draws the state the server pushes (10 Hz) and sends control messages, each
// carrying the console token. Without the token the page only watches. No libraries, no network but this server.
"use strict";

const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
  "#17becf", "#aec7e8", "#ffbb78", "#98df8a"];
const TRAIL_POINTS = 600;
const PILOT_PERIOD_MS = 100;
const DEADZONE = 0.15;

const el = (id) => document.getElementById(id);
const page = {
  ws: null, token: "", authorized: false, controls: false, state: null, trails: [], targetTrail: [],
  piloting: false, keys: new Set(), view: { cx: 0, cy: 0, scale: 60 }, lastPilotSent: 0,
};

function tokenFromUrl() {
  const m = /(?:^|[#&])token=([^&]+)/.exec(window.location.hash);
  if (m) {
    sessionStorage.setItem("clusterspace-token", decodeURIComponent(m[1]));
    history.replaceState(null, "", window.location.pathname);  // the token leaves the address bar
  }
  return sessionStorage.getItem("clusterspace-token") || "";
}

function send(obj) {
  if (page.ws && page.ws.readyState === WebSocket.OPEN) page.ws.send(JSON.stringify(obj));
}

function control(command, extra) {
  send(Object.assign({ type: "control", token: page.token, command: command }, extra || {}));
}

function connect() {
  const ws = new WebSocket(`ws://${window.location.host}/ws`);
  page.ws = ws;
  ws.onopen = () => {
    setBadge("conn", "connected", "ok");
    if (page.token) send({ type: "auth", token: page.token });
  };
  ws.onclose = () => {
    setBadge("conn", "disconnected", "off");
    page.authorized = false;
    updateControls();
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "hello") {
      page.controls = msg.controls;
      el("title").textContent = msg.title;
      document.title = msg.title;
    } else if (msg.type === "auth") {
      page.authorized = msg.ok;
      if (!msg.ok) el("result").textContent = "token refused: view only";
      updateControls();
    } else if (msg.type === "result") {
      el("result").textContent = msg.ok ? `${msg.command}: done` : `refused: ${msg.error}`;
    } else if (msg.type === "state") {
      onState(msg);
    }
  };
}

function setBadge(id, text, kind) {
  const b = el(id);
  b.textContent = text;
  b.className = "badge " + (kind || "");
}

function updateControls() {
  const on = page.controls && page.authorized;
  const stopped = page.state && page.state.estopped;
  for (const id of ["estop", "pause", "resume", "missions", "switch", "pilot"]) el(id).disabled = !on;
  if (on && stopped) for (const id of ["estop", "pause", "missions", "switch", "pilot"]) el(id).disabled = true;
  el("resume").textContent = stopped ? "Re-arm and restart" : "Resume";
  setBadge("mode", !page.controls ? "view only (no controls here)" : on ? "controls unlocked" : "view only",
    on ? "ok" : "off");
  el("tokenrow").style.display = page.controls && !on ? "flex" : "none";
  el("controls").style.display = page.controls ? "" : "none";  // a view-only console (the HIL's) has none
  if (!on && page.piloting) setPiloting(false);
}

function onState(msg) {
  // The server leaves out what did not change since its last state (the missions, the obstacles, the events).
  const first = page.state === null;
  const s = first ? msg : Object.assign({}, page.state, msg);
  page.state = s;
  el("clock").textContent = `t ${s.t_s.toFixed(1)} s`;
  const phase = s.estopped ? "E-STOPPED" : s.phase + (s.source === "pilot" ? " (piloted)" : "");
  setBadge("phase", phase, s.estopped ? "stop" : s.phase === "tracking" ? "ok" : "warn");
  while (page.trails.length < s.robots.length) page.trails.push([]);
  s.robots.forEach((r, i) => { if (r.x !== null) pushTrail(page.trails[i], r.x, r.y); });
  if (s.target) pushTrail(page.targetTrail, s.target.x, s.target.y);
  const sel = el("missions");
  if (first || "missions" in msg) {
    sel.innerHTML = "";
    for (const name of s.missions) sel.add(new Option(name, name));
  }
  if (document.activeElement !== sel) sel.value = s.mission;
  updateControls();
  renderTables(s, first || "events" in msg);
}

function pushTrail(trail, x, y) {
  const last = trail[trail.length - 1];
  if (!last || Math.hypot(last[0] - x, last[1] - y) > 0.02) trail.push([x, y]);
  if (trail.length > TRAIL_POINTS) trail.shift();
}

function fmt(v, d) { return v === null || v === undefined ? "-" : Number(v).toFixed(d === undefined ? 3 : d); }

function renderTables(s, events) {
  const e = s.errors || {};
  el("cluster").innerHTML = [
    ["mission", `${s.mission} (${s.source})`], ["phase", s.phase + (s.fault ? ` — ${s.fault}` : "")],
    ["tracking error", `${fmt(s.tracking_error_m)} m`],
    ["error xc / yc", `${fmt(e.xc)} / ${fmt(e.yc)} m`], ["error p / q", `${fmt(e.p)} / ${fmt(e.q)} m`],
    ["error thc / beta", `${fmt(e.thc)} / ${fmt(e.beta)} rad`],
  ].map(([k, v]) => `<tr><th>${k}</th><td>${escapeHtml(v)}</td></tr>`).join("");
  el("robots").tBodies[0].innerHTML = s.robots.map((r) =>
    `<tr><td>${r.id}</td>` +
    `<td class="${r.alive ? "good" : "bad"}">${r.alive ? "ok" : "SILENT"}</td>` +
    `<td class="${r.armed ? "good" : ""}">${r.armed ? "armed" : "disarmed"}</td>` +
    `<td class="${r.failsafe ? "bad" : ""}">${r.failsafe ? "FAILSAFE" : "-"}</td>` +
    `<td>${fmt(r.rate_hz, 1)}</td><td>${r.rejected}</td></tr>`).join("");
  Array.from(el("robots").tBodies[0].rows).forEach((row, i) => { row.cells[0].style.color = PALETTE[i % PALETTE.length]; });
  if (events) el("events").innerHTML = (s.events || []).map(([t, text]) =>
    `<li>${fmt(t, 1)} s: ${escapeHtml(text)}</li>`).join("");
}

function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

// -- the map -----------------------------------------------------------------------------------------------------
function fitView(s, canvas) {
  const xs = [], ys = [];
  const add = (x, y, r) => { if (x !== null && Number.isFinite(x)) { xs.push(x - r, x + r); ys.push(y - r, y + r); } };
  s.robots.forEach((r) => add(r.x, r.y, 0.5));
  if (s.target) add(s.target.x, s.target.y, s.target.R);
  (s.obstacles || []).forEach((o) => add(o.x, o.y, o.R));
  (s.desired || []).forEach((p) => add(p[0], p[1], 0.3));
  if (!xs.length) return;
  const minX = Math.min(...xs), maxX = Math.max(...xs), minY = Math.min(...ys), maxY = Math.max(...ys);
  const scale = Math.min(canvas.width / Math.max(maxX - minX + 2, 4), canvas.height / Math.max(maxY - minY + 2, 4));
  const v = page.view, k = 0.1;  // ease the view so it does not jump
  v.scale += (Math.min(scale, 120) - v.scale) * k;
  v.cx += ((minX + maxX) / 2 - v.cx) * k;
  v.cy += ((minY + maxY) / 2 - v.cy) * k;
}

function draw() {
  const canvas = el("map"), g = canvas.getContext("2d"), s = page.state;
  g.clearRect(0, 0, canvas.width, canvas.height);
  if (s) {
    fitView(s, canvas);
    const v = page.view;
    const X = (x) => canvas.width / 2 + (x - v.cx) * v.scale;
    const Y = (y) => canvas.height / 2 - (y - v.cy) * v.scale;
    grid(g, canvas, X, Y, v);
    const circle = (x, y, r, stroke, width, fill, dash) => {
      g.beginPath(); g.arc(X(x), Y(y), r * v.scale, 0, 2 * Math.PI);
      g.setLineDash(dash || []);
      if (fill) { g.fillStyle = fill; g.fill(); }
      if (stroke) { g.strokeStyle = stroke; g.lineWidth = width; g.stroke(); }
      g.setLineDash([]);
    };
    const polyline = (pts, stroke, width, close, dash) => {
      if (pts.length < 2) return;
      g.beginPath(); g.moveTo(X(pts[0][0]), Y(pts[0][1]));
      for (const p of pts.slice(1)) g.lineTo(X(p[0]), Y(p[1]));
      if (close) g.closePath();
      g.setLineDash(dash || []); g.strokeStyle = stroke; g.lineWidth = width; g.stroke(); g.setLineDash([]);
    };
    for (const o of s.obstacles || []) {
      if (o.body > 0) circle(o.x, o.y, o.body, null, 0, "#59616d");
      circle(o.x, o.y, o.r, "#e0403a", 2); circle(o.x, o.y, o.R, "#e8c020", 1, null, [6, 4]);
    }
    polyline(page.targetTrail, "rgba(240,90,30,0.6)", 1.5);
    page.trails.forEach((t, i) => polyline(t, PALETTE[i % PALETTE.length] + "aa", 1.5));
    if (s.target) {
      circle(s.target.x, s.target.y, Math.max(s.target.body, 0.12), null, 0, "#f05a1e");
      circle(s.target.x, s.target.y, s.target.r, "#e0403a", 2); circle(s.target.x, s.target.y, s.target.R, "#e8c020", 1, null, [6, 4]);
    }
    if (s.desired) {
      polyline(s.desired, "#20c050", 2, true, [8, 5]);
      s.desired.forEach((p) => circle(p[0], p[1], 0.06, null, 0, "#20c050"));
    }
    const located = s.robots.filter((r) => r.x !== null);
    if (located.length >= 3) polyline(located.map((r) => [r.x, r.y]), "rgba(180,180,190,0.5)", 1, true);
    if (s.cluster) {
      const [xc, yc, thc] = s.cluster;
      circle(xc, yc, 0.07, null, 0, "#30e0e0");
      polyline([[xc, yc], [xc + 0.6 * Math.sin(thc), yc + 0.6 * Math.cos(thc)]], "#30e0e0", 2.5);
    }
    const body = s.body_radius_m || 0.25;
    s.robots.forEach((r, i) => {
      if (r.x === null) return;
      const color = (!r.alive || r.failsafe) ? "#e02020" : PALETTE[i % PALETTE.length];
      circle(r.x, r.y, body, "#ffffff", r.armed ? 2 : 1, color + "cc", r.armed ? [] : [3, 3]);
      polyline([[r.x, r.y], [r.x + body * 1.4 * Math.cos(r.th), r.y + body * 1.4 * Math.sin(r.th)]], "#ffffff", 2);
      g.fillStyle = "#ffffff"; g.font = "bold 13px system-ui"; g.textAlign = "center";
      g.fillText(String(r.id), X(r.x), Y(r.y) - body * v.scale - 4);
    });
    if (s.estopped) {
      g.fillStyle = "rgba(176,24,24,0.85)"; g.fillRect(0, 0, canvas.width, 34);
      g.fillStyle = "#fff"; g.font = "bold 18px system-ui"; g.textAlign = "center";
      g.fillText("E-STOPPED: every robot commanded to zero and disarmed", canvas.width / 2, 23);
    }
  }
  pollPilot();
  requestAnimationFrame(draw);
}

function grid(g, canvas, X, Y, v) {
  const step = v.scale > 40 ? 1 : 2;
  const x0 = Math.floor(v.cx - canvas.width / 2 / v.scale), x1 = Math.ceil(v.cx + canvas.width / 2 / v.scale);
  const y0 = Math.floor(v.cy - canvas.height / 2 / v.scale), y1 = Math.ceil(v.cy + canvas.height / 2 / v.scale);
  g.lineWidth = 1;
  for (let x = Math.floor(x0 / step) * step; x <= x1; x += step) {
    g.strokeStyle = x === 0 ? "#3a4250" : "#1e232b"; g.beginPath(); g.moveTo(X(x), 0); g.lineTo(X(x), canvas.height); g.stroke();
  }
  for (let y = Math.floor(y0 / step) * step; y <= y1; y += step) {
    g.strokeStyle = y === 0 ? "#3a4250" : "#1e232b"; g.beginPath(); g.moveTo(0, Y(y)); g.lineTo(canvas.width, Y(y)); g.stroke();
  }
  g.fillStyle = "#5c6675"; g.font = "11px system-ui"; g.textAlign = "left";
  g.fillText(`grid ${step} m, north up`, 8, canvas.height - 8);
}

// -- piloting ----------------------------------------------------------------------------------------------------
const KEY_AXES = {
  ArrowUp: [1, 1], KeyW: [1, 1], ArrowDown: [1, -1], KeyS: [1, -1], ArrowLeft: [0, -1], KeyA: [0, -1],
  ArrowRight: [0, 1], KeyD: [0, 1], KeyQ: [2, -1], KeyE: [2, 1], KeyR: [3, 1], KeyF: [3, -1], KeyT: [4, 1], KeyG: [4, -1],
};

function axesNow() {
  const axes = [0, 0, 0, 0, 0];
  for (const code of page.keys) { const a = KEY_AXES[code]; if (a) axes[a[0]] += a[1]; }
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  for (const pad of pads) {
    if (!pad) continue;
    const dz = (v) => (Math.abs(v) < DEADZONE ? 0 : v);
    axes[0] += dz(pad.axes[0] || 0); axes[1] -= dz(pad.axes[1] || 0);
    axes[2] += dz(pad.axes[2] || 0); axes[3] -= dz(pad.axes[3] || 0);
    const lt = pad.buttons[6] ? pad.buttons[6].value : 0, rt = pad.buttons[7] ? pad.buttons[7].value : 0;
    axes[4] += dz(rt) - dz(lt);
    if (pad.buttons[1] && pad.buttons[1].pressed && page.authorized) control("estop");
  }
  return axes.map((a) => Math.max(-1, Math.min(1, a)));
}

function pollPilot() {
  if (!page.piloting) return;
  const now = performance.now();
  if (now - page.lastPilotSent < PILOT_PERIOD_MS) return;
  page.lastPilotSent = now;
  const axes = axesNow();
  el("pilotaxes").textContent = axes.map((a) => a.toFixed(2)).join(" ");
  control("pilot", { axes: axes });
}

function setPiloting(on) {
  page.piloting = on;
  el("pilot").classList.toggle("active", on);
  el("pilot").textContent = on ? "Stop piloting" : "Pilot";
  if (!on) { control("pilot_end"); el("pilotaxes").textContent = "-"; page.keys.clear(); }
}

function init() {
  page.token = tokenFromUrl();
  el("estop").onclick = () => control("estop");
  el("pause").onclick = () => control("pause");
  el("resume").onclick = () => control("resume");
  el("switch").onclick = () => control("mission", { name: el("missions").value });
  el("pilot").onclick = () => setPiloting(!page.piloting);
  el("usetoken").onclick = () => {
    page.token = el("token").value.trim();
    sessionStorage.setItem("clusterspace-token", page.token);
    el("token").value = "";
    send({ type: "auth", token: page.token });
  };
  window.addEventListener("keydown", (ev) => {
    if (ev.target.tagName === "INPUT" || ev.target.tagName === "SELECT") return;
    if (ev.code === "Space" && page.authorized) { control("estop"); ev.preventDefault(); return; }
    if (page.piloting && KEY_AXES[ev.code]) { page.keys.add(ev.code); ev.preventDefault(); }
  });
  window.addEventListener("keyup", (ev) => page.keys.delete(ev.code));
  window.addEventListener("blur", () => page.keys.clear());
  updateControls();
  connect();
  requestAnimationFrame(draw);
}

document.addEventListener("DOMContentLoaded", init);
