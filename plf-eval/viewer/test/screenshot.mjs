// A screenshot of `plf-eval view` for the documentation:
//
//   node plf-eval/viewer/test/screenshot.mjs A.plf [B.plf] -o docs/images/viewer.png [--eye X,Y,Z] [--up AXIS]
//
// The fields side by side at one eye (default: the page's first eye), 1200x600, headless Chromium.

import { launchBrowser, openViewer, startViewer } from './harness.mjs';

const args = process.argv.slice(2);
const fields = args.filter((a) => a.endsWith('.plf'));
const outAt = args.indexOf('-o');
const eyeAt = args.indexOf('--eye');
const upAt = args.indexOf('--up');
if (!fields.length || outAt < 0) {
  console.error('usage: screenshot.mjs A.plf [B.plf] -o OUT.png [--eye X,Y,Z]');
  process.exit(2);
}
const browser = await launchBrowser();
if (!browser) {
  console.error('screenshot.mjs needs Chromium (apt-get install chromium)');
  process.exit(1);
}
const server = await startViewer(...fields, ...(upAt >= 0 ? [`--up=${args[upAt + 1]}`] : []));
try {
  const page = await openViewer(browser, server.url, { width: 1200, height: 600 });
  if (eyeAt >= 0) {
    const eye = args[eyeAt + 1].split(',').map(Number);
    await page.evaluate((e) => window.plf.setEye(...e), eye);
  }
  await page.screenshot({ path: args[outAt + 1] });
  console.log(`wrote ${args[outAt + 1]} at eye ${(await page.evaluate(() => window.plf.stats().eye)).map((v) => v.toFixed(3))}`);
} finally {
  server.stop();
  await browser.close();
}
