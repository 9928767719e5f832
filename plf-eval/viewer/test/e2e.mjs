// End-to-end test of `plf-eval view` in headless Chromium: the page draws the object, a probe
// point's colour on screen equals the library's reconstruction for that eye (within one 8-bit
// step), the highlight moves between two eyes, the mean toggle is view-independent, two fields
// show side by side, and malformed requests get 4xx while the server keeps serving.
//
//   node plf-eval/viewer/test/e2e.mjs [--screenshot docs/images/viewer.png]
//
// Needs plf-eval built (PLF_EVAL, else target/release/plf-eval) with the viewer's three.js
// (npm ci --prefix plf-eval/viewer), and Chromium (CHROMIUM, else /usr/bin/chromium). Without a
// browser it says so loudly and exits 0: CI installs one, so there it always runs.

import assert from 'node:assert/strict';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { analyse, launchBrowser, libraryColours, openViewer, plfEval, startViewer, CHROMIUM } from './harness.mjs';

const screenshotArg = process.argv.indexOf('--screenshot');
const screenshotPath = screenshotArg > 0 ? process.argv[screenshotArg + 1] : null;

const tmp = mkdtempSync(join(tmpdir(), 'plf-view-'));
const sh = join(tmp, 'sphere_sh4.plf');
const svd = join(tmp, 'sphere_svd.plf');
plfEval('encode', 'scenes/sphere.toml', '--backend', 'sh:4:2560', '-o', sh, '--quiet');
plfEval('encode', 'scenes/sphere.toml', '--backend', 'svd:30x30:20%', '-o', svd, '--quiet');

const browser = await launchBrowser();
if (!browser) {
  console.log('\n!!!!!!!! SKIPPED: the viewer end-to-end test needs Chromium at ' + CHROMIUM + ' (apt-get install chromium) !!!!!!!!\n');
  process.exit(0);
}

let passed = 0;
async function check(name, f) {
  await f();
  passed += 1;
  console.log(`ok - ${name}`);
}

const eyes = [[3.0, -1.2, 1.1], [-1.5, 2.9, 1.2]];
const one = await startViewer(sh);
try {
  const page = await openViewer(browser, one.url);
  const shots = [];
  for (const eye of eyes) {
    await page.evaluate((e) => window.plf.setEye(...e), eye);
    const p = await page.evaluate(() => window.plf.nearestPoint(0));
    const probe = await page.evaluate((p) => window.plf.probe(0, p), p);
    const shownEye = await page.evaluate(() => window.plf.stats().eye);
    const png = await page.screenshot();
    shots.push({ eye, p, probe, shownEye, png, a: await analyse(page, png, { at: [probe.pixel] }) });
  }

  await check('the page drew the object (non-background pixels where it projects)', () => {
    for (const s of shots) {
      // The unit sphere at 3.4 units with a 40 degree field of view covers about 9 % of 800x600.
      assert.ok(s.a.drawn[0] > 0.04 * s.a.width * s.a.height, `only ${s.a.drawn[0]} pixels drawn`);
      // The probe (the point nearest the eye) projects near the centre of the view.
      assert.ok(Math.abs(s.probe.pixel[0] - 400) < 60 && Math.abs(s.probe.pixel[1] - 300) < 60, `probe at ${s.probe.pixel}`);
    }
  });

  await check("a probe point's colour, held and on screen, equals the library's within one 8-bit step", () => {
    for (const s of shots) {
      const lib = libraryColours(sh, s.shownEye, tmp)[s.p];
      for (let k = 0; k < 3; k++) {
        assert.ok(Math.abs(s.probe.rgb[k] - lib[k]) <= 1, `held ${s.probe.rgb} vs library ${lib} at eye ${s.shownEye}`);
        assert.ok(Math.abs(s.a.pixels[0][k] - lib[k]) <= 1, `screen ${s.a.pixels[0]} vs library ${lib} at eye ${s.shownEye}`);
      }
    }
  });

  await check('the highlight moved between the two eyes', () => {
    const [a, b] = shots.map((s) => s.a);
    const moved = Math.hypot(a.centroid[0] - b.centroid[0], a.centroid[1] - b.centroid[1]);
    assert.ok(moved > 15, `brightest pixels at ${a.centroid} and ${b.centroid}`);
    assert.ok(a.brightest > 150 && b.brightest > 150, `no highlight: ${a.brightest}, ${b.brightest}`);
    assert.ok(!shots[0].png.equals(shots[1].png));
  });

  await check('the mean colour does not depend on the eye, and differs from the view-dependent colour', async () => {
    const p = shots[1].p;
    const viewDependent = (await page.evaluate((p) => window.plf.probe(0, p), p)).rgb;
    await page.evaluate(() => window.plf.setMean(true));
    const m1 = (await page.evaluate((p) => window.plf.probe(0, p), p)).rgb;
    await page.evaluate((e) => window.plf.setEye(...e), eyes[0]);
    const m2 = (await page.evaluate((p) => window.plf.probe(0, p), p)).rgb;
    assert.deepEqual(m1, m2);
    await page.evaluate(() => window.plf.setMean(false));
    const all = await page.evaluate(() => window.plf.stats());
    assert.ok(all.frames > 3);
    assert.notDeepEqual(m1, viewDependent);
  });

  await check('malformed requests get 4xx and the server keeps serving', async () => {
    const statuses = await page.evaluate(async () => {
      const s = async (url, init) => (await fetch(url, init)).status;
      return [
        await s('/api/field/0/colours?eye=1,NaN,2&seq=1'),
        await s('/api/field/0/colours?eye=1,2&seq=1'),
        await s('/api/field/0/colours?seq=1'),
        await s('/api/field/7/colours?eye=1,2,3'),
        await s('/api/field/0/colours?eye=1,2,3&bogus=1'),
        await s('/%2e%2e/%2e%2e/etc/passwd'),
        await s('/three/..%2F..%2FCargo.toml'),
        await s('/api/fields', { method: 'POST', body: new Uint8Array(10 * 1024 * 1024) }),
        await s('/api/field/0/colours?eye=1,2,3&seq=99'),
      ];
    });
    assert.deepEqual(statuses.slice(0, 8).map((s) => Math.floor(s / 100)), [4, 4, 4, 4, 4, 4, 4, 4], String(statuses));
    assert.equal(statuses[8], 200);
    // The page's own errors (the refused requests above log their statuses, which is expected).
    assert.deepEqual(page.errors.filter((e) => !e.startsWith('Failed to load resource')), []);
  });
  await page.close();
} finally {
  one.stop();
}

const two = await startViewer(sh, svd);
try {
  const page = await openViewer(browser, two.url, { width: 1200, height: 600 });
  await page.evaluate((e) => window.plf.setEye(...e), eyes[0]);
  const eye = await page.evaluate(() => window.plf.stats().eye);
  const p = await page.evaluate(() => window.plf.nearestPoint(1));
  const probe = await page.evaluate((p) => window.plf.probe(1, p), p);
  const png = await page.screenshot();
  const a = await analyse(page, png, { parts: 2, at: [probe.pixel] });
  await check('two fields side by side at the same eye, each drawn, each with its own colours', () => {
    assert.ok(a.drawn[0] > 10000 && a.drawn[1] > 10000, `drawn ${a.drawn}`);
    assert.ok(probe.pixel[0] > 600);
    const lib = libraryColours(svd, eye, tmp)[p];
    for (let k = 0; k < 3; k++) assert.ok(Math.abs(a.pixels[0][k] - lib[k]) <= 1, `screen ${a.pixels[0]} vs library ${lib}`);
  });
  if (screenshotPath) {
    await page.screenshot({ path: screenshotPath });
    console.log(`wrote ${screenshotPath}`);
  }
  await page.close();
} finally {
  two.stop();
}

await browser.close();
rmSync(tmp, { recursive: true, force: true });
console.log(`viewer e2e: ${passed} checks passed`);
