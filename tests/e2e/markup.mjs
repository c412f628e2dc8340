// The studio page with a model file whose every shown string carries markup (its
// name, description, parameter names and meanings, its file and folder names, and
// so the notes and the replay line that name them): each must appear as text, and
// no handler may run. Run by tests/pipeline.rs:
//
//   node tests/e2e/markup.mjs URL OUTDIR
//
// The server must have that model open: a circle of parameter `r` in [0.1, 0.8]
// at 0.4 and an unused parameter at its lower bound, both names in `window.markup`
// (see the Rust test). The script drags the circle past `r`'s range, so the report
// notes both parameters on their bounds; then it loads the page once more with its
// session request failing with markup in the error.

import { args, check, launch } from "./browser.mjs";

const [url, out] = args("markup.mjs");
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 900 } });
  const ran = [];
  const violations = [];
  page.on("dialog", async (d) => { ran.push(`dialog: ${d.message()}`); await d.dismiss(); });
  page.on("pageerror", (e) => ran.push(`page error: ${e}`));
  page.on("console", (m) => { if (/Content Security Policy|Refused to/.test(m.text())) violations.push(m.text()); });
  const response = await page.goto(url);
  const csp = response.headers()["content-security-policy"] || "";
  check(csp.includes("script-src 'self'") && !csp.includes("unsafe-inline"), `the page's policy: "${csp}"`);
  await page.waitForSelector("body[data-state=idle]", { timeout: 30000 });

  // No element came from a string: the page's own markup has no img and one script.
  const stray = () => page.evaluate(() => ({
    elements: document.querySelectorAll("img, svg, iframe, object, embed, b, i, u").length,
    scripts: document.querySelectorAll("script").length,
    ran: window.__ran ?? null,
  }));
  const text = (sel) => page.locator(sel).textContent();
  const model = await page.evaluate(() => window.studio.model);
  const title = await text("#model-name");
  check(title.includes("<img") && title.includes("onerror"), `title shown as "${title}"`);
  const kind = await text("#model-kind");
  check(kind.includes("<svg"), `model name shown as "${kind}"`);
  const about = await text("#model-about");
  check(about.includes("<img"), `model description shown as "${about}"`);
  const params = await text("#parameters");
  for (const name of model.parameter_names) check(params.includes(name), `parameter "${name}" not shown as text in "${params}"`);
  check(params.includes("<iframe"), `meaning not shown as text: "${params}"`);

  // Drag the rightmost point past r's upper bound 0.8.
  const box = await page.locator("#view").boundingBox();
  const s = 512 / (2 * model.extent);
  const toPage = (x, y) => [box.x + ((x * s + 256) * box.width) / 512, box.y + ((256 - y * s) * box.height) / 512];
  const [sx, sy] = toPage(0.4, 0);
  const [tx, ty] = toPage(0.95, 0);
  await page.mouse.move(sx, sy);
  await page.mouse.down();
  await page.mouse.move(tx, ty, { steps: 8 });
  await page.mouse.up();
  await page.waitForSelector("body[data-state=done], body[data-state=error]", { timeout: 60000 });
  check(await page.evaluate(() => document.body.dataset.state) === "done", `the edit did not finish: ${await text("#status")}`);
  const notes = await page.locator("#report .notes li").allTextContents();
  check(notes.length >= 2, `notes shown: ${JSON.stringify(notes)}`);
  check(notes.some((n) => n.includes(model.parameter_names[1])), `no note names "${model.parameter_names[1]}": ${JSON.stringify(notes)}`);
  const replay = await text("#replay");
  check(replay.includes("<img"), `replay line shown as "${replay}"`);
  await page.screenshot({ path: `${out}/markup.png` });
  const after = await stray();

  // An error with markup in its message, shown as text.
  const failing = await browser.newPage();
  failing.on("dialog", async (d) => { ran.push(`dialog: ${d.message()}`); await d.dismiss(); });
  failing.on("console", (m) => { if (/Content Security Policy|Refused to/.test(m.text())) violations.push(m.text()); });
  const error = "<img src=x onerror=\"window.__ran='error'\"> no session";
  await failing.route("**/api/sessions", (r) => r.fulfill({ status: 503, contentType: "application/json", body: JSON.stringify({ error }) }));
  await failing.goto(url);
  await failing.waitForSelector("body[data-state=error]", { timeout: 30000 });
  const shown = await failing.locator("#status").textContent();
  check(shown.includes(error), `error shown as "${shown}"`);
  const afterError = await failing.evaluate(() => ({
    elements: document.querySelectorAll("img").length,
    ran: window.__ran ?? null,
  }));

  check(after.elements === 0 && after.scripts === 1 && after.ran === null, `markup became elements: ${JSON.stringify(after)}`);
  check(afterError.elements === 0 && afterError.ran === null, `the error became elements: ${JSON.stringify(afterError)}`);
  check(ran.length === 0, `ran: ${ran.join("; ")}`);
  check(violations.length === 0, `policy violations (a string became markup, or the page broke its own policy): ${violations.join("; ")}`);
  console.log(JSON.stringify({ title, notes, replay, csp }));
} finally {
  await browser.close();
}
