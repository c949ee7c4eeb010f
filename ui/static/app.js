// The orderer dashboard's front end: plain JavaScript, no build step, no downloads.
// It polls the JSON API (ui/api.py), draws the area's cells as SVG polygons in metres (x east,
// y north; SVG's y points down, so y is negated), and sends the person's actions back as JSON.
"use strict";

const SVGNS = "http://www.w3.org/2000/svg";
const POLL_MS = 1000;
const ROBOT_COLOURS = ["#e4572e", "#29a3ff", "#f2c14e", "#a06cd5", "#4cc9a0", "#ff7ab6"];
const FINAL_PHASES = new Set(["accepted", "reclaimed", "expired", "refunded"]);
const JOB_TEXT = {
  commit: "auction open: robots commit sealed bids",
  reveal: "auction open: robots reveal their prices",
  closing: "auction over: closing",
  awarded: "awarded: the winner is mapping",
  delivered: "map delivered",
  paid: "the winner claimed payment after the deadline",
  accepted: "accepted: the map NFT is yours",
  expired: "no valid bid: escrow returned",
  reclaimed: "escrow reclaimed",
  open: "auction open",
  disputed: "delivery rejected: the dispute decides",
  refunded: "the dispute found the map bad: escrow refunded",
  found_good: "the dispute found the map good: the provider is paid, the NFT waits for the orderer",
};
// Another orderer's job: the same phases, in words that do not claim its NFT for the reader.
const THEIR_TEXT = { ...JOB_TEXT, accepted: "accepted: the orderer holds the map NFT" };

function jobText(phase, ours) {
  return (ours ? JOB_TEXT : THEIR_TEXT)[phase] || phase;
}

const S = {
  network: null,
  area: null,
  areaQuery: "",
  state: null,
  cells: new Map(), // id -> {g, poly, label, state, centre}
  selected: new Set(),
  focusId: null,
  jobId: null, // the job shown in the auction panel
  jobPinned: false, // the person picked it (else: follow the newest job)
  job: null,
  maps: new Map(), // asset -> map JSON
  market: null,
  rendered: {},
  robotColour: new Map(),
  sellTx: new Map(), // asset -> the tx id of its last list or delist from this page
};

// ---------------------------------------------------------------- helpers

function $(id) { return document.getElementById(id); }

function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "style") Object.assign(el.style, v); // CSSOM: allowed by the page's CSP
    else if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (v === true) el.setAttribute(k, "");
    else el.setAttribute(k, v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

function s(tag, attrs) {
  const el = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, v);
  return el;
}

function algo(micro) {
  if (micro === null || micro === undefined) return "–";
  return `${(micro / 1e6).toFixed(6)} ALGO`;
}

function short(addr) {
  return addr ? `${addr.slice(0, 6)}…${addr.slice(-4)}` : "–";
}

function cellName(id) {
  const t = String(id);
  return `…${t.slice(-5)}`;
}

function who(name, addr) {
  return name || short(addr);
}

// An id as a link to the explorer the server was told of (`market-ui --explorer URL`, lora's
// paths), else plain text.
function ex(kind, id, text) {
  const base = S.network && S.network.explorer;
  const label = text === undefined ? String(id) : text;
  if (!base || id === null || id === undefined || id === "" || id === 0) return label;
  return h("a", { href: `${base}/${kind}/${encodeURIComponent(id)}`, target: "_blank", rel: "noopener noreferrer",
    class: "ex", title: `${kind} ${id} in the explorer` }, label);
}

// The transaction ids the API knows for a job or an NFT ({order, accept, buy, list, delist}):
// links to the explorer when one is configured, else the ids as text.
const TX_WORDS = { order: "order", accept: "accept", buy: "purchase", list: "listing", delist: "delisting" };

function txLinks(tx) {
  const out = [];
  for (const [what, id] of Object.entries(tx || {})) {
    if (!id) continue;
    out.push(h("span", { class: "tx", "data-tx": what }, `${TX_WORDS[what] || what} tx `,
      ex("transaction", id, `${id.slice(0, 8)}…`)));
  }
  return out.length ? h("span", { class: "txs" }, " ", out) : null;
}

function announce(text) {
  const el = $("announce");
  el.textContent = "";
  setTimeout(() => { el.textContent = text; }, 30);
}

class ApiError extends Error {
  constructor(message, details, status, extra) {
    super(message); this.details = details || []; this.status = status; this.extra = extra || {};
  }
}

async function api(path, options) {
  const response = await fetch(path, options);
  let data = null;
  try { data = await response.json(); } catch (_) { data = { error: response.statusText }; }
  if (!response.ok) throw new ApiError(data.error || response.statusText, data.details, response.status, data);
  return data;
}

function post(path, body) {
  return api(path, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
}

function replace(id, key, data, build) {
  // Re-render a panel only when its data changed, so focus and scrolling survive polling.
  const text = JSON.stringify(data);
  if (S.rendered[key] === text) return;
  S.rendered[key] = text;
  const el = $(id);
  const hadFocus = el.contains(document.activeElement) ? document.activeElement.id : null;
  el.replaceChildren(...[build()].flat());
  if (hadFocus && $(hadFocus)) $(hadFocus).focus();
}

// A reputation as the chain's counters give it: "new (0.5)" for an identity with no record
// (the neutral prior, not an earned figure), else the score, with the counters as its title.
function repBadge(rep, kind) {
  if (!rep) return null;
  const c = rep.counters || {};
  const title = kind === "orderer"
    ? `rejections ${rep.rejections}, upheld ${rep.rejections_upheld}, overturned ${rep.rejections_overturned}`
    : `won ${c.won || 0}, delivered ${c.delivered || 0}, accepted ${(c.accepted || 0) + (c.accepted_by_timeout || 0)}, ` +
      `disputes won ${c.disputes_won || 0} / lost ${c.disputes_lost || 0}, conceded ${c.conceded || 0}, defaults ${c.defaults || 0}, ` +
      `audits ${c.audits_done || 0} (overturned ${c.audits_overturned || 0}, missed ${c.audits_missed || 0})`;
  return h("span", { class: `rep${rep.new ? " rep-new" : ""}`, title, "data-score": String(rep.score) }, ` score ${rep.label}`);
}

function whoRep(name, addr, rep, kind) {
  return h("span", {}, who(name, addr), repBadge(rep, kind));
}

// ---------------------------------------------------------------- network and legend

async function loadNetwork() {
  const n = await api("/api/network");
  S.network = n;
  $("net-name").textContent = `${n.is_devnet ? "embedded devnet" : n.genesis_id} (${n.algod})`;
  $("net-app").replaceChildren(ex("application", n.app_id, `app ${n.app_id}`));
  $("net-orderer").replaceChildren(ex("account", n.orderer.address, `${n.orderer.name} ${short(n.orderer.address)}`));
  $("net-orderer").title = n.orderer.address;
  showHoldings(n.orderer);
  $("net-round").textContent = n.round;
  const form = $("order-form");
  for (const [k, v] of Object.entries(n.defaults)) {
    const input = form.elements.namedItem(k);
    if (input && !input.dataset.touched) input.value = v;
  }
  const legend = $("legend");
  legend.replaceChildren(...Object.entries(n.states).map(([key, label]) =>
    h("li", {}, h("span", { class: `swatch s-${key}`, "aria-hidden": "true" }), label)));
  $("map-legend").replaceChildren(
    h("li", {}, h("span", { class: "swatch mine-key", "aria-hidden": "true" }), "my map, drawn in its cell"),
    h("li", {}, h("span", { class: "swatch theirs-key", "aria-hidden": "true" }), "another's map, drawn in its cell"),
    h("li", {}, h("span", { class: "swatch disputed-key", "aria-hidden": "true" }), "delivery rejected: in dispute (dots: audit spots, green pass, red fail)"));
}

// The header's money: the balance algod reports, what of it can be spent, and what is locked
// (the minimum balance, plus the escrow and deposits of open jobs, which sit in the market).
function showHoldings(o) {
  const m = o.holdings || {};
  $("net-balance").textContent = algo(o.balance_microalgo);
  $("net-available").textContent = m.available === undefined ? "–" : algo(m.available);
  $("net-locked").textContent = m.locked === undefined ? "–"
    : `${algo(m.locked)} (min. balance ${algo(m.min_balance)}, ${m.open_jobs} open job${m.open_jobs === 1 ? "" : "s"} ${algo(m.escrow + m.deposits)})`;
}

// ---------------------------------------------------------------- the map

async function loadArea(query) {
  const q = query || "";
  const area = await api(`/api/area${q}`);
  S.areaQuery = q; // set with the cells it names: a poll meanwhile draws the old area's maps
  S.area = area;
  buildMap(area);
  const pent = area.cells.filter((c) => c.pentagon).length;
  const site = area.cells.filter((c) => c.in_site).length;
  $("area-caption").textContent =
    `${area.cells.length} cells of GP(${area.grid.m}, ${area.grid.n}) around ` +
    `${area.frame.origin_lat.toFixed(5)}°, ${area.frame.origin_lon.toFixed(5)}°` +
    (site ? `; ${site} in the robots' site` : "; outside the robots' site") +
    (pent ? `; ${pent} pentagon${pent > 1 ? "s" : ""}` : "");
  if (S.state) paint(S.state);
}

function centroid(poly) {
  let x = 0, y = 0;
  for (const [px, py] of poly) { x += px; y += py; }
  return [x / poly.length, y / poly.length];
}

// The legend is laid on the map, beside the cells: on a wide screen the view leaves room on
// its right for it (so that it covers no cell); on a phone it sits under the map.
const LEGEND_ROOM = 0.42;

function setViewBox([x0, y0, x1, y1]) {
  const pad = 1.5;
  const wide = window.innerWidth > 700;
  const w = (x1 - x0 + 2 * pad) * (wide ? 1 + LEGEND_ROOM : 1);
  $("map").setAttribute("viewBox", `${x0 - pad} ${-y1 - pad} ${w} ${y1 - y0 + 2 * pad}`);
}

function buildMap(area) {
  const svg = $("map");
  setViewBox(area.bbox);
  svg.replaceChildren();
  const cellLayer = s("g", { class: "cells" });
  const robotLayer = s("g", { class: "robots", "aria-hidden": "true", id: "robot-layer" });
  const spotLayer = s("g", { class: "audit-spots", id: "spot-layer" });
  S.cells = new Map();
  const first = area.cells.find((c) => c.in_site) || area.cells[0];
  if (!S.focusId || !area.cells.some((c) => c.id === S.focusId)) S.focusId = first ? first.id : null;
  for (const c of area.cells) {
    const g = s("g", {
      class: `cell${c.in_site ? "" : " outside"}`,
      role: "checkbox",
      tabindex: c.id === S.focusId ? "0" : "-1",
      "data-cell": String(c.id),
      "aria-checked": S.selected.has(c.id) ? "true" : "false",
    });
    const poly = s("polygon", { points: c.polygon.map(([x, y]) => `${x},${-y}`).join(" "), class: "s-unmapped" });
    const [cx, cy] = centroid(c.polygon);
    const label = s("text", { x: cx, y: -cy - 0.15 });
    label.textContent = cellName(c.id);
    const state = s("text", { x: cx, y: -cy + 0.85, class: "state" });
    g.append(poly, label, state);
    g.addEventListener("click", () => { focusCell(c.id); toggleCell(c.id); });
    g.addEventListener("keydown", (ev) => onCellKey(ev, c.id));
    g.addEventListener("pointermove", (ev) => showTip(c.id, ev));
    g.addEventListener("pointerleave", () => { $("map-tip").hidden = true; });
    cellLayer.append(g);
    S.cells.set(c.id, { g, poly, state, info: c, centre: [cx, cy], stateKey: "unmapped" });
  }
  svg.append(cellLayer, spotLayer, robotLayer, scaleBar(area.bbox));
  updateCellLabels();
}

// A scale bar in the map's corner: a round length (1, 2 or 5 x 10^k m) near a fifth of the
// area's width, in the map's own metres.
function niceLength(width) {
  const target = width / 5;
  const k = 10 ** Math.floor(Math.log10(target));
  return [1, 2, 5, 10].map((f) => f * k).filter((v) => v <= target).pop() || k;
}

function scaleBar([x0, y0, x1]) {
  const len = niceLength(x1 - x0);
  const g = s("g", { class: "scale-bar", id: "scale-bar", "data-metres": String(len), "aria-hidden": "true" });
  const y = -y0 + 0.9, tick = 0.45;
  g.append(s("path", { d: `M${x0} ${y - tick} V${y} H${x0 + len} V${y - tick}` }));
  const label = s("text", { x: x0 + len + 0.4, y: y + 0.1 });
  label.textContent = len >= 1000 ? `${len / 1000} km` : `${len} m`;
  g.append(label);
  return g;
}

function tipText(id) {
  const entry = S.cells.get(id);
  const c = entry.info;
  const cs = S.state && S.state.cells[String(id)];
  const lines = [`Cell ${id}${c.pentagon ? " (pentagon)" : ""}`, `${c.lat.toFixed(5)}°, ${c.lon.toFixed(5)}°`,
    S.network ? S.network.states[entry.stateKey] : entry.stateKey];
  if (!c.in_site) lines.push("outside the robots' site");
  if (cs && cs.listing_price) lines.push(`for sale at ${algo(cs.listing_price)}`);
  else if (cs && cs.job_price) lines.push(`${cs.job_price_of} ${algo(cs.job_price)}`);
  else lines.push("no price yet: select it and get a quote");
  return lines;
}

function showTip(id, ev) {
  const tip = $("map-tip");
  tip.replaceChildren(...tipText(id).map((line, i) => h(i ? "span" : "strong", {}, line)));
  tip.dataset.cell = String(id);
  tip.hidden = false;
  const wrap = $("map-wrap").getBoundingClientRect();
  const x = Math.min(ev.clientX - wrap.left + 14, wrap.width - tip.offsetWidth - 4);
  tip.style.left = `${Math.max(0, x)}px`;
  tip.style.top = `${ev.clientY - wrap.top + 14}px`;
}

function cellAria(id) {
  const entry = S.cells.get(id);
  const c = entry.info;
  const parts = [`Cell ${id}`, c.pentagon ? "pentagon" : "hexagon", S.network ? S.network.states[entry.stateKey] : entry.stateKey];
  if (!c.in_site) parts.push("outside the robots' site");
  if (entry.extra) parts.push(entry.extra);
  return parts.join(", ");
}

function updateCellLabels() {
  for (const [id, entry] of S.cells) {
    entry.g.setAttribute("aria-label", cellAria(id));
    entry.g.setAttribute("aria-checked", S.selected.has(id) ? "true" : "false");
    entry.g.classList.toggle("selected", S.selected.has(id));
  }
}

const SHORT_STATE = {
  unmapped: "", listed: "for sale", queued: "queued", commit: "commit", reveal: "reveal",
  open: "closing", awarded: "awarded", delivered: "delivered", accepted: "mapped",
};

function paint(state) {
  for (const [id, entry] of S.cells) {
    const cs = state.cells[String(id)];
    const key = cs ? cs.state : "unmapped";
    entry.stateKey = key;
    entry.poly.setAttribute("class", `s-${key}`);
    let text = (S.selected.has(id) ? "✓ " : "") + (cs && cs.disputed ? "disputed" : SHORT_STATE[key]);
    entry.g.classList.toggle("disputed", !!(cs && cs.disputed));
    if (key === "listed" && cs.listing_price) text = `${text} ${(cs.listing_price / 1e6).toFixed(3)}`;
    if (entry.info.pentagon && !SHORT_STATE[key]) text = `${text}pentagon`;
    drawOverlay(entry, cs);
    if (cs && cs.mine && entry.overlayAsset) text = `${S.selected.has(id) ? "✓ " : ""}my map`;
    entry.state.textContent = text;
    entry.extra = cs ? [cs.job_id ? `job ${cs.job_id}` : "", cs.asset ? `map NFT ${cs.asset}${cs.mine ? " (yours)" : ""}` : "",
      cs.listing_price ? `listed at ${algo(cs.listing_price)}` : "", cs.note].filter(Boolean).join(", ") : "";
  }
  updateCellLabels();
  drawRobots(state.robots);
  drawSpots(state.audit_spots || []);
}

// The auditor's sample spots of each dispute whose seeds are both revealed (agents.audit's, as
// the server computed them), coloured pass or fail once the auditor reported its scores.
function drawSpots(disputes) {
  const layer = $("spot-layer");
  if (!layer) return;
  const key = JSON.stringify(disputes) + S.areaQuery;
  if (layer.dataset.key === key) return;
  layer.dataset.key = key;
  layer.replaceChildren();
  for (const d of disputes) {
    d.spots.forEach((p, i) => {
      const verdict = p.passed === null ? "pending" : (p.passed ? "pass" : "fail");
      const c = s("circle", { cx: p.x, cy: -p.y, r: 0.3, class: `spot spot-${verdict}`,
        "data-job": String(d.job_id), "data-spot": String(i) });
      const t = s("title", {});
      t.textContent = `Job ${d.job_id}, sample spot ${i + 1}: ` +
        (p.score === null ? "not reported yet" : `${p.score}‰ (${p.passed ? "passes" : "fails"})`);
      c.append(t);
      layer.append(c);
    });
  }
}

// An accepted (or listed) map is drawn inside its hexagon: the server resamples it into the
// area's frame over the square around the cell (transparent outside the cell).
function drawOverlay(entry, cs) {
  const asset = cs && cs.asset && (cs.state === "accepted" || cs.state === "listed") ? cs.asset : null;
  entry.g.classList.toggle("has-map", !!asset);
  entry.g.classList.toggle("mine", !!(asset && cs.mine));
  entry.g.classList.toggle("theirs", !!(asset && !cs.mine));
  const key = asset ? `${asset}${S.areaQuery}` : "";
  if (entry.overlayKey === key) return;
  entry.overlayKey = key;
  entry.overlayAsset = asset;
  if (entry.overlay) { entry.overlay.remove(); entry.overlay = null; }
  if (!asset) return;
  const xs = entry.info.polygon.map((p) => p[0]), ys = entry.info.polygon.map((p) => p[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const side = Math.max(x1 - x0, y1 - y0);
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const img = s("image", {
    href: `/api/maps/${asset}/overlay.png${S.areaQuery}`, class: "overlay", "data-asset": String(asset),
    x: cx - side / 2, y: -(cy + side / 2), width: side, height: side, preserveAspectRatio: "none",
  });
  entry.poly.before(img); // under the outline, which stays visible
  entry.overlay = img;
}

function robotColour(name) {
  if (!S.robotColour.has(name)) S.robotColour.set(name, ROBOT_COLOURS[S.robotColour.size % ROBOT_COLOURS.length]);
  return S.robotColour.get(name);
}

function drawRobots(report) {
  const layer = $("robot-layer");
  if (!layer) return;
  layer.replaceChildren();
  const legend = [];
  for (const r of report.robots) {
    const colour = robotColour(r.name);
    legend.push(h("li", {}, h("span", { class: "dot", style: { background: colour }, "aria-hidden": "true" }),
      `${r.name} (${r.company})${r.stale ? ", status stale" : ""}${r.visible ? "" : ", not in this area"}`));
    if (!r.visible) continue;
    if (r.path && r.path.length > 1) {
      layer.append(s("polyline", { class: "robot-path", stroke: colour, points: r.path.map(([x, y]) => `${x},${-y}`).join(" ") }));
    }
    const g = s("g", { class: `robot${r.stale ? " stale" : ""}`, "data-robot": r.name });
    const hx = r.x + Math.cos(r.heading_rad) * 1.1, hy = r.y + Math.sin(r.heading_rad) * 1.1;
    g.append(s("circle", { cx: r.x, cy: -r.y, r: 0.65, fill: colour }), s("line", { x1: r.x, y1: -r.y, x2: hx, y2: -hy }));
    const t = s("text", { x: r.x + 0.9, y: -r.y - 0.8 });
    t.textContent = r.name;
    g.append(t);
    layer.append(g);
  }
  $("robot-legend").replaceChildren(...legend);
}

function focusCell(id) {
  const prev = S.cells.get(S.focusId);
  if (prev) prev.g.setAttribute("tabindex", "-1");
  S.focusId = id;
  const entry = S.cells.get(id);
  entry.g.setAttribute("tabindex", "0");
  entry.g.focus();
}

function toggleCell(id) {
  if (S.selected.has(id)) S.selected.delete(id); else S.selected.add(id);
  renderSelection();
  if (S.state) paint(S.state); else updateCellLabels();
  announce(`${S.selected.has(id) ? "Selected" : "Unselected"} cell ${id}; ${S.selected.size} selected`);
}

function onCellKey(ev, id) {
  const dirs = { ArrowRight: [1, 0], ArrowLeft: [-1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1] };
  if (ev.key === " " || ev.key === "Enter") {
    ev.preventDefault();
    toggleCell(id);
    return;
  }
  const d = dirs[ev.key];
  if (!d) return;
  ev.preventDefault();
  // The nearest cell within 60 degrees of the arrow's direction (screen coordinates).
  const [cx, cy] = S.cells.get(id).centre;
  let best = null, bestDist = Infinity;
  for (const [other, entry] of S.cells) {
    if (other === id) continue;
    const dx = entry.centre[0] - cx, dy = -(entry.centre[1] - cy);
    const dist = Math.hypot(dx, dy);
    const cos = (dx * d[0] + dy * d[1]) / dist;
    if (cos < 0.5) continue;
    const score = dist * (2 - cos);
    if (score < bestDist) { bestDist = score; best = other; }
  }
  if (best !== null) focusCell(best);
}

// ---------------------------------------------------------------- selection, quotes, orders

function renderSelection() {
  const ids = [...S.selected];
  $("selected-empty").hidden = ids.length > 0;
  $("selected").replaceChildren(...ids.map((id) =>
    h("li", {}, h("span", { class: "mono" }, String(id)),
      h("button", { type: "button", "aria-label": `Remove cell ${id}`, onclick: () => toggleCell(id) }, "×"))));
  $("btn-quote").disabled = ids.length === 0;
  $("btn-order").disabled = ids.length === 0;
  $("sel-count").textContent = `${ids.length} selected`;
  $("bar-quote").disabled = ids.length === 0;
  $("bar-order").disabled = ids.length === 0;
}

function formBody(withOrder) {
  const f = $("order-form").elements;
  const body = {
    cells: [...S.selected],
    resolution_m: Number(f.resolution_m.value),
    min_coverage_permille: Number(f.min_coverage_permille.value),
    max_price_algo: Number(f.max_price_algo.value),
  };
  if (withOrder) {
    Object.assign(body, {
      mode: f.mode.value,
      commit_rounds: Number(f.commit_rounds.value),
      reveal_rounds: Number(f.reveal_rounds.value),
      auto_accept: f.auto_accept.checked,
    });
  }
  return body;
}

// The form's own words for a field: its label's text ("Minimum coverage, ‰").
function fieldLabel(input) {
  const label = input.labels && input.labels[0];
  if (!label) return input.name;
  const words = [...label.childNodes].filter((n) => n.nodeType === Node.TEXT_NODE).map((n) => n.textContent).join(" ");
  return words.replace(/\s+/g, " ").trim() || input.name;
}

function clearFieldError(input) {
  const el = $(`err-${input.name}`);
  if (el) { el.hidden = true; el.textContent = ""; }
  input.removeAttribute("aria-invalid");
}

// An API error about one field is shown on that field, in the form's words (the API names
// fields by their JSON keys); any other error above the buttons. Fixing the field, or sending
// the form again, takes a stale error away.
function showFormError(err) {
  const form = $("order-form");
  for (const input of form.elements) if (input.name) clearFieldError(input);
  const el = $("form-error");
  if (!err) { el.hidden = true; el.textContent = ""; return; }
  const field = err.extra && err.extra.field;
  const input = field && form.elements.namedItem(field);
  const words = (input ? err.message.replaceAll(`'${field}'`, fieldLabel(input)) : err.message) +
    (err.details && err.details.length ? `: ${err.details.join("; ")}` : "");
  if (input && $(`err-${field}`)) {
    const box = $(`err-${field}`);
    box.textContent = words;
    box.hidden = false;
    input.setAttribute("aria-invalid", "true");
    input.focus();
    el.hidden = true;
    return;
  }
  el.hidden = false;
  el.textContent = words;
}

function setUpFieldErrors() {
  for (const input of $("order-form").elements) {
    if (!input.name || !input.labels || !input.labels.length) continue;
    const box = h("span", { class: "field-error error", id: `err-${input.name}`, role: "alert", hidden: true });
    input.labels[0].append(box);
    input.setAttribute("aria-errormessage", box.id);
    input.addEventListener("input", () => {
      clearFieldError(input);
      if (!$("form-error").hidden) { $("form-error").hidden = true; $("form-error").textContent = ""; }
    });
  }
}

const MAKE_SOURCE = { robots: "from the robots' own positions", market: "the current estimate" };

function moneyRows(c) {
  const rows = [];
  if (c.escrow) rows.push(["held in escrow (budget and NFT mint reserve)", c.escrow, "cost-escrow"]);
  if (c.deposit) rows.push(["job box deposit (back when the box goes)", c.deposit, "cost-deposit"]);
  if (c.price) rows.push(["price of the listed map", c.price, "cost-price"]);
  rows.push([`transaction fees, up to (${algo(c.fees_now)} with the order)`, c.fees, "cost-fees"]);
  return rows;
}

function decisionView(d) {
  const reasons = d.reasons.map((r) => h("li", {}, r));
  for (const n of d.notes || []) reasons.push(h("li", { class: "error" }, n));
  const est = d.make_estimate;
  const c = d.cost;
  const money = [];
  if (c && c.ordered) {
    money.push(h("table", { class: "money", "aria-label": `Money for cell ${d.cell_id}` }, h("tbody", {},
      moneyRows(c).map(([label, v, cls]) => h("tr", { class: cls }, h("td", {}, label), h("td", { class: "num" }, algo(v)))),
      h("tr", { class: "cost-total" }, h("th", { scope: "row" }, "you pay"), h("td", { class: "num" }, algo(c.total))),
      h("tr", { class: "cost-mbr" }, h("td", {}, "minimum balance locked (NFT opt-in)"), h("td", { class: "num" }, algo(c.mbr))))));
  } else if (d.decision === "unserved" && c) {
    money.push(h("p", { class: "help" }, "Nothing is paid for this cell unless you order it anyway."));
  } else {
    money.push(h("p", { class: "help cost-none" }, "Nothing to pay for this cell."));
  }
  return h("article", { class: "quote", "data-cell": String(d.cell_id) },
    h("h3", {}, h("span", { class: "mono" }, `cell ${d.cell_id}`),
      h("span", { class: `badge decision-${d.decision}`, "data-decision": d.decision }, d.decision)),
    h("p", { class: "prices" },
      h("span", {}, "buy: ", d.listing ? `${algo(d.listing.price_microalgo)} (NFT ${d.listing.asset_id}, seller ${short(d.listing.seller)}` : "nothing listed",
        d.listing ? repBadge(d.listing.seller_reputation) : null, d.listing ? ")" : null),
      h("span", { class: "make-estimate", "data-source": est ? est.source : "" }, "make: ",
        est ? `${algo(est.price_microalgo)} est., ${MAKE_SOURCE[est.source] || est.source}` : "price set by the auction"),
      h("span", {}, "expected: ", algo(d.expected_microalgo))),
    est ? h("p", { class: "help" }, `Make estimate: ${est.method}.`) : null,
    money,
    h("ul", { "aria-label": `Reasons for cell ${d.cell_id}` }, reasons));
}

// What leaves the account when the order is placed: every job's payment when all open at once;
// one after another, the first job's (the others pay theirs as each opens), and the maps bought.
function sentNow(q) {
  const costs = q.decisions.map((d) => d.cost).filter((c) => c && c.ordered);
  const jobs = costs.filter((c) => c.escrow > 0), buys = costs.filter((c) => c.escrow === 0);
  const sequential = $("order-form").elements.mode.value === "sequential";
  const opened = sequential ? jobs.slice(0, 1) : jobs;
  return [...opened, ...buys].reduce((sum, c) => sum + c.now, 0);
}

function totalsView(q) {
  const t = q.totals;
  const now = sentNow(q);
  return h("section", { class: "totals", id: "quote-totals", "aria-label": "Order total" },
    h("h3", {}, `Total for ${t.cells} cell${t.cells === 1 ? "" : "s"} to pay for`),
    h("table", { class: "money" }, h("tbody", {},
      h("tr", {}, h("td", {}, "held in escrow"), h("td", { class: "num", id: "total-escrow" }, algo(t.escrow))),
      h("tr", {}, h("td", {}, "box deposits"), h("td", { class: "num", id: "total-deposit" }, algo(t.deposit))),
      h("tr", {}, h("td", {}, "maps bought"), h("td", { class: "num", id: "total-price" }, algo(t.price))),
      h("tr", {}, h("td", {}, "transaction fees, up to"), h("td", { class: "num", id: "total-fees", "data-micro": String(t.fees) }, algo(t.fees))),
      h("tr", { class: "cost-total" }, h("th", { scope: "row" }, "your balance falls by"),
        h("td", { class: "num", id: "total-pay", "data-micro": String(t.total) }, algo(t.total))),
      h("tr", {}, h("td", {}, "minimum balance locked on top"), h("td", { class: "num", id: "total-mbr" }, algo(t.mbr))),
      h("tr", {}, h("td", {}, "of the total, sent when you order"),
        h("td", { class: "num", id: "total-now", "data-micro": String(now) }, algo(now))))),
    h("p", { class: "help" }, "The escrow is the budget per cell: what the auction does not pay comes back, with the deposits, " +
      "when the job ends; a job nobody bids on is refunded whole." +
      (q.unserved && q.unserved.length && !q.anyway ? ` Not counted: ${q.unserved.length} cell(s) nobody serves.` : "")));
}

async function getQuotes() {
  showFormError(null);
  $("btn-quote").disabled = true;
  $("quotes").replaceChildren(h("p", { class: "help" }, "Asking the market…"));
  try {
    const q = await post("/api/quote", formBody(false));
    $("quotes").replaceChildren(h("h3", {}, "Make or buy"), totalsView(q), ...q.decisions.map(decisionView));
    announce(`Quotes ready for ${q.decisions.length} cell${q.decisions.length > 1 ? "s" : ""}`);
  } catch (err) {
    $("quotes").replaceChildren();
    showFormError(err);
  } finally {
    $("btn-quote").disabled = S.selected.size === 0;
  }
}

// Cells nobody serves: the person is asked once, naming them; only a confirmation sends the
// order with `anyway` (a cancel sends nothing).
function confirmUnserved(cells) {
  const dialog = $("unserved-dialog");
  $("unserved-text").textContent = `No robot serves cell${cells.length > 1 ? "s" : ""} ${cells.join(", ")} ` +
    "(outside every robot's site): nobody is expected to bid. Order anyway to open a job all the same; " +
    "the escrow is refunded if no robot bids.";
  return new Promise((resolve) => {
    const done = (yes) => { dialog.onclose = null; if (dialog.open) dialog.close(); resolve(yes); };
    $("unserved-confirm").onclick = () => done(true);
    $("unserved-cancel").onclick = () => done(false);
    dialog.onclose = () => done(false); // Escape
    dialog.showModal();
    $("unserved-cancel").focus();
  });
}

async function placeOrder(ev) {
  ev.preventDefault();
  showFormError(null);
  $("btn-order").disabled = true;
  $("bar-order").disabled = true; // one order per click, from either button
  try {
    let result;
    try {
      result = await post("/api/orders", formBody(true));
    } catch (err) {
      if (!(err instanceof ApiError) || !err.extra.unserved) throw err;
      if (!await confirmUnserved(err.extra.unserved)) {
        announce("Order cancelled: nothing was ordered");
        return;
      }
      result = await post("/api/orders", { ...formBody(true), anyway: true });
    }
    const o = result.order;
    $("quotes").replaceChildren(h("h3", {}, `Order ${o.order_id} placed`), totalsView(result), ...result.decisions.map(decisionView));
    announce(`Order ${o.order_id} placed for ${o.cells.length} cell${o.cells.length > 1 ? "s" : ""}`);
    S.selected.clear();
    S.jobPinned = false;
    S.jobId = null; // show the new order's first auction
    S.job = null;
    renderSelection();
    await poll();
  } catch (err) {
    showFormError(err);
  } finally {
    $("btn-order").disabled = S.selected.size === 0;
    $("bar-order").disabled = S.selected.size === 0;
  }
}

function cellLine(order, c) {
  const items = [h("span", { class: "mono", title: String(c.cell_id) }, `cell ${cellName(c.cell_id)}`)];
  if (c.kind === "bought") {
    items.push(h("span", { class: "badge s-accepted" }, "bought"), `NFT ${c.asset} for ${algo(c.price)}`, txLinks(c.tx));
  } else if (c.kind === "job") {
    const j = c.job;
    const phase = j.awaiting_acceptance ? "delivered" : (j.phase || j.state);
    const key = { closing: "open", paid: "delivered", reclaimed: "unmapped", expired: "unmapped",
      disputed: "delivered", found_good: "delivered", refunded: "unmapped" }[phase] || phase;
    items.push(h("span", { class: `badge s-${key}`, "data-phase": phase }, JOB_TEXT[phase] || phase));
    if (j.state === "rejected") items.push(h("span", { class: "error" }, `not accepted: ${j.notes.join("; ")}`));
    items.push(h("button", { type: "button", id: `watch-${j.job_id}`, onclick: () => showJob(j.job_id, true) }, `Job ${j.job_id}`), txLinks(j.tx));
    if (j.awaiting_acceptance) {
      items.push(h("button", { type: "button", class: "primary", id: `accept-${j.job_id}`, onclick: () => accept(j.job_id) },
        `Review and accept job ${j.job_id}`));
    }
  } else if (c.kind === "queued") {
    items.push(h("span", { class: "badge s-queued" }, "queued: opens after the previous auction"));
  } else if (c.kind === "owned") {
    items.push(h("span", { class: "badge s-accepted" }, "you already hold a map"));
  } else if (c.kind === "in_progress") {
    items.push(h("span", { class: "badge s-queued" }, "not ordered again: your job for it is under way"));
  } else if (c.kind === "unserved") {
    items.push(h("span", { class: "badge decision-none" }, "not ordered: no robot serves it"));
  } else {
    items.push(h("span", { class: "badge decision-none" }, "not ordered: over budget"));
  }
  return h("li", { "data-cell": String(c.cell_id) }, items);
}

const CELL_DONE = new Set(["accepted", "reclaimed", "expired", "collected", "refunded"]);

function cellDone(c) {
  if (c.kind === "queued") return false;
  return c.kind !== "job" || (CELL_DONE.has(c.job.state) && !c.job.awaiting_acceptance);
}

function orderProgress(o) {
  const total = o.cells.length;
  const done = o.cells.filter(cellDone).length;
  const active = o.cells.findIndex((c) => !cellDone(c));
  const text = done === total ? `all ${total} cell${total === 1 ? "" : "s"} done`
    : `${done} of ${total} cell${total === 1 ? "" : "s"} done` +
      (o.mode === "sequential" && active >= 0 ? `; now cell ${active + 1} of ${total}` : "");
  return h("p", { class: "order-progress" }, h("progress", { max: String(total), value: String(done),
    "aria-label": `Order ${o.order_id} progress` }), " ", h("span", { class: "progress-text" }, text));
}

function updateTitle(orders) {
  const waiting = orders.flatMap((o) => o.cells).filter((c) => c.kind === "job" && c.job.awaiting_acceptance).length;
  const base = "Lunar mapping market: orderer dashboard";
  document.title = waiting ? `(${waiting}) map${waiting === 1 ? "" : "s"} to accept · ${base}` : base;
}

function renderOrders(orders) {
  updateTitle(orders);
  replace("orders", "orders", orders, () => {
    if (!orders.length) return h("p", { class: "help" }, "No orders yet.");
    return orders.map((o) => h("article", { class: "order", "data-order": String(o.order_id) },
      h("h3", {}, `Order ${o.order_id} `, h("small", {},
        `${o.mode}, ${o.auto_accept ? "accepted automatically" : "you accept each map"}, ` +
        `${o.done ? "finished" : "in progress"}`)),
      orderProgress(o),
      h("ul", {}, o.cells.map((c) => cellLine(o, c)))));
  });
}

function jobToWatch(orders) {
  // Stay with the job on show until it is finished (accepted, reclaimed or expired), then
  // move to the first unfinished job of the newest order that has one.
  const cur = S.job;
  if (cur && cur.job_id === S.jobId) {
    const waiting = cur.orderer_job && cur.orderer_job.awaiting_acceptance;
    if (!FINAL_PHASES.has(cur.phase) || waiting) return S.jobId;
  }
  let latest = null;
  for (const o of orders) {
    const jobs = o.cells.filter((c) => c.kind === "job").map((c) => c.job);
    const live = jobs.filter((j) => !FINAL_PHASES.has(j.phase) || j.awaiting_acceptance);
    if (live.length) return live[0].job_id;
    if (latest === null && jobs.length) latest = jobs[jobs.length - 1].job_id;
  }
  return S.jobId ?? latest;
}

// ---------------------------------------------------------------- one job: auction and delivery

async function showJob(jobId, pinned) {
  S.jobId = jobId;
  if (pinned) S.jobPinned = true;
  await refreshJob();
  if (pinned) $("job-title").scrollIntoView({ block: "nearest" });
}

async function refreshJob() {
  if (S.jobId === null) return;
  try {
    S.job = await api(`/api/jobs/${S.jobId}`);
  } catch (err) {
    $("job").replaceChildren(h("p", { class: "error" }, err.message));
    return;
  }
  const j = S.job;
  if (j.asset && !j.asset_destroyed && !S.maps.has(j.asset)) {
    try { S.maps.set(j.asset, await api(`/api/maps/${j.asset}`)); } catch (err) { S.maps.set(j.asset, { error: err.message }); }
  }
  renderJob(j);
}

// Seconds per round, from the rounds and times this page saw (the chain's block rate).
const CLOCK = { samples: [] };

function noteRound(round) {
  const now = Date.now() / 1000;
  const last = CLOCK.samples[CLOCK.samples.length - 1];
  if (!last || last[0] !== round) CLOCK.samples.push([round, now]);
  if (CLOCK.samples.length > 30) CLOCK.samples.shift();
}

function secondsPerRound() {
  const a = CLOCK.samples[0], b = CLOCK.samples[CLOCK.samples.length - 1];
  if (!a || !b || b[0] <= a[0]) return null;
  return (b[1] - a[1]) / (b[0] - a[0]);
}

function roundsLeftText(left) {
  const spr = secondsPerRound();
  const secs = spr === null ? "" : `, about ${Math.max(0, Math.round(left * spr))} s`;
  return `${left} round${left === 1 ? "" : "s"} left${secs}`;
}

function known(v) { return v !== null && v !== undefined && Number.isFinite(Number(v)); }

function windowItem(label, from, to, now, text, finished) {
  const ok = known(from) && known(to) && known(now);
  const cls = finished || (ok && now > to) ? "done" : (ok && now >= from ? "now" : "");
  const li = h("li", { class: cls, "data-window": label.toLowerCase() }, h("strong", {}, label), h("br"), text);
  if (cls === "now" && Number.isFinite(to)) {
    const span = Math.max(1, to - from + 1);
    li.append(h("br"), h("progress", { class: "window-bar", max: String(span), value: String(Math.min(span, now - from)),
      "aria-label": `${label} window`, "data-from": String(from), "data-to": String(to) }),
    h("span", { class: "window-left", "data-to": String(to) }, roundsLeftText(to - now + 1)));
  }
  return li;
}

function updateCountdowns(now) {
  for (const bar of document.querySelectorAll("#job progress.window-bar")) {
    bar.value = Math.min(Number(bar.max), now - Number(bar.dataset.from));
  }
  for (const left of document.querySelectorAll("#job .window-left")) {
    left.textContent = roundsLeftText(Math.max(0, Number(left.dataset.to) - now + 1));
  }
}

function roundText(r) { return known(r) ? String(r) : "…"; }

function renderJob(j) {
  const now = j.round;
  const oj = j.orderer_job;
  const phase = oj && oj.awaiting_acceptance ? "delivered" : j.phase;
  const chain = j.chain || {};
  const timeline = h("ol", { class: "timeline", "aria-label": "Windows of the job, in rounds" },
    windowItem("Commit", j.created_round, j.commit_end - 1, now, `until round ${roundText(j.commit_end)}`),
    windowItem("Reveal", j.commit_end, j.reveal_end - 1, now, `rounds ${known(j.commit_end) ? j.commit_end + 1 : "…"}–${roundText(j.reveal_end)}`),
    windowItem("Delivery", j.reveal_end, j.delivered_round || j.delivery_end, now,
      j.delivered_round ? `delivered in round ${j.delivered_round}` : `by round ${roundText(j.delivery_end)}`),
    windowItem("Acceptance", j.delivered_round || Infinity, chain.accept_end || Infinity, now,
      j.dispute ? `rejected in round ${j.dispute.rejected_round}` :
        (chain.accept_end ? `by round ${chain.accept_end}` : (j.finished_round ? `done in round ${j.finished_round}` : "after delivery")),
      FINAL_PHASES.has(j.phase) || !!j.dispute));
  const sealed = phase === "commit";
  const rows = j.bids.map((b) => h("tr", { "data-bidder": b.bidder, class: b.winner ? "winner" : "" },
    h("td", {}, who(b.name, b.bidder), b.winner ? h("strong", {}, " (winner)") : ""),
    h("td", { class: "num" }, b.committed_round ?? "–"),
    h("td", { class: "mono", title: b.commitment || "the bid is settled: its box, with the commitment, is gone" },
      b.commitment ? `${b.commitment.slice(0, 16)}…` : "settled"),
    h("td", { class: "num", "data-price": b.price ?? "" }, b.revealed ? algo(b.price) : "sealed")));
  const table = h("div", { class: "table-wrap" }, h("table", { id: "bids-table" },
    h("caption", {}, `${j.bids.length} sealed bid${j.bids.length === 1 ? "" : "s"}` +
      (sealed ? ": prices stay hidden until the reveal window" : `, ${j.bids.filter((b) => b.revealed).length} revealed`)),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Bidder"), h("th", { scope: "col", class: "num" }, "Committed in round"),
      h("th", { scope: "col" }, "Commitment (sha256)"), h("th", { scope: "col", class: "num" }, "Revealed price"))),
    h("tbody", {}, rows.length ? rows : h("tr", {}, h("td", { colspan: "4" }, "No bid yet.")))));
  const parts = [
    h("h3", {}, `Job ${j.job_id}, cell `, h("span", { class: "mono" }, String(j.cell_id))),
    h("p", { id: "job-phase", "data-phase": phase }, h("strong", {}, jobText(phase, j.ours)),
      " (round ", h("span", { id: "job-round" }, now), `; budget ${algo(j.max_price)}` + (j.bond ? `, bond ${algo(j.bond)} per bid)` : ")")),
    timeline, table,
  ];
  const gate = j.chain || {};
  if (gate.min_jobs || gate.min_score_bps) {
    parts.splice(2, 0, h("p", { class: "help", id: "job-gate" },
      `Only robots with at least ${gate.min_jobs} paid job(s) and a record scoring at least ` +
      `${(gate.min_score_bps / 10000).toFixed(2)} may bid (the job's gate; a new identity scores 0.50).`));
  }
  if (j.tx && Object.keys(j.tx).length) parts.splice(2, 0, h("p", { class: "help", id: "job-txs" }, "Transactions:", txLinks(j.tx)));
  if (j.winner) parts.push(h("p", { id: "job-winner" }, `Awarded to ${who(j.winner_name, j.winner)} at ${algo(j.price)}.`));
  if (j.asset && j.asset_destroyed) {
    parts.push(h("p", { id: "job-nft-destroyed" }, `Map NFT ${j.asset} was destroyed: the dispute found the map bad (or was void).`));
  } else if (j.asset) parts.push(deliveryView(j, oj));
  if (j.dispute) parts.push(disputeView(j.dispute, now));
  if (oj && oj.notes && oj.notes.length) parts.push(h("p", { class: "help" }, `Orderer notes: ${oj.notes.join("; ")}`));
  // The round moves every poll: show it in place, rebuild the panel only when something else
  // changed (so that its buttons stay put under the person's pointer).
  // (the rounds left move every round: they are counted down in place, not re-rendered)
  const still = { ...j, round: null,
    rejection: j.rejection ? { ...j.rejection, rounds_left: null } : null,
    dispute: j.dispute ? { ...j.dispute, rounds_left: null } : null };
  const key = JSON.stringify([still, phase, S.maps.get(j.asset) || null]);
  if (S.rendered.job === key) {
    if ($("job-round")) $("job-round").textContent = now;
    updateCountdowns(now);
    return;
  }
  S.rendered.job = key;
  const hadFocus = document.activeElement && document.activeElement.id;
  const typed = $("reject-reason") ? $("reject-reason").value : ""; // a reason being written
  $("job").replaceChildren(...parts);
  if (typed && $("reject-reason")) $("reject-reason").value = typed;
  if (hadFocus && $(hadFocus)) $(hadFocus).focus();
}

function deliveryView(j, oj) {
  const m = S.maps.get(j.asset);
  const figure = [];
  if (m && m.metadata) {
    figure.push(h("button", { type: "button", class: "thumb", id: "btn-open-map", "aria-label": `Open the map of cell ${m.cell_id} full size`,
      onclick: () => openMap(m) }, h("img", {
      id: "map-image", src: m.preview, width: "220",
      alt: `Occupancy map of cell ${m.cell_id} delivered by ${m.metadata.robot_name || m.metadata.company}`,
    })), h("p", { class: "help" }, "Click the map to open it full size (zoom, pan, download PGM, YAML, PNG)."));
  }
  const facts = [];
  if (m && m.metadata) {
    const q = m.metadata.quality;
    facts.push(h("li", {}, "Map NFT ", ex("asset", j.asset), ` by ${m.metadata.robot_name || m.metadata.company}`),
      h("li", {}, `coverage ${q.coverage_permille}‰, ${q.resolution_m} m per map cell, ${q.distance_m.toFixed(1)} m driven`),
      h("li", { class: "mono" }, `metadata by CID, PNG ${m.metadata.files.png.slice(0, 20)}…`),
      m.ok ? h("li", { class: "ok", id: "map-check" }, "✓ fetched by CID and verified: metadata, map and on-chain hash agree")
        : h("li", { class: "error", id: "map-check" }, `✗ ${m.problems.join("; ")}`));
  } else if (m && m.error) {
    facts.push(h("li", { class: "error" }, m.error));
  }
  const actions = [];
  if (oj && oj.awaiting_acceptance) {
    actions.push(h("button", { type: "button", class: "primary", id: "btn-accept", onclick: () => accept(j.job_id) },
      `Accept the map and pay ${algo(j.price)}`));
    if (j.rejection) actions.push(rejectForm(j));
  } else if (oj && oj.state === "accepted") {
    actions.push(h("p", { class: "ok", id: "job-accepted" }, `Accepted: NFT ${j.asset} is yours.`));
  }
  return h("div", { class: "delivery" }, h("div", {}, figure), h("div", {}, h("ul", {}, facts), actions,
    h("p", { id: "accept-error", class: "error", role: "alert", hidden: true })));
}

// Reject with a reason: the orderer agent's own rejection (the reason as its evidence, a
// challenge bond at stake), shown with what it costs before the click.
function rejectForm(j) {
  const r = j.rejection;
  const deposits = `${algo(r.dispute_deposit)} for the dispute's box (back at the end)` +
    (r.record_deposit ? ` and ${algo(r.record_deposit)} for your reputation record (kept for good)` : "");
  return h("form", { id: "reject-form", class: "reject-form", onsubmit: (ev) => { ev.preventDefault(); reject(j.job_id); } },
    h("label", { for: "reject-reason" }, "Or reject it, saying why (one line)"),
    h("input", { id: "reject-reason", name: "reason", type: "text", required: true, maxlength: "200",
      placeholder: "e.g. rocks missing at the north-east corner", autocomplete: "off" }),
    h("p", { class: "help", id: "reject-terms" },
      `Rejecting puts a challenge bond of ${algo(r.bond)} at stake` +
      ` (the call pays ${algo(r.payment)}: the bond, ${deposits})` +
      `. The provider concedes (you get your escrow and bond back) or defends; then an auditor of a third company ` +
      `re-surveys sample spots, and the side the audit finds against pays the ${algo(r.audit_fee)} audit fee. ` +
      `Review window: until round ${r.review_end}.`),
    h("button", { type: "submit", id: "btn-reject", class: "danger" }, `Reject (bond ${algo(r.bond)})`));
}

async function reject(jobId) {
  const input = $("reject-reason");
  const reason = input ? input.value.trim() : "";
  const el = $("accept-error");
  if (!reason) {
    if (el) { el.hidden = false; el.textContent = "Say why you reject the map (one line)."; }
    if (input) input.focus();
    return;
  }
  const btn = $("btn-reject");
  if (btn) btn.disabled = true;
  try {
    const r = await post(`/api/jobs/${jobId}/reject`, { reason });
    announce(r.message);
    S.jobId = jobId;
    await poll();
  } catch (err) {
    if (el) { el.hidden = false; el.textContent = err.message; } else { announce(err.message); }
    if (btn) btn.disabled = false;
  }
}

// A dispute: its stage and deadline (from its box), the evidence fetched by CID, the auditor,
// the report with its per-spot scores, and who was paid what.
function disputeView(d, now) {
  const items = [
    h("li", { id: "dispute-stage", "data-stage": d.stage }, h("strong", {}, "Stage: "), d.stage_text),
  ];
  if (known(d.deadline)) {
    items.push(h("li", { id: "dispute-deadline", "data-deadline": String(d.deadline) }, `Deadline: round ${d.deadline}, `,
      h("span", { class: "window-left", "data-to": String(d.deadline) }, roundsLeftText(Math.max(0, d.deadline - now + 1))),
      " (then anyone can advance it: the silent side's default applies)"));
  }
  items.push(h("li", {}, `Rejected by ${who(d.orderer_name, d.orderer)} in round ${d.rejected_round}, bond ${algo(d.bond)}; evidence `,
    h("a", { href: d.evidence.url, target: "_blank", rel: "noopener", class: "mono", id: "dispute-evidence" }, `${d.evidence.cid.slice(0, 16)}…`),
    d.evidence.problems ? `: ${d.evidence.problems.join("; ")}` : (d.evidence.unavailable ? ` (${d.evidence.unavailable})` : "")));
  if (d.auditor) items.push(h("li", { id: "dispute-auditor" }, `Auditor: ${who(d.auditor_name, d.auditor)}`, d.attempts > 1 ? ` (draw ${d.attempts})` : ""));
  if (d.missed && d.missed.length) items.push(h("li", {}, `Silent auditors (stake burned): ${d.missed.map(short).join(", ")}`));
  if (d.audit) {
    const a = d.audit;
    items.push(h("li", { id: "dispute-audit", "data-passes": String(a.passes) },
      `Audit: ${a.passes} of ${a.spots} spots agree (${a.spots_needed} needed at ${a.spot_pass}‰): `,
      h("strong", {}, a.passed ? "passed" : "failed"), "; report ",
      h("a", { href: a.report_url, target: "_blank", rel: "noopener", class: "mono" }, `${a.report_cid.slice(0, 16)}…`),
      a.scores ? h("ol", { class: "spot-scores", "aria-label": "Scores per sample spot" }, a.scores.map((sc, i) =>
        h("li", { class: a.spot_passed[i] ? "ok" : "error" }, `spot ${i + 1}: ${sc}‰ ${a.spot_passed[i] ? "✓" : "✗"}`))) : null));
  }
  if (d.escalated) items.push(h("li", {}, "No independent auditor could be drawn: the arbiter decides"));
  else if (d.appellant) items.push(h("li", {}, `Appealed by ${who(d.appellant_name, d.appellant)}`));
  if (d.outcome) {
    const o = d.outcome;
    items.push(h("li", { id: "dispute-outcome", "data-outcome": o.outcome }, h("strong", {}, o.text), ` (round ${o.round}): `,
      `to the provider ${algo(o.to_winner)}, to the orderer ${algo(o.to_orderer)}, to the auditor ${algo(o.to_auditor)}, burned ${algo(o.burned)}`));
  }
  return h("section", { class: "dispute", "aria-label": "Dispute" }, h("h4", {}, "Dispute"), h("ul", {}, items));
}

async function accept(jobId) {
  const btns = document.querySelectorAll(`#btn-accept, #accept-${jobId}`);
  btns.forEach((b) => { b.disabled = true; });
  try {
    const r = await post(`/api/jobs/${jobId}/accept`, {});
    announce(r.message);
    S.jobId = jobId;
    await poll();
  } catch (err) {
    const el = $("accept-error");
    const text = err.message + (err.details.length ? `: ${err.details.join("; ")}` : "");
    if (el) { el.hidden = false; el.textContent = text; } else { announce(text); }
    btns.forEach((b) => { b.disabled = false; });
  }
}

// ---------------------------------------------------------------- robots and activity

function renderRobots(report) {
  replace("robots", "robots", report, () => {
    const out = [];
    for (const p of report.problems) out.push(h("p", { class: "help" }, p));
    if (!report.robots.length) { out.push(h("p", { class: "help" }, "No robot status found.")); return out; }
    out.push(h("div", { class: "table-wrap" }, h("table", {},
      h("thead", {}, h("tr", {}, ...["Robot", "Company", "Position (m)", "Won, to map", "Status"].map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, report.robots.map((r) => h("tr", { "data-robot": r.name },
        h("td", {}, h("span", { class: "dot", style: { background: robotColour(r.name) }, "aria-hidden": "true" }), " ", r.name),
        h("td", {}, r.company),
        h("td", { class: "num" }, r.visible ? `${r.x.toFixed(1)}, ${r.y.toFixed(1)}` : "not in this area"),
        h("td", { class: "num" }, r.queue.length),
        h("td", {}, r.stale ? `stale (${Math.round(r.age_s)} s)` : `live, round ${r.round}`)))))));
    return out;
  });
}

function renderActivity(items) {
  replace("activity", "activity", items, () => items.map((a) =>
    h("li", {}, h("time", {}, new Date(a.time * 1000).toLocaleTimeString()), a.text)));
}

// ---------------------------------------------------------------- market view

function table(caption, heads, rows, id) {
  return h("section", { class: "panel", "aria-label": caption },
    h("div", { class: "table-wrap" }, h("table", { id },
      h("caption", {}, `${caption} (${rows.length})`),
      h("thead", {}, h("tr", {}, heads.map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, rows.length ? rows : h("tr", {}, h("td", { colspan: String(heads.length) }, "none"))))));
}

function renderMarket(m) {
  replace("market", "market", m, () => [
    h("h2", {}, `Market at round ${m.round}`),
    table("Providers", ["Company", "Robot", "Address", "Registered", "Score", "Won", "Delivered", "Accepted",
        "Disputes won / lost", "Conceded", "Defaults", "Audits (overturned, missed)"], m.providers.map((p) => {
        const r = p.reputation || { counters: {} }, c = r.counters || {};
        return h("tr", { "data-provider": p.address },
          h("td", {}, p.name), h("td", {}, p.display), h("td", { class: "mono", title: p.address }, ex("account", p.address, short(p.address))),
          h("td", { class: "num" }, `round ${p.registered_round}`),
          h("td", { class: `num score${r.new ? " rep-new" : ""}`, "data-score": String(r.score) }, r.label),
          h("td", { class: "num" }, c.won || 0), h("td", { class: "num" }, c.delivered || 0),
          h("td", { class: "num" }, (c.accepted || 0) + (c.accepted_by_timeout || 0)),
          h("td", { class: "num" }, `${c.disputes_won || 0} / ${c.disputes_lost || 0}`), h("td", { class: "num" }, c.conceded || 0),
          h("td", { class: "num" }, c.defaults || 0),
          h("td", { class: "num" }, `${c.audits_done || 0} (${c.audits_overturned || 0}, ${c.audits_missed || 0})`));
      }), "providers-table"),
      table("Listings", ["NFT", "Cell", "Seller", "Price", "Listed"], m.listings.map((l) => h("tr", {},
        h("td", {}, ex("asset", l.asset_id)), h("td", { class: "mono" }, l.cell_id), h("td", {}, whoRep(l.seller_name, l.seller, l.seller_reputation)),
        h("td", { class: "num" }, algo(l.price)), h("td", { class: "num" }, `round ${l.listed_round}`))), "listings-table"),
    table("Jobs", ["Job", "Cell", "Orderer", "Phase", "Bids", "Revealed", "Budget", "Winner", "Price", "NFT"],
      m.jobs.map((j) => h("tr", { "data-job": String(j.job_id) },
        h("td", {}, h("button", { type: "button", onclick: () => { selectTab("order"); showJob(j.job_id, true); } }, `Job ${j.job_id}`)),
        h("td", { class: "mono" }, j.cell_id), h("td", {}, who(j.orderer_name, j.orderer)),
        h("td", { "data-phase": j.phase }, jobText(j.phase, S.network && j.orderer === S.network.orderer.address)),
        h("td", { class: "num" }, j.bids), h("td", { class: "num" }, j.reveals), h("td", { class: "num" }, algo(j.max_price)),
        h("td", {}, j.winner ? whoRep(j.winner_name, j.winner, j.winner_reputation) : "–"), h("td", { class: "num" }, j.price ? algo(j.price) : "–"),
        h("td", {}, j.asset ? ex("asset", j.asset) : "–"))), "jobs-table"),
    table("Bids", ["Job", "Bidder", "Committed", "Revealed", "Price", "Result"], m.bids.map((b) => h("tr", {},
      h("td", {}, b.job_id), h("td", {}, whoRep(b.name, b.bidder, b.reputation)), h("td", { class: "num" }, `round ${b.committed_round}`),
      h("td", { class: "num" }, b.revealed_round ? `round ${b.revealed_round}` : "–"),
      h("td", { class: "num" }, b.price !== null ? algo(b.price) : "sealed"),
      h("td", {}, b.winner ? "won" : (b.settled ? "settled" : "open")))), "bids-table-all"),
    table("Orderers", ["Orderer", "Address", "Jobs", "Score", "Rejections", "Upheld", "Overturned"], (m.orderers || []).map((o) => {
      const r = o.reputation;
      return h("tr", { "data-orderer": o.address }, h("td", {}, o.name || "–"),
        h("td", { class: "mono", title: o.address }, ex("account", o.address, short(o.address))), h("td", { class: "num" }, o.jobs),
        h("td", { class: `num score${r.new ? " rep-new" : ""}`, "data-score": String(r.score) }, r.label),
        h("td", { class: "num" }, r.rejections), h("td", { class: "num" }, r.rejections_upheld), h("td", { class: "num" }, r.rejections_overturned));
    }), "orderers-table"),
    table("Disputes", ["Job", "Cell", "Orderer", "Provider", "Stage", "Deadline", "Evidence", "Auditor", "Audit", "Outcome"],
      (m.disputes || []).map((d) => h("tr", { "data-job": String(d.job_id), "data-stage": d.stage },
        h("td", {}, h("button", { type: "button", onclick: () => { selectTab("order"); showJob(d.job_id, true); } }, `Job ${d.job_id}`)),
        h("td", { class: "mono" }, d.cell_id), h("td", {}, whoRep(d.orderer_name, d.orderer, d.orderer_reputation, "orderer")),
        h("td", {}, whoRep(d.winner_name, d.winner, d.winner_reputation)), h("td", {}, d.stage_text),
        h("td", { class: "num" }, known(d.deadline) ? `round ${d.deadline} (${roundsLeftText(Math.max(0, d.deadline - m.round + 1))})` : "–"),
        h("td", {}, h("a", { href: d.evidence.url, target: "_blank", rel: "noopener", class: "mono" }, `${d.evidence.cid.slice(0, 10)}…`),
          d.evidence.problems ? ` ${d.evidence.problems.join("; ")}` : ""),
        h("td", {}, d.auditor ? who(d.auditor_name, d.auditor) : "–"),
        h("td", {}, d.audit ? `${d.audit.passes} of ${d.audit.spots} spots ${d.audit.passed ? "passed" : "failed"}` +
          (d.audit.scores ? ` (${d.audit.scores.join(", ")}‰)` : "") : "–"),
        h("td", {}, d.outcome ? `${d.outcome.text}: provider ${algo(d.outcome.to_winner)}, orderer ${algo(d.outcome.to_orderer)}, ` +
          `auditor ${algo(d.outcome.to_auditor)}, burned ${algo(d.outcome.burned)}` : "open"))), "disputes-table"),
    table("Map NFTs", ["NFT", "Cell", "Job", "Made by", "Held by", "State", "Map"], m.nfts.map((n) => h("tr", {},
      h("td", {}, ex("asset", n.asset_id)), h("td", { class: "mono" }, n.cell_id), h("td", {}, n.job_id || "survey"), h("td", {}, who(n.maker_name, n.maker)),
      h("td", {}, n.holder ? who(n.holder_name, n.holder) : "the market"),
      h("td", {}, n.state + (n.listing_price ? ` at ${algo(n.listing_price)}` : "")),
      h("td", {}, h("a", { href: `/api/maps/${n.asset_id}/preview.png`, target: "_blank", rel: "noopener" }, `preview of NFT ${n.asset_id}`), " ",
        h("button", { type: "button", class: "open-map", "data-asset": String(n.asset_id), onclick: () => openMapById(n.asset_id) }, "open full size")))), "nfts-table"),
    table("Sales", ["NFT", "Cell", "Seller", "Buyer", "Price", "Round"], m.sales.map((x) => h("tr", {},
      h("td", {}, ex("asset", x.asset_id)), h("td", { class: "mono" }, x.cell_id), h("td", {}, ex("account", x.seller, short(x.seller))),
      h("td", {}, ex("account", x.buyer, short(x.buyer))),
      h("td", { class: "num" }, algo(x.price)), h("td", { class: "num" }, x.round))), "sales-table"),
  ]);
}

// ---------------------------------------------------------------- map viewer and site map export

const V = { zoom: 1, natural: [1, 1], drag: null };

function openViewer({ title, src, note, downloads, alt }) {
  $("viewer-title").textContent = title;
  $("viewer-note").textContent = note || "";
  $("viewer-downloads").replaceChildren(...downloads.map(([label, href, name]) =>
    h("a", { href, download: name, class: "download" }, `Download ${label}`)));
  const img = $("viewer-img");
  img.alt = alt || title;
  img.onload = () => { V.natural = [img.naturalWidth, img.naturalHeight]; zoomFit(); };
  img.src = src;
  const dialog = $("map-viewer");
  if (!dialog.open) dialog.showModal();
  $("viewer-stage").focus();
}

function setZoom(z, about) {
  const stage = $("viewer-stage");
  const old = V.zoom;
  V.zoom = Math.min(16, Math.max(0.1, z));
  const [ax, ay] = about || [stage.clientWidth / 2, stage.clientHeight / 2];
  const px = (stage.scrollLeft + ax) / old, py = (stage.scrollTop + ay) / old;
  const img = $("viewer-img");
  img.style.width = `${Math.round(V.natural[0] * V.zoom)}px`;
  img.style.height = `${Math.round(V.natural[1] * V.zoom)}px`;
  stage.scrollLeft = px * V.zoom - ax;
  stage.scrollTop = py * V.zoom - ay;
  $("zoom-level").textContent = `${Math.round(V.zoom * 100)}%`;
}

function zoomFit() {
  const stage = $("viewer-stage");
  const fit = Math.min(stage.clientWidth / V.natural[0], stage.clientHeight / V.natural[1]);
  setZoom(fit > 0 && Number.isFinite(fit) ? fit : 1);
}

function mapDownloads(id, cell) {
  return [["PGM", `/api/maps/${id}/map.pgm`, `cell-${cell}.pgm`], ["YAML", `/api/maps/${id}/map.yaml`, `cell-${cell}.yaml`],
    ["PNG", `/api/maps/${id}/preview.png`, `cell-${cell}.png`]];
}

function openMap(m) {
  const q = m.metadata.quality;
  openViewer({
    title: `Map NFT ${m.asset_id}: cell ${m.cell_id}`, src: m.preview,
    alt: `Occupancy map of cell ${m.cell_id}`,
    note: `${m.metadata.robot_name || m.metadata.company}; coverage ${q.coverage_permille}‰, ${q.resolution_m} m per map cell; ` +
      "files fetched by CID and verified by the server. The YAML names map.pgm: save the PGM beside it under that name.",
    downloads: mapDownloads(m.asset_id, m.cell_id),
  });
}

async function openMapById(id) {
  try {
    const m = S.maps.get(id) || await api(`/api/maps/${id}`);
    S.maps.set(id, m);
    if (!m.metadata) throw new Error(m.problems.join("; ") || "no metadata");
    openMap(m);
  } catch (err) {
    announce(`Map NFT ${id}: ${err.message}`);
  }
}

async function exportSiteMap() {
  const err = $("export-error");
  err.hidden = true;
  const btn = $("btn-export");
  btn.disabled = true;
  try {
    const body = S.selected.size ? { cells: [...S.selected].map(String) } : {};
    const r = await post("/api/site-map", body);
    openViewer({
      title: `Site map of ${r.cells.length} cell${r.cells.length > 1 ? "s" : ""}`, src: r.files["site.png"],
      alt: `Site map of cells ${r.cells.join(", ")}`,
      note: `${r.width} × ${r.height} map cells at ${r.resolution_m} m, one east-north frame at ` +
        `${r.frame.origin_lat.toFixed(6)}°, ${r.frame.origin_lon.toFixed(6)}°; loads in ROS map_server (site.yaml beside site.pgm).`,
      downloads: [["site.pgm", r.files["site.pgm"], "site.pgm"], ["site.yaml", r.files["site.yaml"], "site.yaml"],
        ["site.png", r.files["site.png"], "site.png"]],
    });
    announce(`Site map of ${r.cells.length} cells ready`);
  } catch (e) {
    err.textContent = e.message;
    err.hidden = false;
  } finally {
    btn.disabled = false;
  }
}

function setUpViewer() {
  const stage = $("viewer-stage");
  $("zoom-in").addEventListener("click", () => setZoom(V.zoom * 1.5));
  $("zoom-out").addEventListener("click", () => setZoom(V.zoom / 1.5));
  $("zoom-fit").addEventListener("click", zoomFit);
  $("zoom-full").addEventListener("click", () => setZoom(1));
  $("viewer-close").addEventListener("click", () => $("map-viewer").close());
  stage.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const r = stage.getBoundingClientRect();
    setZoom(V.zoom * (ev.deltaY < 0 ? 1.25 : 0.8), [ev.clientX - r.left, ev.clientY - r.top]);
  }, { passive: false });
  stage.addEventListener("pointerdown", (ev) => {
    ev.preventDefault(); // no native image drag: the picture pans
    V.drag = [ev.clientX, ev.clientY, stage.scrollLeft, stage.scrollTop];
    stage.setPointerCapture(ev.pointerId);
    stage.classList.add("dragging");
  });
  stage.addEventListener("pointermove", (ev) => {
    if (!V.drag) return;
    stage.scrollLeft = V.drag[2] - (ev.clientX - V.drag[0]);
    stage.scrollTop = V.drag[3] - (ev.clientY - V.drag[1]);
  });
  const end = () => { V.drag = null; stage.classList.remove("dragging"); };
  stage.addEventListener("pointerup", end);
  stage.addEventListener("pointercancel", end);
  stage.addEventListener("keydown", (ev) => {
    if (ev.key === "+" || ev.key === "=") setZoom(V.zoom * 1.5);
    else if (ev.key === "-") setZoom(V.zoom / 1.5);
    else if (ev.key === "0") zoomFit();
  });
  $("btn-export").addEventListener("click", exportSiteMap);
}

// ---------------------------------------------------------------- polling

let polling = false;

async function poll() {
  if (polling || S.paused) return; // S.paused: the page is drawn by hand (the browser tests)
  polling = true;
  try {
    const st = await api(`/api/state${S.areaQuery}`);
    S.state = st;
    $("banner").hidden = !st.error;
    $("banner").textContent = st.error ? `Chain problem: ${st.error} (retrying)` : "";
    $("net-round").textContent = st.round;
    noteRound(st.round);
    const hist = st.history;
    const behind = hist.chain_round - hist.read_to_round;
    $("history-note").hidden = behind < 20;
    $("history-note").textContent = `Reading the market's history from the chain: round ${hist.read_to_round} of ${hist.chain_round}…`;
    paint(st);
    renderOrders(st.orders);
    renderRobots(st.robots);
    renderActivity(st.activity);
    if (!S.jobPinned) {
      const next = jobToWatch(st.orders);
      if (next !== null) S.jobId = next;
    }
    await refreshJob();
    if (S.tab === "market") renderMarket(await api("/api/market"));
    if (S.tab === "mine" && Math.random() < 0.3) await loadMyMaps();
    if (Math.random() < 0.2) showHoldings((await api("/api/network")).orderer);
  } catch (err) {
    $("banner").hidden = false;
    $("banner").textContent = `Dashboard server unreachable: ${err.message}`;
  } finally {
    polling = false;
  }
}

const TABS = ["order", "market", "mine"];

function selectTab(name) {
  S.tab = name;
  for (const t of TABS) {
    const tab = $(`tab-${t}`);
    tab.setAttribute("aria-selected", t === name ? "true" : "false");
    tab.tabIndex = t === name ? 0 : -1;
    $(`view-${t}`).hidden = t !== name;
  }
  if (name === "market") api("/api/market").then(renderMarket).catch(() => {});
  if (name === "mine") loadMyMaps();
}

// ---------------------------------------------------------------- my maps: list, reprice, delist

async function loadMyMaps() {
  try {
    renderMyMaps((await api("/api/my-maps")).maps);
  } catch (err) {
    $("mine").replaceChildren(h("p", { class: "error", role: "alert" }, err.message));
  }
}

function renderMyMaps(maps) {
  replace("mine", "mine", maps, () => maps.length
    ? h("ul", { class: "my-maps" }, maps.map(mapCard))
    : h("p", { class: "help" }, "You hold no map NFT of this market yet."));
}

function mapCard(m) {
  const id = m.asset_id;
  const price = h("input", { type: "number", step: "0.000001", min: "0.1", id: `price-${id}`,
    value: m.price_microalgo ? String(m.price_microalgo / 1e6) : "0.5" });
  const err = h("p", { class: "error", role: "alert", id: `sell-error-${id}`, hidden: true });
  const act = (verb, withPrice) => async (ev) => {
    ev.target.disabled = true;
    err.hidden = true;
    try {
      const body = withPrice ? { price_algo: Number(price.value) } : {};
      const r = await post(`/api/maps/${id}/${verb}`, body);
      S.sellTx.set(id, { [verb === "delist" ? "delist" : "list"]: r.tx_id });
      announce(r.state === "listed" ? `NFT ${id} listed at ${algo(r.price_microalgo)}` : `NFT ${id} is back with you`);
      S.rendered.mine = null;
      await loadMyMaps();
    } catch (e) {
      err.textContent = e.message;
      err.hidden = false;
      ev.target.disabled = false;
    }
  };
  const buttons = m.state === "listed"
    ? [h("button", { type: "button", id: `reprice-${id}`, onclick: act("price", true) }, "Change price"),
      h("button", { type: "button", id: `delist-${id}`, onclick: act("delist", false) }, "Delist")]
    : [h("button", { type: "button", class: "primary", id: `list-${id}`, onclick: act("list", true) }, "List for sale")];
  return h("li", { class: "map-card", "data-asset": String(id) },
    h("button", { type: "button", class: "thumb", "aria-label": `Open the map of cell ${m.cell_id} full size`, onclick: () => openMapById(id) },
      h("img", { src: m.preview, width: "160", alt: `Map of cell ${m.cell_id}` })),
    h("div", {},
      h("h3", {}, `NFT ${id}, cell ${m.cell_id}`),
      h("p", { class: "map-state", id: `state-${id}` }, m.state === "listed"
        ? `listed at ${algo(m.price_microalgo)} until round ${m.expires_round}` : "held by you"),
      h("p", { class: "help" }, `coverage ${m.coverage_permille}‰, ${m.resolution_m} m per map cell`, txLinks(S.sellTx.get(id))),
      h("label", { for: `price-${id}` }, "Price, ALGO "), price, " ", buttons, err));
}

async function goto(ev) {
  ev.preventDefault();
  const text = $("goto-input").value.trim();
  const rings = $("goto-rings").value;
  let q;
  if (!text) { q = ""; }
  else if (text.includes(",")) q = `?near=${encodeURIComponent(text)}&rings=${rings}`;
  else q = `?centre=${encodeURIComponent(text)}&rings=${rings}`;
  try {
    await loadArea(q);
    announce(`Showing ${S.area.cells.length} cells`);
  } catch (err) {
    announce(err.message);
    $("area-caption").textContent = err.message;
  }
}

async function main() {
  renderSelection();
  setUpFieldErrors();
  $("btn-quote").addEventListener("click", getQuotes);
  // the phone's bar: the same actions as the form's buttons, then the answer in view
  $("bar-quote").addEventListener("click", async () => { await getQuotes(); $("quotes").scrollIntoView({ block: "start" }); });
  $("bar-order").addEventListener("click", () => $("order-form").requestSubmit($("btn-order")));
  $("order-form").addEventListener("submit", placeOrder);
  $("btn-clear").addEventListener("click", () => { S.selected.clear(); renderSelection(); if (S.state) paint(S.state); });
  $("goto").addEventListener("submit", goto);
  setUpViewer();
  window.addEventListener("resize", () => { if (S.area) setViewBox(S.area.bbox); });
  $("goto-site").addEventListener("click", () => { $("goto-input").value = ""; loadArea(""); });
  for (const el of $("order-form").elements) el.addEventListener("input", () => { el.dataset.touched = "1"; });
  $("tab-order").addEventListener("click", () => selectTab("order"));
  $("tab-market").addEventListener("click", () => selectTab("market"));
  $("tab-mine").addEventListener("click", () => selectTab("mine"));
  $("view-market").hidden = true;
  $("view-mine").hidden = true;
  document.querySelector('[role="tablist"]').addEventListener("keydown", (ev) => {
    if (ev.key === "ArrowRight" || ev.key === "ArrowLeft") {
      const step = ev.key === "ArrowRight" ? 1 : TABS.length - 1;
      const next = TABS[(TABS.indexOf(S.tab) + step) % TABS.length];
      selectTab(next);
      $(`tab-${next}`).focus();
    }
  });
  S.tab = "order";
  try {
    await loadNetwork();
    await loadArea("");
  } catch (err) {
    $("banner").hidden = false;
    $("banner").textContent = err.message;
  }
  await poll();
  setInterval(poll, POLL_MS);
}

document.addEventListener("DOMContentLoaded", main);
