// rcm serve's page in a real browser (issue 33): Debian's Chromium, headless,
// driven by playwright-core. Starts `rcm serve` on a free port, uploads
// graf1 and graf3 through the page's file inputs, matches with rcm and sift,
// waits for both pictures, and checks that the counts on the page equal what
// `rcm match` prints for the same pair and settings. Then a refused upload
// must show the server's message, and a cancelled run must say so. A
// screenshot goes to --out.
//
//   node serve_page_test.mjs --rcm build/tools/rcm --out DIR [--images DIR]
//
// Exit status 0: passed; 1: failed; 77: skipped (no Chromium, no images).
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import process from 'node:process';

const SKIP = 77;
const args = Object.fromEntries(
  process.argv.slice(2).reduce((pairs, a, i, all) => (a.startsWith('--') ? [...pairs, [a.slice(2), all[i + 1]]] : pairs), []));
const rcm = args.rcm;
const out = args.out || 'serve_browser_test';
const images = args.images || '/usr/share/doc/opencv-doc/examples/data';
const chromiumPath = args.chromium || '/usr/bin/chromium';
const methods = ['rcm', 'sift'];

function skip(why) {
  console.log(`SKIPPED: ${why}`);
  process.exit(SKIP);
}
function fail(why) {
  console.error(`FAILED: ${why}`);
  process.exitCode = 1;
  throw new Error(why);
}

if (!rcm || !fs.existsSync(rcm)) fail(`--rcm ${rcm}: no such executable`);
if (!fs.existsSync(chromiumPath)) skip(`${chromiumPath} not found (apt install chromium)`);
const graf1 = path.join(images, 'graf1.png');
const graf3 = path.join(images, 'graf3.png');
if (!fs.existsSync(graf1) || !fs.existsSync(graf3)) skip(`${graf1} / ${graf3} not found (apt install opencv-doc)`);
let chromium;
try {
  ({ chromium } = await import('playwright-core'));
} catch (e) {
  skip('playwright-core is not installed (cd tests/browser && npm ci)');
}
fs.mkdirSync(out, { recursive: true });

// What the command line prints for the same pair: "rcm: N matches, ...".
function cliMatches(method) {
  const text = execFileSync(rcm, ['match', graf1, graf3, '--method', method], { encoding: 'utf8' });
  const m = text.match(/^\S+: (\d+) matches/m);
  if (!m) fail(`rcm match --method ${method} printed no count: ${text}`);
  return Number(m[1]);
}

function startServer() {
  const server = spawn(rcm, ['serve', '--port', '0', '--methods', methods.join(',')], {
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let log = '';
  server.stderr.on('data', (d) => { log += d; });
  const url = new Promise((resolve, reject) => {
    let text = '';
    const timer = setTimeout(() => reject(new Error(`rcm serve printed no URL in 120 s: ${text}${log}`)), 120000);
    server.stdout.on('data', (d) => {
      text += d;
      const m = text.match(/rcm serve: (http:\/\/\S+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    });
    server.on('exit', (code) => reject(new Error(`rcm serve exited with ${code}: ${log}`)));
  });
  return { server, url, log: () => log };
}

const expected = Object.fromEntries(methods.map((m) => [m, cliMatches(m)]));
console.log(`rcm match (CLI): ${JSON.stringify(expected)}`);

const { server, url: urlPromise, log } = startServer();
let browser;
try {
  const url = await urlPromise;
  console.log(`server: ${url}`);
  browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: ['--no-sandbox'] });
  const page = await browser.newPage({ viewport: { width: 1280, height: 1000 } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  // Refused requests log 'Failed to load resource' (the refusal test expects
  // one); any other console error is the page's fault.
  page.on('console', (m) => {
    if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) pageErrors.push(m.text());
  });
  page.on('response', (r) => { if (r.status() === 404) pageErrors.push(`404: ${r.url()}`); });
  const external = [];
  page.on('request', (r) => { if (!r.url().startsWith(url) && !r.url().startsWith('blob:') && !r.url().startsWith('data:')) external.push(r.url()); });

  await page.goto(url);
  await page.waitForSelector('body[data-ready="1"]', { timeout: 30000 });
  await page.setInputFiles('#image0-input', graf1);
  await page.setInputFiles('#image1-input', graf3);
  for (const cb of await page.$$('.method-checkbox')) {
    const value = await cb.getAttribute('value');
    if (methods.includes(value) !== (await cb.isChecked())) await cb.click();
  }
  const started = Date.now();
  await page.click('#match-button');
  for (const m of methods) {
    await page.waitForSelector(`tr[data-method="${m}"][data-state="done"]`, { timeout: 600000 });
    await page.waitForSelector(`figure[data-method="${m}"] canvas[data-ready="1"]`, { timeout: 30000 });
  }
  console.log(`page: both methods done in ${((Date.now() - started) / 1000).toFixed(1)} s`);
  const shown = {};
  for (const m of methods) {
    shown[m] = Number(await page.textContent(`tr[data-method="${m}"] td.matches`));
    const inliers = Number(await page.textContent(`tr[data-method="${m}"] td.inliers`));
    if (!(inliers > 0 && inliers <= shown[m])) fail(`${m}: inliers ${inliers} of ${shown[m]}`);
  }
  console.log(`page: ${JSON.stringify(shown)}`);
  for (const m of methods) {
    if (shown[m] !== expected[m]) fail(`${m}: the page shows ${shown[m]} matches, rcm match ${expected[m]}`);
  }
  const switcher = await page.textContent('tr[data-method="rcm"] td.switcher');
  if (!/source: image [01]/.test(switcher)) fail(`no view switcher decision for rcm: '${switcher}'`);
  await page.screenshot({ path: path.join(out, 'serve_graf_rcm_sift.png'), fullPage: true });
  console.log(`screenshot: ${path.join(out, 'serve_graf_rcm_sift.png')}`);

  // A refused upload: the server's message on the page.
  const bogus = path.join(out, 'not_an_image.png');
  fs.writeFileSync(bogus, 'this is text, not a PNG');
  await page.setInputFiles('#image1-input', bogus);
  for (const cb of await page.$$('.method-checkbox')) {
    if ((await cb.getAttribute('value')) !== 'sift' && (await cb.isChecked())) await cb.click();
  }
  await page.click('#match-button');
  await page.waitForSelector('tr[data-method="sift"][data-state="error"]', { timeout: 60000 });
  const message = await page.textContent('tr[data-method="sift"] td.switcher');
  if (!/HTTP 415: file 'image1' is not an image/.test(message)) fail(`refusal shown as '${message}'`);
  console.log(`refusal: ${message}`);

  // Cancel while rcm runs: the page says so and stays usable.
  await page.setInputFiles('#image1-input', graf3);
  for (const cb of await page.$$('.method-checkbox')) {
    const want = (await cb.getAttribute('value')) === 'rcm';
    if (want !== (await cb.isChecked())) await cb.click();
  }
  await page.click('#match-button');
  await page.waitForSelector('#cancel-button:not([disabled])');
  await page.click('#cancel-button');
  await page.waitForFunction(() => document.getElementById('status').textContent === 'cancelled', null, { timeout: 30000 });
  if (await page.isDisabled('#match-button')) fail('the match button stays disabled after cancel');
  console.log('cancel: ok');

  if (external.length) fail(`the page fetched from other hosts: ${external.join(', ')}`);
  if (pageErrors.length) fail(`errors in the page: ${pageErrors.join(' | ')}`);
  console.log('PASSED');
} catch (e) {
  if (!process.exitCode) {
    console.error(`FAILED: ${e.message}`);
    process.exitCode = 1;
  }
  console.error(`server log:\n${log().slice(-4000)}`);
} finally {
  if (browser) await browser.close();
  server.kill('SIGTERM');
  await new Promise((resolve) => server.on('exit', resolve));
  if (server.exitCode !== 0 && server.exitCode !== null) {
    console.error(`rcm serve exited with ${server.exitCode} on SIGTERM`);
    process.exitCode = 1;
  }
}
