// End-to-end test of the studio's 3D view in headless Chromium (WebGL on
// SwiftShader), run by tests/pipeline.rs:
//
//   node tests/e2e/studio3d.mjs URL OUTDIR
//
// The server must have a 3D checkpoint open (`idrag studio --model checkpoints/tables
// --shape 0`). The script waits for the mesh, orbits (and checks that no request
// went to the server for it), clicks on the table top, drags upward in many small
// moves (a live drag: the page must draw surfaces the server streams before the
// release, and keeps one drawn half way with its θ as live-frame.obj/json), waits
// for the edit's final surface, saves screenshots and the edit file, and prints a
// JSON summary for the Rust test.

import { args, check, launch } from "./browser.mjs";
import { writeFileSync } from "node:fs";

const [url, out] = args("studio3d.mjs");
const median = (v) => [...v].sort((a, b) => a - b)[Math.floor(v.length / 2)];

const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 900 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  const requests = [];
  page.on("request", (r) => requests.push(new URL(r.url()).pathname));
  await page.goto(url);
  await page.waitForSelector("body[data-state=idle]", { timeout: 60000 });
  const model = await page.evaluate(() => window.studio.model);
  check(model.dim === 3 && model.kind === "neural", `expected a 3D checkpoint, got ${JSON.stringify(model)}`);
  const header = await page.locator("#model-name").textContent();
  check(header === "checkpoints/tables, shape 0", `the header names ${JSON.stringify(header)}, not the checkpoint and shape`);
  const mesh0 = await page.evaluate(() => window.studio.mesh);
  check(mesh0 && mesh0.triangles > 1000, `no mesh loaded: ${JSON.stringify(mesh0)}`);
  const box = await page.locator("#view").boundingBox();
  const toPage = ([px, py]) => [box.x + (px * box.width) / 512, box.y + (py * box.height) / 512];
  const before = await page.locator("#canvases").screenshot({ path: `${out}/before.png` });

  // Orbit by dragging the background: the picture turns, the server hears nothing.
  const n0 = requests.length;
  const [ox, oy] = toPage([30, 480]);
  await page.mouse.move(ox, oy);
  await page.mouse.down();
  await page.mouse.move(ox + 60, oy - 10, { steps: 6 });
  await page.mouse.up();
  await page.waitForTimeout(200);
  const orbited = await page.locator("#canvases").screenshot({ path: `${out}/orbited.png` });
  check(Buffer.compare(before, orbited) !== 0, "orbiting did not change the picture");
  // The click on the background missed the mesh here, so nothing went out.
  const sent = requests.slice(n0).filter((p) => p.startsWith("/api/"));
  check(sent.length === 0, `orbiting sent requests: ${sent.join(", ")}`);

  // A point on the table top: scan the middle column for a hit whose normal is up.
  const top = await page.evaluate(() => {
    for (let py = 100; py < 400; py += 2) {
      for (const px of [256, 236, 276]) {
        const h = window.studio.surfaceAt(px, py);
        if (h && h.normal[1] > 0.97) return { px, py: py + 6, hit: h };
      }
    }
    return null;
  });
  check(top, "no upward-facing point under the middle of the view");
  const [sx, sy] = toPage([top.px, top.py]);
  const state0 = await page.evaluate(() => window.studio.state);
  await page.mouse.move(sx, sy);
  await page.mouse.down();
  await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("source at"), null, { timeout: 20000 });
  // A live drag: a mouse move every 16 ms, the server streaming surfaces back; half
  // way, the mesh drawn is kept with its frame's θ (the Rust test remeshes it there).
  const versionAtPick = await page.evaluate(() => window.studio.mesh.version);
  const framesAtPick = await page.evaluate(() => window.studio.live.frames.length);
  const dragStart = await page.evaluate(() => performance.now());
  let sample = null;
  const moves = [];
  for (let i = 1; i <= 60; i++) {
    const m0 = Date.now();
    await page.mouse.move(sx, sy - i * 0.5);
    moves.push(Date.now() - m0);
    await page.waitForTimeout(16);
    if (i === 45) {
      sample = await page.evaluate(() => window.studio.snapshot());
      await page.locator("#canvases").screenshot({ path: `${out}/live.png` });
    }
  }
  await page.waitForFunction(() => window.studio.live.frames.length >= 3, null, { timeout: 30000 });
  const version0 = await page.evaluate(() => window.studio.mesh.version);
  const live = await page.evaluate(() => window.studio.live);
  const released = await page.evaluate(() => performance.now());
  check(version0 > versionAtPick, "no intermediate surface was drawn before the release");
  check(live.final === null, "the drag ended before the release");
  check(sample && sample.frame && sample.frame.theta, "no live frame was drawn half way");
  const obj = (positions) => {
    const lines = [];
    for (let k = 0; k < positions.length; k += 3) lines.push(`v ${positions[k]} ${positions[k + 1]} ${positions[k + 2]}`);
    for (let k = 0; k < sample.indices.length; k += 3) lines.push(`f ${sample.indices[k] + 1} ${sample.indices[k + 1] + 1} ${sample.indices[k + 2] + 1}`);
    return lines.join("\n") + "\n";
  };
  writeFileSync(`${out}/live-frame.obj`, obj(sample.positions));
  // The mesh frame the drawn one was carried from.
  check(sample.base && sample.base.length === sample.positions.length, "the drawn frame has no mesh frame it was carried from");
  writeFileSync(`${out}/live-base.obj`, obj(sample.base));
  writeFileSync(`${out}/live-frame.json`, JSON.stringify({ latent: sample.frame.theta }));
  const moving = (released - dragStart) / 1000;
  const drawn = live.frames.length - framesAtPick;
  await page.mouse.up();
  await page.waitForSelector("body[data-state=done], body[data-state=error]", { timeout: 120000 });
  const status = await page.locator("#status").textContent();
  check(await page.evaluate(() => document.body.dataset.state) === "done", `the edit did not finish: ${status}`);
  await page.waitForFunction((v) => window.studio.mesh.version > v, version0, { timeout: 30000 });
  const mesh1 = await page.evaluate(() => window.studio.mesh);
  const releaseToSurface = mesh1.at - released;
  const after = await page.evaluate(() => window.studio.state);
  const report = after.edit.report;
  check(JSON.stringify(report.theta) === JSON.stringify(after.theta), "the page's shape is not the report's");
  check(after.theta.some((v, i) => v !== state0.theta[i]), "the latent did not change");
  const drag = report.constraints[0];
  check(drag.kind === "drag" && drag.target[1] > drag.source[1] + 0.01, `the drag did not go up: ${JSON.stringify(drag)}`);
  const shot = await page.locator("#canvases").screenshot({ path: `${out}/after.png` });
  check(Buffer.compare(orbited, shot) !== 0, "the picture did not change after the edit");
  const reportText = await page.locator("#report").textContent();
  check(!reportText.includes("null"), `the report shows "null": ${reportText}`);
  await page.screenshot({ path: `${out}/page.png` });
  const edit = await page.evaluate(async () => (await fetch(document.getElementById("export-edit").href)).text());
  writeFileSync(`${out}/edit.json`, edit);

  // The baseline toggle runs the level-set-only drag and shows its mesh.
  const version1 = mesh1.version;
  await page.check("#baseline");
  await page.waitForFunction((v) => window.studio.state.edit.baseline !== null && document.body.dataset.state === "done" && window.studio.mesh.version > v + 0, version1, { timeout: 120000 });
  await page.waitForFunction((v) => window.studio.mesh.version >= v + 1, version1, { timeout: 30000 });
  const baseShot = await page.locator("#canvases").screenshot({ path: `${out}/baseline.png` });
  check(Buffer.compare(baseShot, shot) !== 0, "the baseline's mesh looks like ours");
  check(errors.length === 0, `page errors: ${errors.join("; ")}`);
  console.log(JSON.stringify({
    latent: after.theta, source: drag.source, target: drag.target,
    mesh: mesh1, release_to_surface_ms: releaseToSurface, edit_seconds: report.seconds, status,
    intermediate_surfaces: drawn, surfaces_per_second: drawn / moving,
    live_kinds: live.frames.map((f) => f.kind), live_faces: live.frames.map((f) => f.faces),
    sampled_frame: { kind: sample.frame.kind, faces: sample.frame.faces, error: sample.frame.error },
    median_move_ms: median(moves),
    median_decode_ms: median(live.frames.map((f) => f.decode_ms)), median_upload_ms: median(live.frames.map((f) => f.upload_ms)),
    median_draw_ms: median(live.frames.map((f) => f.draw_ms)),
  }));
} finally {
  await browser.close();
}
