// Opens balance's embedded Rerun web viewer in headless Chromium and checks that it shows
// the run: the viewer starts, follows our recording (its id is the graph's domain), the
// dashboard's blueprint is active (it selects the `sim_time` timeline), data arrives, and
// the dashboard's views are drawn (each controller's colour is on screen, and the 3D view's
// robot: the colour of its track). Saves a screenshot either way. Called by
// tests/e2e/browser.rs; prints one JSON line.
//
// usage: node viewer.mjs URL SCREENSHOT.png RECORDING_ID "r,g,b;r,g,b;..." "r,g,b" [TIMEOUT_S]

import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, screenshot, recordingId, colorList, robotColor, timeoutArg] = process.argv.slice(2);
if (!url || !screenshot || !recordingId || !colorList || !robotColor) {
  console.error("usage: node viewer.mjs URL SCREENSHOT.png RECORDING_ID 'r,g,b;...' 'r,g,b' [TIMEOUT_S]");
  process.exit(2);
}
const timeoutMs = 1000 * Number(timeoutArg ?? 120);
const parse = (c) => c.split(",").map(Number);
// The controllers' colours, then the robot's track (the last one).
const colors = [...colorList.split(";").map(parse), parse(robotColor)];
// Pixels of a colour that count as "drawn": a legend marker alone has more than 20; the
// track is a line about a metre long, hundreds of pixels even in a small 3D view.
const minPixels = colors.map((_, k) => (k === colors.length - 1 ? 100 : 20));
const drawn = (counts) => counts.every((n, k) => n >= minPixels[k]);
const executablePath = process.env.BALANCE_CHROMIUM ?? "/usr/bin/chromium";

const profile = mkdtempSync(join(tmpdir(), "balance-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath,
  headless: true,
  viewport: { width: 1600, height: 1000 },
  args: [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
});

// The page keeps its viewer handle in a local variable (its `window._handle` is set from a
// promise that resolves to nothing), so catch it as it starts: re_viewer.js defines the
// global `wasm_bindgen` long before the Wasm module has loaded and the app is started.
await context.addInitScript(() => {
  const timer = setInterval(() => {
    if (typeof wasm_bindgen === "undefined" || !wasm_bindgen.WebHandle) return;
    clearInterval(timer);
    const start = wasm_bindgen.WebHandle.prototype.start;
    wasm_bindgen.WebHandle.prototype.start = function (...args) {
      window.__balanceHandle = this;
      const started = start.apply(this, args);
      started.then(() => (window.__balanceStarted = true));
      return started;
    };
  }, 5);
});

const consoleErrors = [];
let result = { ok: false };
try {
  const page = context.pages()[0] ?? (await context.newPage());
  page.on("console", (m) => {
    if (m.type() === "error") consoleErrors.push(m.text());
  });
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
  await page.goto(url, { waitUntil: "load", timeout: timeoutMs });
  const deadline = Date.now() + timeoutMs;

  await page.waitForFunction(() => window.__balanceStarted === true, null, {
    timeout: timeoutMs,
    polling: 250,
  });

  // Poll the viewer's own API until our recording is shown on our timeline with data.
  let state;
  for (;;) {
    state = await page.evaluate(() => {
      const h = window.__balanceHandle;
      if (h.has_panicked()) return { panicked: h.panic_message() };
      const rid = h.get_active_recording_id();
      if (!rid) return { rid };
      const timeline = h.get_active_timeline(rid);
      const range = timeline ? h.get_timeline_time_range(rid, timeline) : null;
      return { rid, timeline, range: range ? { min: Number(range.min), max: Number(range.max) } : null };
    });
    if (state.panicked) throw new Error(`the viewer panicked: ${state.panicked}`);
    if (state.rid === recordingId && state.timeline === "sim_time" && state.range && state.range.max > state.range.min) break;
    if (Date.now() > deadline) throw new Error(`the viewer never showed our data: ${JSON.stringify(state)}`);
    await page.waitForTimeout(500);
  }

  // The canvas is WebGL: read pixels from a screenshot, decoded by the browser itself.
  const countColors = async () => {
    const png = (await page.screenshot()).toString("base64");
    return page.evaluate(
      async ({ png, colors }) => {
        const img = new Image();
        img.src = `data:image/png;base64,${png}`;
        await img.decode();
        const c = document.createElement("canvas");
        c.width = img.width;
        c.height = img.height;
        const ctx = c.getContext("2d");
        ctx.drawImage(img, 0, 0);
        const d = ctx.getImageData(0, 0, c.width, c.height).data;
        const counts = colors.map(() => 0);
        for (let i = 0; i < d.length; i += 4) {
          colors.forEach(([r, g, b], k) => {
            if (Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) <= 36) counts[k]++;
          });
        }
        return counts;
      },
      { png, colors },
    );
  };
  // Let the viewer draw what it has received before looking (a software rasterizer is slow).
  await page.waitForTimeout(5000);
  let counts;
  for (;;) {
    counts = await countColors();
    if (drawn(counts)) break;
    if (Date.now() > deadline) break;
    await page.waitForTimeout(1000);
  }
  await page.screenshot({ path: screenshot });
  result = {
    ok: drawn(counts),
    ...state,
    color_pixels: counts.slice(0, -1),
    robot_pixels: counts[counts.length - 1],
    screenshot,
  };
  if (!result.ok) result.error = "not every controller's colour, or not the robot, is on screen";
} catch (e) {
  result = { ok: false, error: String(e), console_errors: consoleErrors.slice(0, 20) };
  try {
    await context.pages()[0]?.screenshot({ path: screenshot });
  } catch {}
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
process.exit(result.ok ? 0 : 1);
