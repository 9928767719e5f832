// What the viewer's browser tests share: the plf-eval binary, a server started on a free port,
// Chromium (Debian's, headless, no network), and pixel analysis done in the page itself.

import { spawn, execFileSync } from 'node:child_process';
import { existsSync } from 'node:fs';
import { dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

export const REPO = resolve(dirname(fileURLToPath(import.meta.url)), '../../..');
export const PLF_EVAL = process.env.PLF_EVAL || resolve(REPO, 'target/release/plf-eval');
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';

/** Run plf-eval to completion; a failure throws with its stderr. */
export function plfEval(...args) {
  return execFileSync(PLF_EVAL, args.map(String), { cwd: REPO, encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
}

/** Start `plf-eval view ARGS --port 0`; resolves to { url, stop } once it listens. */
export function startViewer(...args) {
  return new Promise((ok, fail) => {
    const child = spawn(PLF_EVAL, ['view', ...args.map(String), '--port', '0'], { cwd: REPO, stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '', err = '';
    child.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/listening on (http:\/\/\S+)/);
      if (m) ok({ url: m[1], stop: () => child.kill('SIGTERM'), child });
    });
    child.stderr.on('data', (d) => { err += d; });
    child.on('exit', (code) => fail(new Error(`plf-eval view exited ${code}: ${err}`)));
  });
}

/**
 * Debian's Chromium, headless, with software WebGL and no background network. The launch is
 * tried up to three times: a browser that dies while starting (seen once here, a SIGSEGV before
 * any page) is the machine's, not the viewer's; what the tests check starts after it.
 */
export async function launchBrowser() {
  if (!existsSync(CHROMIUM)) return null;
  const options = {
    executablePath: CHROMIUM,
    headless: true,
    args: [
      '--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--no-first-run', '--disable-quic', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    ],
  };
  for (let attempt = 1; ; attempt++) {
    try {
      return await chromium.launch(options);
    } catch (err) {
      if (attempt === 3) throw err;
      console.error(`Chromium did not start (attempt ${attempt} of 3): ${String(err).split('\n')[0]}`);
    }
  }
}

/** A page of the viewer at `url`, loaded and showing its first eye. */
export async function openViewer(browser, url, { width = 800, height = 600 } = {}) {
  const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  await page.goto(url);
  await page.evaluate(() => window.plf.ready);
  // Let a first frame draw, so that a shader that failed to compile has said so.
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const own = errors.filter((e) => !e.startsWith('Failed to load resource'));
  if (own.length) throw new Error(`the page reported errors: ${own.join(' | ')}`);
  page.errors = errors;
  return page;
}

/**
 * Decode a PNG screenshot in the page and summarise it: the count of non-background pixels in
 * each of `parts` vertical strips, the centroid of the brightest 0.5 % of the object's pixels,
 * and the RGB at the given pixels.
 */
export async function analyse(page, png, { parts = 1, at = [] } = {}) {
  return page.evaluate(async ({ b64, parts, at }) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width; c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const bg = [0x20, 0x20, 0x20];
    const drawn = new Array(parts).fill(0);
    const lum = [];
    for (let y = 0; y < c.height; y++) {
      for (let x = 0; x < c.width; x++) {
        const k = 4 * (y * c.width + x);
        if (Math.abs(d[k] - bg[0]) + Math.abs(d[k + 1] - bg[1]) + Math.abs(d[k + 2] - bg[2]) > 6) {
          drawn[Math.min(parts - 1, Math.floor((x * parts) / c.width))] += 1;
          if (x < c.width / parts) lum.push([0.299 * d[k] + 0.587 * d[k + 1] + 0.114 * d[k + 2], x, y]);
        }
      }
    }
    lum.sort((a, b) => b[0] - a[0]);
    const top = lum.slice(0, Math.max(1, Math.floor(lum.length * 0.005)));
    const centroid = [top.reduce((s, v) => s + v[1], 0) / top.length, top.reduce((s, v) => s + v[2], 0) / top.length];
    const pixels = at.map(([x, y]) => {
      const k = 4 * (Math.floor(y) * c.width + Math.floor(x));
      return [d[k], d[k + 1], d[k + 2]];
    });
    return { width: c.width, height: c.height, drawn, centroid, brightest: top[0] ? top[0][0] : 0, pixels };
  }, { b64: png.toString('base64'), parts, at });
}

/** The library's colours for `eye` (plf-eval reconstruct, CSV), as 8-bit display values. */
export function libraryColours(field, eye, tmp) {
  const out = resolve(tmp, `lib_${Math.random().toString(36).slice(2)}.csv`);
  plfEval('reconstruct', field, '--eye', eye.join(','), '-o', out);
  return execFileSync('cat', [out], { encoding: 'utf8' })
    .trim().split('\n').slice(1)
    .map((line) => line.split(',').map((v) => Math.round(Math.min(1, Math.max(0, Number(v))) * 255)));
}
