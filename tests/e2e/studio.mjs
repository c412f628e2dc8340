// End-to-end test of `idrag studio` in a real headless Chromium (Debian's
// package), driven by playwright-core. Run by tests/pipeline.rs:
//
//   node tests/e2e/studio.mjs URL OUTDIR
//
// The server must have a circle open (`idrag studio --model circle ...`). The
// script clicks the circle's rightmost point, drags it inward, waits for the edit,
// checks that the page shows the shape the report describes, downloads the edit
// file, saves screenshots, and prints a JSON summary for the Rust test.

import { args, check, launch } from "./browser.mjs";
import { writeFileSync } from "node:fs";

const [url, out] = args("studio.mjs");

const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 900 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  await page.goto(url);
  await page.waitForSelector("body[data-state=idle]", { timeout: 30000 });
  const { model, state } = await page.evaluate(() => ({ model: window.studio.model, state: window.studio.state }));
  check(model.dim === 2 && model.parameter_names[0] === "radius", `expected the circle, got ${JSON.stringify(model)}`);
  const [r, cx, cy] = state.theta;

  // The circle's rightmost point, in page pixels.
  const box = await page.locator("#view").boundingBox();
  const s = 512 / (2 * model.extent);
  const toPage = (x, y) => [box.x + ((x * s + 256) * box.width) / 512, box.y + ((256 - y * s) * box.height) / 512];
  const [sx, sy] = toPage(cx + r, cy);
  const before = await page.locator("#view").screenshot({ path: `${out}/before.png` });

  await page.mouse.move(sx, sy);
  await page.mouse.down();
  await page.mouse.move(sx - 20, sy + 5, { steps: 5 });
  await page.mouse.move(sx - 40, sy + 10, { steps: 5 });
  await page.mouse.up();
  await page.waitForSelector("body[data-state=done], body[data-state=error]", { timeout: 60000 });
  const status = await page.locator("#status").textContent();
  check(await page.evaluate(() => document.body.dataset.state) === "done", `the edit did not finish: ${status}`);

  const after = await page.evaluate(() => window.studio.state);
  const report = after.edit.report;
  check(JSON.stringify(report.theta) === JSON.stringify(after.theta), "the page's shape is not the report's");
  check(after.theta.some((v, i) => v !== state.theta[i]), "the shape did not change");
  const drag = report.constraints[0];
  check(drag.kind === "drag", `first constraint ${drag.kind}`);
  // The dragged point went inward by 40 px = 40 / s in x and 10 px down.
  const want = [cx + r - 40 / s, cy - 10 / s];
  check(Math.hypot(drag.target[0] - want[0], drag.target[1] - want[1]) < 0.02, `target ${drag.target} vs ${want}`);
  // The target is on the edited circle: | |q − c| − r | small.
  const [r1, cx1, cy1] = after.theta;
  const off = Math.abs(Math.hypot(drag.target[0] - cx1, drag.target[1] - cy1) - r1);
  check(off < 3e-3, `the target is ${off} off the edited circle`);
  const energies = await page.locator("#energies").textContent();
  check(energies.includes(report.energy_after.toExponential(3)), `page shows "${energies}"`);
  const rows = await page.locator("#parameters tr.changed").count();
  check(rows > 0, "no parameter row is marked as changed");

  const shot = await page.locator("#view").screenshot({ path: `${out}/after.png` });
  check(Buffer.compare(before, shot) !== 0, "the picture did not change");
  await page.screenshot({ path: `${out}/page.png` });

  const edit = await page.evaluate(async () => (await fetch(document.getElementById("export-edit").href)).text());
  writeFileSync(`${out}/edit.json`, edit);

  // The baseline toggle runs the level-set-only solve of the same drag and shows it.
  await page.check("#baseline");
  await page.waitForFunction(() => window.studio.state.edit.baseline !== null && document.body.dataset.state === "done", null, { timeout: 60000 });
  const base = await page.evaluate(() => window.studio.state.edit.baseline);
  check(base.baseline === true && JSON.stringify(base.theta0) === JSON.stringify(report.theta0), "baseline of another drag");
  check(JSON.stringify(base.theta) !== JSON.stringify(report.theta), "the baseline equals ours");
  check((await page.locator("#report h2").textContent()).startsWith("Baseline"), "the report shown is not the baseline's");
  await page.waitForTimeout(300); // the view is fetched after the state
  const baseShot = await page.locator("#view").screenshot({ path: `${out}/baseline.png` });
  check(Buffer.compare(baseShot, shot) !== 0, "the baseline view looks like ours");

  // Undo goes back to the circle as opened; redo returns to the edit.
  await page.uncheck("#baseline");
  await page.click("#undo");
  await page.waitForFunction(() => window.studio.state.position === 0);
  check(JSON.stringify(await page.evaluate(() => window.studio.state.theta)) === JSON.stringify(state.theta), "undo did not restore the circle");
  await page.click("#redo");
  await page.waitForFunction(() => window.studio.state.position === 1);
  check(JSON.stringify(await page.evaluate(() => window.studio.state.theta)) === JSON.stringify(after.theta), "redo did not restore the edit");
  check(errors.length === 0, `page errors: ${errors.join("; ")}`);
  console.log(JSON.stringify({ before: state.theta, after: after.theta, target: drag.target, status }));
} finally {
  await browser.close();
}
