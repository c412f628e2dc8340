// The studio page: draws the shape, turns clicks into picks and drags into edits,
// and shows what the server reports. 2D: the server's field image. 3D: the server's
// mesh of the field, drawn here with WebGL (viewer.js), so orbit and zoom need no
// request; a click casts the camera ray at that mesh and the server moves the hit
// onto the exact surface. Drag targets move on the plane through the picked point
// parallel to the screen, as the paper's tool does.

import { MeshView, cameraFrame, dot, sub, unpackMesh, unpackOffsets } from "/viewer.js";

const $ = (id) => document.getElementById(id);
const canvas = $("view");
const ctx = canvas.getContext("2d");
const W = canvas.width;
// 2D: the field image's size. 3D: the mesh's resolution (the server's default).
const FULL = 512;
let meshView = null;
let meshLoaded = null; // {vertices, triangles, ms} of the last mesh
let meshToken = null; // the server's name for the mesh shown (a live drag from it sends no mesh again)

let model = null;
let session = null;
let state = null;
let cam = null;
let image = null;
let extras = []; // pins and floating points: {kind, point}
let drag = null; // {source, from: [px, py], to: [px, py], up: bool}
let orbit = null; // {from, orbit, elevation}
let rendering = false;
let pendingRender = false;
let lastDrag = null; // the drag of the current edit, for drawing
let live = null; // the live drag: {events, sending, pending, released}
let surfaces = 0; // surfaces drawn (meshes in 3D, field images in 2D)
const liveStats = { frames: [], final: null }; // the last drag's surfaces: {at, version, kind, format, faces, error, theta, …}

window.studio = {
  get model() { return model; },
  get session() { return session; },
  get state() { return state; },
  get mesh() { return meshLoaded && { ...meshLoaded, version: meshView.version }; },
  get surfaces() { return surfaces; },
  get live() { return liveStats; },
  get camera() { return cam; },
  // The mesh under a pixel of the view (3D), as a click would find it.
  surfaceAt: (px, py) => (meshView ? meshView.intersect(cam, px, py, W) : null),
  // The mesh drawn now, the mesh frame it was carried from (same faces) and the θ
  // of the live frame it came from (a test compares both with an exact mesh at
  // that θ).
  snapshot: () => meshView && meshView.positions && {
    positions: Array.from(meshView.positions), indices: Array.from(meshView.indices),
    base: meshView.base ? Array.from(meshView.base.positions) : null,
    frame: liveStats.frames[liveStats.frames.length - 1] || null,
  },
};

function setState(s) { document.body.dataset.state = s; }

// An element with attributes and children; a string child goes in as text, never
// as markup: every string the page shows (model and parameter names, meanings,
// file names, notes, errors) comes from a file someone else may have written.
function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) if (v !== undefined && v !== null) el.setAttribute(k, v);
  el.append(...children.flat().filter((c) => c !== null && c !== undefined).map((c) => (c instanceof Node ? c : String(c))));
  return el;
}

function status(text, error = false) {
  const el = $("status");
  el.textContent = text;
  el.classList.toggle("error", error);
}

async function api(method, path, body) {
  const opts = { method, headers: {} };
  // The studio takes POSTs only as JSON (a cross-site form cannot send it).
  if (body === undefined && method === "POST") body = {};
  if (body !== undefined) {
    opts.headers["content-type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const type = r.headers.get("content-type") || "";
  const data = type.includes("json") ? await r.json() : await r.blob();
  if (!r.ok) throw new Error(data.error || `${r.status} ${r.statusText}`);
  return data;
}

const sess = (p) => `/api/sessions/${session}${p}`;

// ---- geometry of the view ----

function pixelToWorld([px, py]) {
  const s = (2 * model.extent) / W;
  return [(px - W / 2) * s, (W / 2 - py) * s];
}

function worldToPixel(p) {
  const s = W / (2 * model.extent);
  return [p[0] * s + W / 2, W / 2 - p[1] * s];
}

// The camera is viewer.js's, the renderer's orbit camera (idrag_render::Camera).
function project(p) {
  const { eye, right: r, up: u, forward: f, tanHalf: t } = cameraFrame(cam);
  const d = sub(p, eye);
  const z = dot(d, f);
  if (z <= 1e-6) return null;
  return [((dot(d, r) / z / t) + 1) * 0.5 * W, (1 - dot(d, u) / z / t) * 0.5 * W];
}

function toPixel(p) { return p.length === 2 ? worldToPixel(p) : project(p); }

// Where the drag's target is: 2D the field point under the mouse; 3D the point on
// the plane through the source parallel to the screen (paper §4).
function targetOf(d) {
  if (model.dim === 2) return pixelToWorld(d.to);
  const { eye, right: r, up: u, forward: f, tanHalf } = cameraFrame(cam);
  const z = dot(sub(d.source, eye), f);
  const scale = (2 * z * tanHalf) / W;
  const dx = d.to[0] - d.from[0], dy = d.to[1] - d.from[1];
  return [0, 1, 2].map((k) => d.source[k] + (dx * r[k] - dy * u[k]) * scale);
}

// ---- drawing ----

function marker(p, kind, colour) {
  const q = toPixel(p);
  if (!q) return;
  ctx.fillStyle = colour;
  ctx.strokeStyle = "#000";
  ctx.lineWidth = 1;
  ctx.beginPath();
  if (kind === "pin") ctx.rect(q[0] - 5, q[1] - 5, 10, 10);
  else if (kind === "floating") { ctx.moveTo(q[0], q[1] - 7); ctx.lineTo(q[0] + 7, q[1]); ctx.lineTo(q[0], q[1] + 7); ctx.lineTo(q[0] - 7, q[1]); ctx.closePath(); }
  else ctx.arc(q[0], q[1], 5, 0, 2 * Math.PI);
  ctx.fill();
  ctx.stroke();
}

function arrow(a, b, colour) {
  const p = toPixel(a), q = toPixel(b);
  if (!p || !q) return;
  ctx.strokeStyle = colour;
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(p[0], p[1]);
  ctx.lineTo(q[0], q[1]);
  ctx.stroke();
}

function draw() {
  ctx.clearRect(0, 0, W, W);
  if (meshView) meshView.draw(cam);
  else if (image) ctx.drawImage(image, 0, 0, W, W);
  if (lastDrag && !drag) {
    arrow(lastDrag.source, lastDrag.target, "rgba(200,40,40,0.5)");
    marker(lastDrag.target, "target", "rgba(230,60,60,0.6)");
  }
  for (const e of extras) marker(e.point, e.kind, e.kind === "pin" ? "#2a7" : "#e90");
  if (drag && drag.source) {
    const t = targetOf(drag);
    arrow(drag.source, t, "#d22");
    marker(drag.source, "source", "#fff");
    marker(t, "target", "#d22");
  }
}

// ---- rendering ----

function variant() {
  return $("baseline").checked && state && state.edit && state.edit.baseline ? "baseline" : "current";
}

// Fetches the shape of the shown variant: 2D its field image, 3D its mesh.
async function render() {
  if (rendering) { pendingRender = true; return; }
  rendering = true;
  canvas.classList.add("stale");
  try {
    if (model.dim === 3) {
      const t0 = performance.now();
      const r = await fetch(sess(`/mesh?variant=${variant()}`));
      if (!r.ok) throw new Error((await r.json()).error || r.statusText);
      meshToken = r.headers.get("x-idrag-mesh");
      const info = meshView.setMesh(await unpackMesh(await r.arrayBuffer()));
      meshLoaded = { ...info, ms: performance.now() - t0, at: performance.now() };
    } else {
      const blob = await api("GET", sess(`/view?size=${FULL}&variant=${variant()}`));
      image = await createImageBitmap(blob);
    }
    surfaces += 1;
    draw();
  } catch (e) {
    status(`render: ${e.message}`, true);
  } finally {
    rendering = false;
    canvas.classList.remove("stale");
    if (pendingRender) { pendingRender = false; await render(); }
  }
}

// ---- state ----

function fmt(v, d = 4) { return Number.isFinite(v) ? v.toFixed(d) : String(v); }

function showState() {
  $("undo").disabled = !state.can_undo;
  $("redo").disabled = !state.can_redo;
  const e = state.edit;
  const rep = e ? ($("baseline").checked && e.baseline ? e.baseline : e.report) : null;
  if (rep) {
    const rows = rep.constraints.map((c, i) => h("tr", null,
      h("td", null, `${i}: ${c.kind}`),
      h("td", null, c.kind === "floating" ? "moved " + fmt(c.residual) : "|f(q)| " + c.residual.toExponential(2)),
      h("td", null, `κ ${c.curvature_before.map((k) => fmt(k, 2)).join(", ")} → ${c.curvature_after.map((k) => fmt(k, 2)).join(", ")}`)));
    $("report").replaceChildren(
      h("h2", null, `${rep.baseline ? "Baseline" : "Edit"} ${state.position} of ${state.length}`),
      h("p", { id: "energies" }, `E ${rep.energy_before.toExponential(3)} → ${rep.energy_after.toExponential(3)} in ${rep.iterations} iterations (${rep.stop_reason}, ${fmt(rep.seconds, 2)} s, ${rep.path} ${rep.precision})`),
      h("table", null, rows),
      // replaceChildren writes a null argument as the text "null".
      ...(rep.notes.length ? [h("ul", { class: "notes" }, rep.notes.map((n) => h("li", null, n)))] : []));
    lastDrag = null;
    const d = rep.constraints.find((c) => c.kind === "drag" || (c.kind === "pin" && c.weights.tilt > 0));
    if (d) lastDrag = { source: d.source, target: d.target };
  } else {
    $("report").replaceChildren(h("h2", null, "No edit yet"));
    lastDrag = null;
  }
  if (state.parameters.length) {
    const rows = state.parameters.map((p) => h("tr", { class: Math.abs(p.value - p.opened) > 1e-9 ? "changed" : null, title: p.meaning || null },
      h("td", null, p.name), h("td", null, fmt(p.value)), h("td", null, fmt(p.opened)),
      h("td", null, p.min === null ? "" : fmt(p.min, 2) + " … " + fmt(p.max, 2)),
      h("td", null, p.meaning)));
    $("parameters").replaceChildren(h("h2", null, "Parameters"),
      h("table", null, h("tr", null, ["name", "value", "opened", "range", "meaning"].map((t) => h("th", null, t))), rows));
  } else {
    $("parameters").replaceChildren(h("h2", null, "Latent code"),
      h("p", null, `|z| = ${fmt(state.latent_norm)}, |z − z`, h("sub", null, "opened"), `| = ${fmt(state.latent_change)}`));
  }
  const shape = model.dim === 3 ? "shape.obj?resolution=128" : "shape.png?size=1024";
  $("export-shape").href = sess(`/export/${shape}&variant=${variant()}`);
  $("export-shape").textContent = model.dim === 3 ? "shape.obj" : "shape.png";
  $("export-shape").download = model.dim === 3 ? "shape.obj" : "shape.png";
  $("export-edit").href = e ? sess("/export/edit.json") : "#";
  $("replay").textContent = e ? `replay: ${state.replay_command}` : "";
  $("extras").textContent = extras.length ? extras.map((x) => `${x.kind} at (${x.point.map((v) => fmt(v, 3)).join(", ")})`).join("; ") : "none";
}

async function refresh(withRender = true) {
  state = await api("GET", sess(""));
  showState();
  if (withRender) await render();
}

// ---- edits ----

function terms(withTilt) {
  const w = Number($("weight").value);
  const t = {};
  if ($("orientation").checked) t.orientation = w;
  if ($("curvature").checked) t.curvature = { weight: w, alpha: Number($("alpha").value) };
  if (withTilt && $("tilt").checked) {
    t.tilt = { weight: w, angle_deg: Number($("angle").value) };
    if (model.dim === 3) t.tilt.axis = cameraFrame(cam).forward; // rotate in the screen's plane
  }
  return t;
}

function spec(source, target, kind = "drag") {
  const constraints = [kind === "pin"
    ? { kind: "pin", point: source, terms: terms(true) }
    : { kind: "drag", source, target, terms: terms(true) }];
  for (const x of extras) {
    if (x.kind === "pin") constraints.push({ kind: "pin", point: x.point, terms: terms(false) });
    else {
      const t = terms(false);
      if (!t.orientation && !t.curvature) t.curvature = Number($("weight").value);
      constraints.push({ kind: "floating", point: x.point, terms: t });
    }
  }
  const solver = $("method").value === "adam"
    ? {
      method: "adam",
      iterations: Number($("iterations").value),
      learning_rate: Number($("lr").value),
      steps: Number($("steps").value),
      stop_tolerance: 1e-6,
      stop_window: 50,
    }
    : { method: "lm", steps: Number($("steps").value) };
  return { constraints, solver };
}

async function follow(what) {
  setState("running");
  $("cancel").disabled = false;
  try {
    for (;;) {
      const j = await api("GET", sess("/job"));
      $("progress").max = Math.max(j.total, 1);
      $("progress").value = j.iteration;
      if (j.state === "running") {
        status(`${what} (${j.phase}): iteration ${j.iteration} of ${j.total}${j.energy === null ? "" : ", E " + j.energy.toExponential(3)}`);
        await new Promise((r) => setTimeout(r, 100));
        continue;
      }
      $("cancel").disabled = true;
      if (j.state === "failed") { status(`${what} failed: ${j.error}`, true); setState("error"); return; }
      await refresh();
      if (j.state === "cancelled") { status(`${what} cancelled; the shape is unchanged`); setState("idle"); return; }
      $("progress").value = $("progress").max;
      const r = state.edit && state.edit.report;
      status(r ? `done: ${r.stop_reason} after ${r.iterations} iterations, E ${r.energy_after.toExponential(3)}` : "done");
      setState("done");
      return;
    }
  } catch (e) {
    $("cancel").disabled = true;
    status(`${what}: ${e.message}`, true);
    setState("error");
  }
}

async function runEdit(source, target, kind = "drag") {
  try {
    await api("POST", sess("/edit"), { spec: spec(source, target, kind), with_baseline: $("baseline").checked });
  } catch (e) {
    status(`edit refused: ${e.message}`, true);
    setState("error");
    draw();
    return;
  }
  await follow("editing");
}

// ---- live dragging ----
// The drag starts on the server when the source is picked; every mouse move sends
// the newest target (one request in flight, later moves replace the waiting one),
// and the server streams back a surface for each θ it reaches: the mesh shown
// carried there (one offset a vertex along the normals the page has, while the
// topology stays), with exact refreshes behind it. On release the server solves the drag as one edit and streams the
// exact surface.

// The binary live stream (GET live/frames, crates/studio/src/stream.rs): messages of
// a u32 header length, the JSON header (with the event's name as `event`), a u32
// payload length and the payload, little-endian. Each message goes to `onEvent`.
async function readFrames(url, signal, onEvent) {
  const r = await fetch(url, { signal, cache: "no-store" });
  if (!r.ok) throw new Error(`live stream: ${(await r.json().catch(() => ({}))).error || r.status}`);
  const reader = r.body.getReader();
  const text = new TextDecoder();
  let buf = new Uint8Array(1 << 16), len = 0;
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    if (len + value.length > buf.length) {
      const grown = new Uint8Array(Math.max(2 * buf.length, len + value.length));
      grown.set(buf.subarray(0, len));
      buf = grown;
    }
    buf.set(value, len);
    len += value.length;
    let at = 0;
    for (;;) {
      if (len - at < 4) break;
      const view = new DataView(buf.buffer, at, len - at);
      const h = view.getUint32(0, true);
      if (len - at < 8 + h) break;
      const p = view.getUint32(4 + h, true);
      if (len - at < 8 + h + p) break;
      const header = JSON.parse(text.decode(buf.subarray(at + 4, at + 4 + h)));
      const payload = buf.slice(at + 8 + h, at + 8 + h + p);
      at += 8 + h + p;
      onEvent(header, payload);
    }
    buf.copyWithin(0, at, len);
    len -= at;
  }
}

async function showSurface(f) {
  if (f.format === "none") return;
  const t0 = performance.now();
  const bytes = f.bytes;
  const frame = f.format === "mesh" ? await f.unpacked : f.format === "offsets" ? unpackOffsets(bytes.buffer) : null;
  const t1 = performance.now();
  if (frame) {
    const info = f.format === "mesh" ? meshView.setMesh(frame) : meshView.setOffsets(frame);
    if (f.format === "mesh") meshToken = f.page_mesh === undefined ? null : String(f.page_mesh);
    meshLoaded = { ...info, ms: f.solve_ms + f.surface_ms, at: performance.now(), resolution: f.resolution, kind: f.kind };
  } else {
    image = await createImageBitmap(new Blob([bytes], { type: "image/png" }));
  }
  surfaces += 1;
  const t2 = performance.now();
  draw();
  const rec = {
    at: performance.now(), version: f.version, resolution: f.resolution, iteration: f.iteration, ms: f.solve_ms + f.surface_ms,
    kind: f.kind, format: f.format, faces: f.faces, error: f.error, theta: f.theta,
    decode_ms: t1 - t0, upload_ms: t2 - t1, draw_ms: performance.now() - t2,
  };
  if (f.final) liveStats.final = rec; else liveStats.frames.push(rec);
  if (f.final) {
    endLive();
    await refresh(false);
    const r = state.edit && state.edit.report;
    status(r ? `done: ${r.stop_reason} after ${r.iterations} iterations, E ${r.energy_after.toExponential(3)}` : "done");
    $("cancel").disabled = true;
    setState("done");
  } else if (!live || !live.released) {
    const err = f.error === null ? "" : `, |f| ≈ ${f.error.toExponential(1)}`;
    const what = f.format === "png" ? `image ${f.resolution}²` : `${f.kind} surface, ${f.faces} faces${err}`;
    status(`dragging: ${f.iteration} iterations, E ${f.energy.toExponential(3)}, ${what}${f.note ? ` (${f.note})` : ""}`);
  }
}

function endLive() {
  if (live && live.events) live.events.abort();
  live = null;
  if (meshView && !meshView.smooth) {
    meshView.smooth = true;
    draw();
  }
}

async function startLive(source) {
  liveStats.frames = [];
  liveStats.final = null;
  live = { events: null, sending: false, pending: null, released: null, ready: false };
  if (meshView) meshView.smooth = false;
  const mine = live;
  setState("running");
  $("cancel").disabled = false;
  try {
    await api("POST", sess("/live"), { spec: spec(source, source), with_baseline: $("baseline").checked });
  } catch (e) {
    if (live === mine) endLive();
    drag = null;
    status(`edit refused: ${e.message}`, true);
    setState("error");
    draw();
    return;
  }
  if (live !== mine) {
    // The click ended before the drag started on the server: end it there too.
    await api("DELETE", sess("/job")).catch(() => {});
    return;
  }
  live.events = new AbortController();
  // One surface at a time, the newest first: frames that came while one was drawn
  // are skipped, except the last whole mesh (the offsets after it need it).
  let newest = null, mesh = null, drawing = false;
  const drain = async () => {
    drawing = true;
    try {
      while (newest) {
        const f = newest, m = mesh;
        newest = mesh = null;
        if (m && m !== f) await showSurface(m);
        await showSurface(f);
      }
    } catch (e) {
      status(`surface: ${e.message}`, true);
    } finally {
      drawing = false;
    }
  };
  const ended = async (e) => {
    endLive();
    $("cancel").disabled = true;
    await refresh();
    if (e.state === "failed") { status(`edit failed: ${e.error}`, true); setState("error"); }
    else { status("edit cancelled; the shape is unchanged"); setState("idle"); }
  };
  // The server ends the stream after the final surface or the end event.
  // The mesh shown is the drag's first mesh when the server made it: the stream
  // then sends only offsets along its normals.
  const have = meshToken ? `?mesh=${meshToken}` : "";
  readFrames(sess(`/live/frames${have}`), live.events.signal, (f, bytes) => {
    if (f.event === "end") { ended(f); return; }
    f.bytes = bytes;
    // A mesh is inflated as it comes, so that it is ready when drawn.
    if (f.format === "mesh") {
      f.unpacked = unpackMesh(bytes.buffer);
      f.unpacked.catch(() => {});
    }
    if (f.format !== "offsets") mesh = f;
    newest = f;
    if (!drawing) drain();
  }).catch((e) => {
    if (e.name !== "AbortError" && live === mine) status(`live stream: ${e.message}`, true);
  });
  live.ready = true;
  if (live.released) sendRelease(live.released);
  else if (live.pending) sendTarget(live.pending);
}

async function sendTarget(target) {
  if (!live) return;
  live.pending = target;
  if (live.sending || !live.ready || live.released) return;
  live.sending = true;
  while (live && live.pending && !live.released) {
    const t = live.pending;
    live.pending = null;
    try { await api("POST", sess("/live/target"), { target: t }); } catch (e) { status(e.message, true); break; }
  }
  if (live) live.sending = false;
}

async function sendRelease(target) {
  live.released = target;
  if (!live.ready) return;
  status("released: solving the drag as one edit");
  try { await api("POST", sess("/live/release"), { target }); } catch (e) {
    endLive();
    status(`release: ${e.message}`, true);
    setState("error");
  }
}

// ---- mouse ----

function pixel(ev) {
  const r = canvas.getBoundingClientRect();
  return [((ev.clientX - r.left) * W) / r.width, ((ev.clientY - r.top) * W) / r.height];
}

async function pickAt(px) {
  let body;
  if (model.dim === 2) body = { point: pixelToWorld(px), radius: (12 * 2 * model.extent) / W };
  else {
    const hit = meshView.intersect(cam, px[0], px[1], W);
    if (!hit) throw new Error("no surface there");
    body = { hit: hit.point };
  }
  return api("POST", sess("/pick"), body);
}

async function finishDrag() {
  const d = drag;
  drag = null;
  const moved = Math.hypot(d.to[0] - d.from[0], d.to[1] - d.from[1]);
  if (moved < 2) {
    // No drag: the live job ends without an edit.
    if (live) {
      endLive();
      await api("DELETE", sess("/job")).catch(() => {});
      await waitIdle();
    }
    // A click with the tilt on turns the surface where it is (a pin with a tilt, Fig. 2).
    if ($("tilt").checked) { runEdit(d.source, d.source, "pin"); return; }
    setState("idle");
    draw();
    status("drag the point to move it (or turn on tilt and click to tilt it in place)");
    return;
  }
  const target = targetOf(d);
  lastDrag = { source: d.source, target };
  draw();
  if (live) sendRelease(target); else runEdit(d.source, target);
}

// Waits until the session's job has ended (a cancelled live drag).
async function waitIdle() {
  for (let i = 0; i < 100; i++) {
    const j = await api("GET", sess("/job")).catch(() => null);
    if (!j || j.state !== "running") return;
    await new Promise((r) => setTimeout(r, 50));
  }
}

canvas.addEventListener("mousedown", async (ev) => {
  ev.preventDefault();
  if (!state || document.body.dataset.state === "running") return;
  const px = pixel(ev);
  const mode = ev.shiftKey ? "pin" : ev.altKey ? "floating" : "drag";
  if (mode === "drag") drag = { source: null, from: px, to: px, up: false };
  let hit;
  try {
    hit = await pickAt(px);
  } catch (e) {
    if (model.dim === 3 && mode === "drag" && drag && !drag.up) {
      drag = null;
      orbit = { from: px, orbit: cam.orbit, elevation: cam.elevation };
      status("orbiting");
    } else {
      drag = null;
      status(e.message, true);
    }
    return;
  }
  if (mode !== "drag") {
    extras.push({ kind: mode, point: hit.point });
    showState();
    draw();
    return;
  }
  if (!drag) return;
  drag.source = hit.point;
  status(`source at (${hit.point.map((v) => v.toFixed(3)).join(", ")}): drag it`);
  if (drag.up) { finishDrag(); return; }
  draw();
  // A tilt pin is a click, not a live drag.
  if (!$("tilt").checked) await startLive(hit.point);
  if (drag && drag.source && live) sendTarget(targetOf(drag));
});

window.addEventListener("mousemove", (ev) => {
  if (drag) {
    drag.to = pixel(ev);
    if (drag.source) { draw(); if (live) sendTarget(targetOf(drag)); }
  }
  if (orbit) {
    const px = pixel(ev);
    cam.orbit = orbit.orbit - (px[0] - orbit.from[0]) * 0.4;
    cam.elevation = Math.max(-85, Math.min(85, orbit.elevation + (px[1] - orbit.from[1]) * 0.4));
    draw();
  }
});

window.addEventListener("mouseup", (ev) => {
  if (drag) {
    drag.to = pixel(ev);
    drag.up = true;
    if (drag.source) finishDrag();
  }
  if (orbit) { orbit = null; status(""); }
});

canvas.addEventListener("wheel", (ev) => {
  if (!model || model.dim !== 3) return;
  ev.preventDefault();
  cam.distance = Math.max(1.2, Math.min(20, cam.distance * Math.exp(ev.deltaY * 0.001)));
  draw();
}, { passive: false });

// ---- buttons ----

async function history(what) {
  try {
    state = await api("POST", sess(`/${what}`));
    showState();
    await render();
    status(`${what}: edit ${state.position} of ${state.length}`);
  } catch (e) { status(e.message, true); }
}

$("undo").onclick = () => history("undo");
$("redo").onclick = () => history("redo");
$("reset").onclick = () => history("reset");
$("cancel").onclick = () => api("DELETE", sess("/job")).catch((e) => status(e.message, true));
const adamOnly = () => document.querySelectorAll("label.adam").forEach((l) => { l.hidden = $("method").value !== "adam"; });
$("method").onchange = adamOnly;
adamOnly();
$("clear-extras").onclick = () => { extras = []; showState(); draw(); };
$("baseline").onchange = async () => {
  if ($("baseline").checked && state.edit && !state.edit.baseline) {
    try {
      await api("POST", sess("/baseline"));
    } catch (e) { status(e.message, true); return; }
    await follow("baseline");
  } else {
    showState();
    await render();
  }
};

async function start() {
  try {
    model = await api("GET", "/api/model");
    cam = { ...model.camera };
    document.body.dataset.dim = model.dim;
    if (model.dim === 3) meshView = new MeshView($("gl"));
    $("model-name").textContent = model.title;
    $("model-name").title = model.describe;
    $("model-kind").textContent = model.describe;
    $("model-about").textContent = model.description || "";
    document.title = `${model.title} · implicit-drag studio`;
    $("help").textContent = model.dim === 2
      ? "Click on the outline and drag: the point follows the mouse. Shift+click pins, Alt+click floats."
      : "Click on the shape and drag: the target moves on the plane parallel to the screen. Drag the background to orbit, wheel to zoom. Shift+click pins, Alt+click floats.";
    state = await api("POST", "/api/sessions");
    session = state.session;
    showState();
    await render();
    setState("idle");
    status("ready");
  } catch (e) {
    status(`cannot start: ${e.message}`, true);
    setState("error");
  }
}

start();
