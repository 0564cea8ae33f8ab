// tsnav's page: the live dashboard (settings.mode "live", fed by /stream) and the static viewer
// ("static", the run's data embedded). Both draw the same episode snapshots (services/dashboard/episode.py).
"use strict";
const SETTINGS = JSON.parse(document.getElementById("settings").textContent);
const DATA = JSON.parse(document.getElementById("data").textContent);
const STRIP = { view: 160, gap: 2, views: 12 };  // tsnav.world.topdown.strip_jpeg's layout
const COLOURS = ["#2466c2", "#d35400", "#8e44ad", "#16a085", "#c0392b", "#2c3e50", "#b9770e", "#27ae60"];
const MARKS = { backtrack: ["#c0392b", "backtrack"], look_around: ["#8e44ad", "look-around"], stay: ["#b9770e", "stay"] };

const state = { episodes: {}, listing: [], maps: {}, health: [], progress: null, selected: null,
                follow: true, filter: "all", step: {}, namespace: "", connected: false };

function esc(text) {
  return String(text ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}
function fill(template, values) {
  return template.replace(/\{(\w+)\}/g, (_, k) => encodeURIComponent(values[k] ?? ""));
}
function pct(v) { return v === null || v === undefined ? "–" : (100 * v).toFixed(1); }

// ---------------------------------------------------------------------------------------------- header
function drawHealth() {
  const el = document.getElementById("health");
  if (SETTINGS.mode !== "live") { el.innerHTML = ""; return; }
  const others = state.health.filter((h) => h.service !== "dashboard");
  if (!state.connected) { el.innerHTML = '<span class="waiting">connecting to the dashboard…</span>'; return; }
  if (!others.length) {
    el.innerHTML = `<span class="waiting" id="no-system">No tsnav service is live on namespace ${esc(state.namespace)} yet: waiting (start one with <code>tsnav up</code>).</span>`;
    return;
  }
  const count = {};
  for (const h of others) count[h.service] = (count[h.service] || 0) + 1;
  el.innerHTML = Object.entries(count).map(([s, n]) =>
    `<span class="pill up" title="${esc(others.filter((h) => h.service === s).map((h) => h.instance + " on " + h.host).join(", "))}">${esc(s)}${n > 1 ? " ×" + n : ""}</span>`).join("");
}

function drawProgress() {
  const el = document.getElementById("progress");
  const p = state.progress;
  if (!p) { el.innerHTML = ""; return; }
  el.innerHTML = `<b>${esc(p.split || "evaluation")}</b> ${esc(p.done)}/${esc(p.total)} · SR ${esc(pct(p.SR))} · SPL ${esc(pct(p.SPL))} · errors ${esc(p.errors)}`;
}

// ---------------------------------------------------------------------------------------------- list
function listing() {
  if (SETTINGS.mode === "live") return state.listing;
  return DATA.episodes.map((e) => ({ episode_id: e.episode_id, status: e.status, worker: null }));
}

function drawList() {
  const filters = document.getElementById("filters");
  if (SETTINGS.mode !== "live") {
    const kinds = ["all", "success", "failure", "error"];
    filters.innerHTML = kinds.map((k) => `<button data-filter="${k}" class="${state.filter === k ? "on" : ""}">${k}</button>`).join("");
    filters.querySelectorAll("button").forEach((b) => b.onclick = () => { state.filter = b.dataset.filter; drawAll(); });
    document.getElementById("follow-box").style.display = "none";
  }
  const items = listing().filter((e) => state.filter === "all" || e.status === state.filter);
  const list = document.getElementById("episodes");
  list.innerHTML = items.map((e) =>
    `<li data-episode="${esc(e.episode_id)}" class="${e.episode_id === state.selected ? "selected" : ""}">
       <span>${esc(e.episode_id)}</span><span class="badge ${esc(e.status)}">${esc(e.status)}</span></li>`).join("");
  list.querySelectorAll("li").forEach((li) => li.onclick = () => {
    state.selected = li.dataset.episode; state.follow = false;
    document.getElementById("follow").checked = false; drawAll();
  });
}

// ---------------------------------------------------------------------------------------------- episode
function snapshotOf(id) {
  if (SETTINGS.mode === "live") return state.episodes[id];
  const ep = DATA.episodes.find((e) => e.episode_id === id);
  if (!ep) return null;
  const k = Math.min(state.step[id] ?? ep.steps.length - 1, ep.steps.length - 1);
  return ep.steps[k];
}

function frameUrl(snap) {
  if (snap.frame === null || snap.frame === undefined) return null;
  if (SETTINGS.mode === "live") return snap.picture ? fill(SETTINGS.frame, { episode: snap.episode_id, picture: snap.picture }) : null;
  return DATA.views ? fill(SETTINGS.frame, { episode: snap.episode_id, frame: snap.frame }).replace(/%2F/g, "/") : null;
}

function drawStrip(snap) {
  const url = frameUrl(snap);
  const chosen = snap.decision ? snap.decision.choice : null;
  const width = STRIP.views * STRIP.view + (STRIP.views - 1) * STRIP.gap;
  const placed = (snap.candidates || []).map((c) => ({ c, left: (100 * (c.slot * (STRIP.view + STRIP.gap) + c.across * STRIP.view)) / width }))
    .sort((a, b) => a.left - b.left);
  placed.forEach((p, i) => { p.row = i && p.left - placed[i - 1].left < 2 ? placed[i - 1].row + 1 : 0; });  // same way: labels stacked
  const markers = placed.map(({ c, left, row }) =>
    `<div class="marker ${c.index === chosen ? "chosen" : ""}" style="left:${Number(left).toFixed(2)}%"><span style="top:${4 + 22 * row}px">${esc(c.index)}</span></div>`).join("");
  const picture = url
    ? `<img class="frame" alt="the 12-view panorama, view 0 (straight ahead) in the middle" src="${esc(url)}">`
    : `<div class="missing">${SETTINGS.mode === "live" ? "no panorama yet" : "no panorama pictures in this run (tsnav eval --views keeps them)"}</div>`;
  return `<h2>Panorama <span class="dim">(candidates numbered; the chosen one in yellow)</span></h2>
          <div class="strip" id="strip">${picture}${url ? markers : ""}</div>`;
}

function drawCandidates(snap) {
  const url = frameUrl(snap);
  const chosen = snap.decision ? snap.decision.choice : null;
  const width = STRIP.views * STRIP.view + (STRIP.views - 1) * STRIP.gap;
  const cards = (snap.candidates || []).map((c) => {
    const pos = (100 * c.slot * (STRIP.view + STRIP.gap)) / (width - STRIP.view);
    const view = url ? `<div class="view" style="background-image:url(&quot;${esc(url)}&quot;);background-size:${(100 * width / STRIP.view).toFixed(1)}% 100%;background-position:${pos.toFixed(3)}% 0"></div>` : "";
    return `<div class="cand ${c.index === chosen ? "chosen" : ""}" data-index="${esc(c.index)}">${view}
      <b>${esc(c.index)}</b> · ${esc(c.heading_word || "")} · ${c.distance === null ? "?" : Number(c.distance).toFixed(2)} m<br>${esc(c.description || "(no description)")}</div>`;
  }).join("");
  return `<h2>Candidates <span class="dim">(the view nearest each, and what the describer said)</span></h2><div class="cands" id="candidates">${cards || '<span class="dim">none yet</span>'}</div>`;
}

function px(frame, x, y) {
  return [(x - frame.x0 + frame.margin) * frame.ppm, (frame.y1 - y + frame.margin) * frame.ppm];
}

function drawMap(snap) {
  const frame = snap.scene === null || snap.scene === undefined ? null : state.maps[String(snap.scene)];
  if (!frame) return `<h2>Map</h2><div class="box dim" id="map">no map of house ${esc(snap.scene ?? "?")} here yet</div>`;
  const parts = [];
  const path = snap.path || [];
  for (let i = 1; i < path.length; i++) {  // one segment per step, coloured by its sub-goal
    const [a, b] = [px(frame, path[i - 1][0], path[i - 1][1]), px(frame, path[i][0], path[i][1])];
    parts.push(`<line x1="${a[0]}" y1="${a[1]}" x2="${b[0]}" y2="${b[1]}" stroke="${COLOURS[path[i][2] % COLOURS.length]}" stroke-width="4" stroke-linecap="round"/>`);
  }
  if (snap.outcome && snap.outcome.reference_path) {
    const ref = snap.outcome.reference_path.map((p) => px(frame, p[0], p[1]).join(",")).join(" ");
    parts.unshift(`<polyline class="reference" points="${ref}" fill="none" stroke="#1f8a4c" stroke-width="3" stroke-dasharray="8 6" opacity=".8"/>`);
    const [gx, gy] = px(frame, ...snap.outcome.goal);
    parts.push(`<circle class="goal" cx="${gx}" cy="${gy}" r="${3 * frame.ppm}" fill="rgba(31,138,76,.12)" stroke="#1f8a4c" stroke-width="2"/>`);
  }
  if (path.length) {
    const [sx, sy] = px(frame, path[0][0], path[0][1]);
    parts.push(`<rect x="${sx - 6}" y="${sy - 6}" width="12" height="12" fill="#fff" stroke="#000" stroke-width="2"/>`);
  }
  for (const m of snap.marks || []) {
    const [u, v] = px(frame, m.x, m.y);
    const [colour, label] = MARKS[m.kind] || ["#000", m.kind];
    parts.push(`<circle class="mark ${esc(m.kind)}" cx="${u}" cy="${v}" r="9" fill="none" stroke="${colour}" stroke-width="3"><title>${esc(label)}</title></circle>`);
  }
  if (snap.pose) {
    const [u, v] = px(frame, snap.pose.x, snap.pose.y);
    const [du, dv] = [Math.cos(snap.pose.heading) * 18, -Math.sin(snap.pose.heading) * 18];
    parts.push(`<circle class="agent" cx="${u}" cy="${v}" r="7" fill="#e74c3c"/><line x1="${u}" y1="${v}" x2="${u + du}" y2="${v + dv}" stroke="#e74c3c" stroke-width="3"/>`);
  }
  const mapUrl = fill(SETTINGS.map, { scene: snap.scene });
  const legend = Object.values(MARKS).map(([c, l]) => `<span style="color:${c}">◯ ${l}</span>`).join(" · ");
  return `<h2>Map <span class="dim">(path coloured by sub-goal; □ start)</span></h2>
    <div class="map" id="map"><img alt="top-down map of the house" src="${esc(mapUrl)}">
    <svg viewBox="0 0 ${frame.width} ${frame.height}" preserveAspectRatio="none">${parts.join("")}</svg></div>
    <div class="legend">${legend}${snap.outcome ? ' · <span style="color:#1f8a4c">- - reference path, ◯ 3 m around the goal</span>' : " · the reference path and goal appear once the episode has ended"}</div>`;
}

function drawPlan(snap) {
  const items = (snap.plan || []).map((s, i) => {
    const mark = s.state === "done" ? "✓" : s.state === "active" ? "▶" : "·";
    const lm = s.landmarks && s.landmarks.length ? ` <span class="dim">(${esc(s.landmarks.join(", "))})</span>` : "";
    return `<li class="${s.state}" data-state="${s.state}">${mark} ${i + 1}. ${esc(s.text)}${lm}</li>`;
  }).join("");
  const d = snap.decision;
  const latest = d
    ? `<div class="box" id="decision"><b>Look now</b> on sub-goal ${esc(d.sub_goal + 1)}: ${d.choice === -1 ? "stays" : "candidate " + esc(d.choice)}
         · landmark ${d.distance_m === null || d.distance_m === undefined ? "?" : Number(d.distance_m).toFixed(1) + " m"} · ${d.complete ? "complete" : "not complete"}<br>
         <span>${esc(d.thought)}</span></div>`
    : `<div class="box dim" id="decision">no decision on this view yet</div>`;
  return `<h2>Plan <span class="dim">(look forward)</span></h2><ol class="plan" id="plan" style="list-style:none;padding-left:0">${items || '<li class="dim">no plan yet</li>'}</ol>${latest}`;
}

function drawVerdicts(snap) {
  const items = (snap.verdicts || []).map((v) => v.escalation
    ? `<li class="dim">${esc(v.escalation)}</li>`
    : `<li data-decision="${esc(v.decision)}"><b>${esc(v.applied)}</b>${v.applied !== v.decision ? ` <span class="dim">(the judge said ${esc(v.decision)})</span>` : ""}
         · sub-goal ${esc(v.sub_goal + 1)} · confidence ${esc(v.confidence)}<br><span class="dim">${esc(v.reasoning)}</span></li>`).join("");
  return `<h2>Look backward <span class="dim">(the judge's verdicts, in order)</span></h2><ol class="verdicts" id="verdicts">${items || '<li class="dim">none yet</li>'}</ol>`;
}

function drawOutcome(snap) {
  const parts = [];
  if (snap.result) parts.push(`ended: ${esc(snap.result.end)} after ${esc(snap.result.decisions)} decisions`);
  const m = snap.outcome && snap.outcome.metrics;
  if (m) parts.push(`SR ${pct(m.SR)} · SPL ${pct(m.SPL)} · nDTW ${pct(m.nDTW)} · NE ${Number(m.NE).toFixed(2)} m · TL ${Number(m.TL).toFixed(2)} m`);
  if (snap.outcome && snap.outcome.error) parts.push(`<span class="note">${esc(snap.outcome.error)}</span>`);
  return parts.length ? `<div class="box" id="outcome">${parts.join("<br>")}</div>` : "";
}

function drawStepper(id) {
  if (SETTINGS.mode === "live") return "";
  const ep = DATA.episodes.find((e) => e.episode_id === id);
  const n = ep.steps.length;
  const k = Math.min(state.step[id] ?? n - 1, n - 1);
  const label = k === 0 ? "the plan" : k === n - 1 ? "the end" : `decision ${k} of ${n - 2}`;
  return `<div class="stepper"><button id="prev">◀</button><input id="step" type="range" min="0" max="${n - 1}" value="${k}">
          <button id="next">▶</button><span id="step-label">${label}</span></div>`;
}

function drawEpisode() {
  const el = document.getElementById("episode");
  const id = state.selected;
  const snap = id && snapshotOf(id);
  if (!snap) {
    el.innerHTML = `<p class="waiting" id="waiting">${SETTINGS.mode === "live" ? "Waiting for an episode: run one with <code>tsnav nav</code> or <code>tsnav eval</code>." : "No episode matches."}</p>`;
    return;
  }
  const stored = SETTINGS.mode === "live" ? null : DATA.episodes.find((e) => e.episode_id === id);
  const notes = [...(snap.notes || []), ...((stored && stored.notes) || [])];
  const status = stored ? stored.status : snap.status;  // a step of a stored run: the episode's outcome
  el.innerHTML = `${drawStepper(id)}
    <div><b>${esc(snap.episode_id)}</b> <span class="badge ${esc(status)}" id="status">${esc(status)}</span>
      <span class="dim">house ${esc(snap.scene)}${snap.worker !== null && snap.worker !== undefined ? " · sim worker " + esc(snap.worker) : ""} · ${esc(snap.decisions)} decisions</span></div>
    <div class="instruction" id="instruction">“${esc(snap.instruction)}”</div>
    ${notes.map((n) => `<div class="note">${esc(n)}</div>`).join("")}
    ${drawOutcome(snap)}${drawStrip(snap)}${drawCandidates(snap)}
    <div class="cols"><div>${drawMap(snap)}</div><div>${drawPlan(snap)}${drawVerdicts(snap)}</div></div>`;
  for (const img of el.querySelectorAll("img.frame")) {  // a picture gone from the folder: say which
    img.addEventListener("error", () => {
      const note = document.createElement("div");
      note.className = "missing";
      note.textContent = `panorama missing: ${img.getAttribute("src")}`;
      img.replaceWith(note);
    });
  }
  if (SETTINGS.mode !== "live") {
    const set = (k) => { state.step[id] = Math.max(0, Math.min(k, DATA.episodes.find((e) => e.episode_id === id).steps.length - 1)); drawEpisode(); };
    const k = Number(document.getElementById("step").value);
    document.getElementById("step").oninput = (e) => set(Number(e.target.value));
    document.getElementById("prev").onclick = () => set(k - 1);
    document.getElementById("next").onclick = () => set(k + 1);
  }
}

// ---------------------------------------------------------------------------------------------- run (static)
function drawRun() {
  const el = document.getElementById("run");
  if (SETTINGS.mode === "live" || !DATA) { el.innerHTML = ""; return; }
  const s = DATA.stats || {};
  const cells = ["episodes", "errors", "TL", "NE", "nDTW", "OSR", "SR", "SPL"];
  const value = (k) => (["nDTW", "OSR", "SR", "SPL"].includes(k) ? pct(s[k]) : k === "TL" || k === "NE" ? (s[k] ?? 0).toFixed(2) : s[k] ?? "–");
  el.innerHTML = `<h2>${esc(DATA.title)}</h2>
    <table class="results" id="results"><tr>${cells.map((k) => `<th>${k}</th>`).join("")}</tr><tr>${cells.map((k) => `<td>${value(k)}</td>`).join("")}</tr></table>
    ${(DATA.notes || []).map((n) => `<div class="note">${esc(n)}</div>`).join("")}`;
}

function drawAll() {
  document.getElementById("title").textContent = SETTINGS.title || "tsnav";
  document.title = SETTINGS.title || "tsnav";
  if (state.follow && SETTINGS.mode === "live") {
    const running = state.listing.filter((e) => e.status === "running");
    const pick = (running.length ? running : state.listing).slice().sort((a, b) => b.updated - a.updated)[0];
    if (pick) state.selected = pick.episode_id;
  }
  if (!state.selected && SETTINGS.mode !== "live" && DATA.episodes.length) state.selected = DATA.episodes[0].episode_id;
  drawHealth(); drawProgress(); drawRun(); drawList(); drawEpisode();
}

// ---------------------------------------------------------------------------------------------- live feed
function merge(update) {
  state.namespace = update.namespace;
  Object.assign(state.episodes, update.episodes);
  state.listing = update.listing;
  const kept = new Set(update.listing.map((e) => e.episode_id));
  for (const id of Object.keys(state.episodes)) if (!kept.has(id)) delete state.episodes[id];
  state.maps = update.maps; state.health = update.health; state.progress = update.progress;
  drawAll();
}

document.getElementById("follow").onchange = (e) => { state.follow = e.target.checked; drawAll(); };
document.addEventListener("keydown", (e) => {
  if (SETTINGS.mode === "live" || !state.selected || !["ArrowLeft", "ArrowRight"].includes(e.key)) return;
  const ep = DATA.episodes.find((x) => x.episode_id === state.selected);
  const k = Math.min(state.step[state.selected] ?? ep.steps.length - 1, ep.steps.length - 1) + (e.key === "ArrowRight" ? 1 : -1);
  state.step[state.selected] = Math.max(0, Math.min(k, ep.steps.length - 1));
  drawEpisode();
});

if (SETTINGS.mode === "live") {
  const source = new EventSource("stream");
  source.addEventListener("state", (e) => { state.connected = true; merge(JSON.parse(e.data)); });
  source.onerror = () => { state.connected = false; drawHealth(); };  // EventSource reconnects by itself
  drawAll();
} else {
  state.maps = DATA.maps || {};
  drawAll();
}
