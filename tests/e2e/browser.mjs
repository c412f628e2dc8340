// What the studio's browser tests share: Debian's Chromium, headless, with the
// flags this machine's closed network needs, and WebGL on SwiftShader.

import { chromium } from "playwright-core";
import { mkdirSync } from "node:fs";

export function check(ok, message) {
  if (!ok) throw new Error(message);
}

export function launch() {
  return chromium.launch({
    executablePath: process.env.IDRAG_CHROMIUM || "/usr/bin/chromium",
    args: [
      "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
      // WebGL without a GPU: ANGLE on SwiftShader.
      "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
    ],
  });
}

/// `node SCRIPT URL OUTDIR`: the studio's URL and the folder for screenshots (made).
export function args(script) {
  const [url, out] = process.argv.slice(2);
  if (!url || !out) {
    console.error(`usage: node ${script} URL OUTDIR`);
    process.exit(2);
  }
  mkdirSync(out, { recursive: true });
  return [url, out];
}
