// Latency of `plf-eval view`: from an eye change in the page to the new colours on screen
// (the frame drawn after they arrived), and the kernel's part of it, over an orbit of eye
// changes, in headless Chromium with software WebGL (SwiftShader: the drawing runs on the CPU).
//
//   node plf-eval/viewer/test/latency.mjs FIELD.plf [--points 1000000] [--eyes 30]
//
// Prints a Markdown row per point count: the field as is, and tiled to --points (plf-eval view
// --tile, as `plf-eval bench` tiles).

import { launchBrowser, openViewer, startViewer } from './harness.mjs';

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? Number(args[i + 1]) : dflt;
};
const field = args.find((a) => a.endsWith('.plf'));
if (!field) {
  console.error('usage: latency.mjs FIELD.plf [--points N] [--eyes K]');
  process.exit(2);
}
const eyes = opt('--eyes', 30), big = opt('--points', 1_000_000);

const browser = await launchBrowser();
if (!browser) {
  console.error('latency.mjs needs Chromium (apt-get install chromium)');
  process.exit(1);
}
const median = (v) => [...v].sort((a, b) => a - b)[Math.floor(v.length / 2)];
console.log('| points | eye to screen, median ms (min to max) | eye to colours received, median ms | kernel, median ms | frames |');
console.log('|---:|---:|---:|---:|---:|');
for (const tile of [null, big]) {
  const server = await startViewer(field, ...(tile ? ['--tile', tile] : []));
  try {
    const page = await openViewer(browser, server.url);
    const info = await page.evaluate(async () => (await (await fetch('/api/fields')).json()).fields[0]);
    const r = info.radius * 3.2;
    const lat = [], ker = [], arr = [];
    for (let k = 0; k < eyes; k++) {
      const a = (2 * Math.PI * k) / eyes;
      const e = [info.centre[0] + r * Math.cos(a), info.centre[1] + r * Math.sin(a), info.centre[2] + 0.4 * r];
      await page.evaluate((e) => window.plf.setEye(...e), e);
      const s = await page.evaluate(() => window.plf.stats().fields[0]);
      lat.push(s.latencyMs);
      ker.push(s.reconstructMs);
      arr.push(s.arrivedMs);
    }
    const frames = await page.evaluate(() => window.plf.stats().frames);
    console.log(`| ${info.points.toLocaleString('en')} | ${median(lat).toFixed(1)} (${Math.min(...lat).toFixed(1)} to ${Math.max(...lat).toFixed(1)}) | ${median(arr).toFixed(1)} | ${median(ker).toFixed(2)} | ${frames} |`);
    await page.close();
  } finally {
    server.stop();
  }
}
await browser.close();
