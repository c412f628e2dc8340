// `idrag examples --run DIR`'s DIR/index.html in headless Chromium: every figure's
// picture loads, and its caption, solver and iterations are on the page. Run by
// tests/pipeline.rs:
//
//   node tests/e2e/index.mjs file:///DIR/index.html OUTDIR

import { args, check, launch } from "./browser.mjs";

const [url, out] = args("index.mjs");
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1300, height: 900 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("requestfailed", (r) => errors.push(`${r.url()}: ${r.failure()?.errorText}`));
  await page.goto(url);
  await page.waitForLoadState("load");
  const figures = await page.evaluate(() => [...document.querySelectorAll("figure")].map((f) => {
    const img = f.querySelector("img");
    return {
      id: f.id,
      loaded: img.complete && img.naturalWidth > 0,
      width: img.naturalWidth,
      title: f.querySelector("h2")?.textContent || "",
      solve: f.querySelector(".solve")?.textContent || "",
      adam: f.querySelector(".adam")?.textContent || "",
    };
  }));
  check(figures.length > 0, "no figure on the page");
  for (const f of figures) {
    check(f.loaded, `${f.id}: its compare.png did not load`);
    check(f.title.includes(f.id), `${f.id}: caption "${f.title}"`);
    // An example that runs Adam says why, beside its picture.
    check(/ours: adam/.test(f.solve) === /Levenberg–Marquardt/.test(f.adam), `${f.id}: solver "${f.solve}", why "${f.adam}"`);
    check(/ours: \w+, \d+ iterations/.test(f.solve) && /baseline: \w+, \d+ iterations/.test(f.solve), `${f.id}: solves "${f.solve}"`);
  }
  check(errors.length === 0, `errors: ${errors.join("; ")}`);
  await page.screenshot({ path: `${out}/index.png`, fullPage: true });
  console.log(JSON.stringify({ figures }));
} finally {
  await browser.close();
}
