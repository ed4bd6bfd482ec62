// Drives Debian's chromium headless over a served viewer site and checks what a user would see.
//   node web/tools/browser_check.mjs URL SCREENSHOT.png
// Prints one JSON line: console errors, whether the body is drawn, whether the pose changes between
// two times, whether the panels share the camera, the height of the drawn bodies (the rows of
// pixels that differ from the background with the grid hidden) as a share of the canvas height,
// and where the panel labels sit against them; exits 1 when a check fails.
import puppeteer from "puppeteer-core";

const [url, screenshot] = process.argv.slice(2);
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--window-size=1280,720"],
});
const errors = [];
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 720 });
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("requestfailed", (r) => errors.push(`request failed: ${r.url()}`));
  await page.goto(`${url}?t=0.2&paused=1&k=${process.env.K || 0}`, { waitUntil: "networkidle0" });
  await page.waitForFunction("window.motionspaceViewer !== undefined");
  await page.evaluate("window.motionspaceViewer.ready");
  const frame = async (t) => {
    await page.evaluate((t) => window.motionspaceViewer.setTime(t), t);
    await page.waitForFunction((n) => window.motionspaceViewer.frames() > n, {}, await page.evaluate("window.motionspaceViewer.frames()") + 2);
    // Pixels of the canvas: [width, height, RGBA…] (preserveDrawingBuffer keeps the last frame).
    return page.evaluate(() => {
      const c = document.querySelector("canvas");
      const g = document.createElement("canvas");
      g.width = c.width; g.height = c.height;
      const ctx = g.getContext("2d");
      ctx.drawImage(c, 0, 0);
      return { w: c.width, h: c.height, data: Array.from(ctx.getImageData(0, 0, c.width, c.height).data) };
    });
  };
  const a = await frame(0.05);
  const b = await frame(0.45);
  const background = [0xf4, 0xf4, 0xf2];
  let drawn = 0, changed = 0;
  const { w, h } = a;
  // The central region (the panels stand in the middle of the view).
  for (let y = Math.floor(h * 0.15); y < h * 0.85; y += 2)
    for (let x = Math.floor(w * 0.1); x < w * 0.9; x += 2) {
      const i = 4 * (y * w + x);
      const ra = a.data.slice(i, i + 3), rb = b.data.slice(i, i + 3);
      if (Math.max(...ra.map((v, j) => Math.abs(v - background[j]))) > 40) ++drawn;
      if (Math.max(...ra.map((v, j) => Math.abs(v - rb[j]))) > 40) ++changed;
    }
  // The bodies alone: the rows and columns the canvas draws on with the grid hidden.
  await page.evaluate(() => window.motionspaceViewer.showGrid(false));
  const bare = await frame(0.45);
  await page.evaluate(() => window.motionspaceViewer.showGrid(true));
  let top = bare.h, bottom = -1;
  for (let y = 0; y < bare.h; ++y)
    for (let x = 0; x < bare.w; x += 2) {
      const i = 4 * (y * bare.w + x);
      if (Math.max(...[0, 1, 2].map((j) => Math.abs(bare.data[i + j] - background[j]))) > 24) { top = Math.min(top, y); bottom = Math.max(bottom, y); break; }
    }
  const canvasTop = await page.evaluate(() => document.querySelector("canvas").getBoundingClientRect().top);
  const scale = bare.h / (await page.evaluate(() => document.querySelector("canvas").getBoundingClientRect().height));
  // Each label against the body above it: the lowest drawn row within 60 px of the label's centre (legs apart included).
  const labels = await page.evaluate(() => Array.from(document.querySelectorAll("#labels span"), (s) => {
    const r = s.getBoundingClientRect();
    return { text: s.textContent, top: r.top, x: (r.left + r.right) / 2 };
  }));
  const canvasLeft = await page.evaluate(() => document.querySelector("canvas").getBoundingClientRect().left);
  for (const label of labels) {
    const cx = Math.round((label.x - canvasLeft) * scale);
    let lowest = -1;
    for (let y = bare.h - 1; y >= 0 && lowest < 0; --y)
      for (let x = Math.max(0, cx - 60); x < Math.min(bare.w, cx + 60); ++x) {
        const i = 4 * (y * bare.w + x);
        if (Math.max(...[0, 1, 2].map((j) => Math.abs(bare.data[i + j] - background[j]))) > 24) { lowest = y; break; }
      }
    label.body_bottom = lowest >= 0 ? lowest / scale + canvasTop : null;
  }
  const bodies = { height_fraction: bottom >= top ? (bottom - top + 1) / bare.h : 0, top_px: top / scale + canvasTop, bottom_px: bottom / scale + canvasTop };
  const cameras = await page.evaluate(() => {
    const v = window.motionspaceViewer;
    return { panels: v.panelNames(), cameras: document.querySelectorAll("canvas").length };
  });
  if (screenshot) await page.screenshot({ path: screenshot });
  // The ghost is off by default and stays as the user set it when playback starts and stops.
  const ghosts = { initial: await page.evaluate(() => window.motionspaceViewer.ghostsShown()) };
  await page.click("#play");
  await page.click("#play");
  ghosts.after_play = await page.evaluate(() => window.motionspaceViewer.ghostsShown());
  await page.click("#ghost");
  await page.click("#play");
  ghosts.toggled_then_play = await page.evaluate(() => window.motionspaceViewer.ghostsShown());
  ghosts.checkbox_after_play = await page.evaluate(() => document.getElementById("ghost").checked);
  const result = { errors, drawn_pixels: drawn, changed_pixels: changed, panels: cameras.panels, canvases: cameras.cameras, bodies, labels, ghosts };
  console.log(JSON.stringify(result));
  const ok = errors.length === 0 && drawn > 500 && changed > 100 && cameras.cameras === 1 && cameras.panels.length >= 1;
  await browser.close();
  process.exit(ok ? 0 : 1);
} catch (e) {
  console.log(JSON.stringify({ errors: [...errors, String(e)] }));
  await browser.close();
  process.exit(1);
}
