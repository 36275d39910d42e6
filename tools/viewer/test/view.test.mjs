// The viewer page in a real browser: headless Chromium (Debian's, /usr/bin/chromium, or
// $CHROMIUM) driven by playwright-core. Each page is written by `selfplan view` ($SELFPLAN_BIN,
// else target/release or target/debug) and opened from file:// with the network refused.
// Run: `npm test` in tools/viewer (tests/tests/view.rs runs it, from `.ci/run`).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, writeFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { inflateSync } from 'node:zlib';
import { chromium } from 'playwright-core';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..', '..');
const bin = process.env.SELFPLAN_BIN
  || [join(root, 'target', 'release', 'selfplan'), join(root, 'target', 'debug', 'selfplan')].find(existsSync);
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
const scratch = mkdtempSync(join(tmpdir(), 'selfplan-view-'));
let browser;

before(async () => {
  assert.ok(bin && existsSync(bin), 'no selfplan binary: build it or set SELFPLAN_BIN');
  assert.ok(existsSync(executablePath), `no Chromium at ${executablePath} (Debian's package chromium; set CHROMIUM)`);
  browser = await chromium.launch({
    executablePath,
    headless: true,
    // As a machine without a GPU runs it: software compositing, WebGL through SwiftShader.
    args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'],
  });
});
after(async () => {
  if (browser) await browser.close();
  rmSync(scratch, { recursive: true, force: true });
});

/** Writes the page of `plan` on `scenario` and its trace; returns the page's URL and the trace. */
function pageOf(name, scenario, plan) {
  const out = join(scratch, name);
  execFileSync(bin, ['view', join(root, scenario), plan, '--out', out], { stdio: 'pipe' });
  const trace = join(scratch, `${name}.jsonl`);
  try {
    execFileSync(bin, ['verify', join(root, scenario), plan, '--trace', trace], { stdio: 'pipe' });
  } catch (e) {
    if (e.status !== 1) throw e; // 1: the plan does not reach the goal, the trace is written
  }
  const lines = readFileSync(trace, 'utf8').trim().split('\n').map((l) => JSON.parse(l));
  return { url: pathToFileURL(join(out, 'index.html')).href, lines, html: join(out, 'index.html') };
}

/** Opens `url` in a fresh page that records console errors, page errors and every request that
 * is not of the page's own file or a data: URL (each one refused). */
async function open(url, size = { width: 1280, height: 800 }) {
  const page = await browser.newPage({ viewport: size });
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('requestfailed', (r) => problems.push(`request failed: ${r.url()}`));
  await page.route('**/*', (route) => {
    const u = route.request().url();
    if (u.startsWith('file:') || u.startsWith('data:')) return route.continue();
    problems.push(`request to the network: ${u}`);
    return route.abort();
  });
  await page.goto(url, { waitUntil: 'load' });
  await page.waitForFunction(() => window.selfplanView && window.selfplanView.frames() > 0, null, { timeout: 30000 });
  return { page, problems };
}

/** The PNG's inflated pixel rows (filter bytes included, as the contract check reads them). */
function pixels(png) {
  assert.equal(png.subarray(0, 8).toString('latin1'), '\x89PNG\r\n\x1a\n');
  const idat = [];
  for (let i = 8; i < png.length;) {
    const n = png.readUInt32BE(i);
    const type = png.subarray(i + 4, i + 8).toString('latin1');
    if (type === 'IDAT') idat.push(png.subarray(i + 8, i + 8 + n));
    i += 12 + n;
  }
  return inflateSync(Buffer.concat(idat));
}
const distinct = (px) => { const s = new Set(); for (let i = 0; i < px.length; i += 97) s.add(px[i]); return s.size; };
const differ = (a, b) => { let d = 0; for (let i = 0; i < Math.min(a.length, b.length); i += 13) if (a[i] !== b[i]) d++; return d; };
const shot = async (page) => pixels(await page.locator('#view canvas').screenshot());
const body = (page) => page.evaluate(() => ({ ...document.body.dataset, hash: location.hash }));
const drawn = (page) => page.evaluate(() => window.selfplanView.drawn());

test('the step: loads offline, draws every pose the trace has, slider, keys, hash, cameras', async () => {
  const { url, lines } = pageOf('step', 'scenarios/step-5in.toml', join(root, 'plans', 'step-5in.json'));
  const n = lines.length, mid = Math.floor(n / 2), last = n - 1;
  const { page, problems } = await open(`${url}#pose=0`);
  assert.equal(await page.evaluate(() => window.selfplanView.count), n, 'a pose per trace line');
  assert.equal(await page.evaluate(() => window.selfplanView.drawn().webgl), true, 'WebGL drew');
  // What is drawn is the trace's line, at the first, middle and last pose.
  const shots = [];
  for (const k of [0, mid, last]) {
    await page.evaluate((k) => window.selfplanView.setPose(k), k);
    const d = await drawn(page);
    assert.equal(d.pose, k);
    assert.equal(d.module, lines[k].module);
    assert.equal(d.phase, lines[k].phase);
    assert.deepEqual(d.body, lines[k].body);
    assert.deepEqual(d.feet, lines[k].feet);
    const b = await body(page);
    assert.deepEqual([b.pose, b.module, b.phase], [String(k), String(lines[k].module), lines[k].phase]);
    assert.equal(b.hash, `#pose=${k}`, 'the address follows the pose');
    shots.push(await shot(page));
  }
  for (const s of shots) assert.ok(distinct(s) >= 8, `a screenshot is nearly blank (${distinct(s)} values)`);
  assert.ok(differ(shots[0], shots[1]) >= 200, 'first and middle pose look alike');
  assert.ok(differ(shots[0], shots[2]) >= 200, 'first and last pose look alike');
  // The slider moves the robot.
  const k = Math.floor(n / 3);
  await page.locator('#slider').fill(String(k));
  const d = await drawn(page);
  assert.equal(d.pose, k);
  assert.deepEqual(d.body, lines[k].body);
  assert.ok(differ(shots[0], await shot(page)) >= 200, 'the slider did not move the robot');
  // Arrow keys step a pose; shift-arrow a module; End goes to the last pose and says why it ends.
  await page.locator('#view').focus();
  await page.keyboard.press('ArrowRight');
  assert.equal((await drawn(page)).pose, k + 1);
  await page.keyboard.press('ArrowLeft');
  assert.equal((await drawn(page)).pose, k);
  await page.keyboard.press('Shift+ArrowRight');
  const next = (await drawn(page)).pose;
  const want = lines.findIndex((l, i) => i > k && l.phase === 'end');
  assert.equal(next, want, 'shift-arrow goes to the end of the module (the next one\'s from an end)');
  await page.keyboard.press('End');
  assert.equal((await drawn(page)).pose, last);
  assert.match(await page.locator('#banner').innerText(), /Goal reached/);
  // The current module in the Table 2 panel.
  assert.equal(await page.locator('#table tr.current td').first().innerText(), String(lines[last].index));
  // Cameras: the top view is another picture; follow keeps the robot in view.
  const before = await shot(page);
  await page.locator('#cameras button[data-cam="top"]').click();
  assert.ok(differ(before, await shot(page)) >= 200, 'the top view looks like the 3/4 view');
  await page.locator('#cameras button[data-cam="side"]').click();
  await page.locator('#cameras button[data-cam="follow"]').click();
  assert.equal(await page.locator('#cameras button[aria-pressed="true"]').getAttribute('data-cam'), 'follow');
  // Play, pause.
  await page.evaluate(() => window.selfplanView.setPose(0));
  await page.locator('#play').click();
  await page.waitForFunction(() => window.selfplanView.pose() > 3, null, { timeout: 20000 });
  await page.locator('#play').click();
  assert.equal(await page.evaluate(() => window.selfplanView.playing()), false);
  assert.deepEqual(problems, []);
  await page.close();
  // A bookmark opens at its pose.
  const again = await open(`${url}#pose=${mid}`);
  const b = await body(again.page);
  assert.deepEqual([b.pose, b.module, b.phase], [String(mid), String(lines[mid].module), lines[mid].phase]);
  assert.deepEqual(again.problems, []);
  await again.page.close();
});

test('a plan that stops: its last pose in the constraint\'s colour, the account in words', async () => {
  const plan = join(scratch, 'unbalanced.json');
  writeFileSync(plan, JSON.stringify({ plan: [1, 2, 401, 402] }));
  const { url, lines } = pageOf('stopped', 'scenarios/walk-24in.toml', plan);
  const last = lines.length - 1;
  assert.equal(lines[last].stop.constraint, 'static_stability');
  const { page, problems } = await open(`${url}#pose=${last}`);
  const banner = page.locator('#banner');
  assert.match(await banner.innerText(), /static stability/);
  assert.match(await banner.innerText(), new RegExp(lines[last].stop.detail.slice(0, 20).replace(/[.*+?^${}()|[\]\\]/g, '\\$&')));
  assert.equal(await banner.evaluate((e) => getComputedStyle(e).backgroundColor), 'rgb(229, 57, 53)');
  assert.equal(await page.locator('#table tr.stopped td').first().innerText(), '3');
  const stopped = await shot(page);
  await page.evaluate(() => window.selfplanView.setPose(0));
  assert.ok(differ(stopped, await shot(page)) >= 200, 'the stopped pose is not drawn apart');
  assert.deepEqual(problems, []);
  await page.close();
});

test('terrain of boxes and of an elevation map is drawn', async () => {
  for (const name of ['boulder', 'dem', 'chimney']) {
    const { url, lines } = pageOf(name, `scenarios/${name}.toml`, join(root, 'plans', `${name}.json`));
    const { page, problems } = await open(`${url}#pose=${lines.length - 1}`);
    const s = await shot(page);
    assert.ok(distinct(s) >= 8, `${name}: nearly blank`);
    assert.deepEqual((await drawn(page)).body, lines[lines.length - 1].body);
    assert.deepEqual(problems, [], name);
    await page.close();
  }
});

test('a plan of 1,000 modules plays at 30 frames a second or more', async () => {
  // Stepping in place on flat ground: shift the body, swing the two legs it leaves, shift back.
  const cycle = [3, 401, 402, 201, 202, 4, 4, 101, 102, 301, 302, 3];
  const plan = join(scratch, 'thousand.json');
  writeFileSync(plan, JSON.stringify({ plan: Array.from({ length: 1000 }, (_, i) => cycle[i % cycle.length]) }));
  const { url, lines } = pageOf('thousand', 'scenarios/walk-24in.toml', plan);
  assert.equal(lines[lines.length - 1].index, 1000, 'every module executes');
  const { page, problems } = await open(url + (process.env.AA0 ? '#aa=0' : ''));
  const full = await page.evaluate(() => window.selfplanView.measure(4, 4, true));
  console.log(`# 1,000 modules (${lines.length} poses) at full resolution: ${full.fps.toFixed(1)} frames a second over ${full.seconds.toFixed(1)} s`);
  const m = await page.evaluate(() => window.selfplanView.measure(4, 4));
  const t = await page.evaluate(() => window.selfplanView.spent());
  console.log(`# 1,000 modules (${lines.length} poses): ${m.fps.toFixed(1)} frames a second over ${m.seconds.toFixed(1)} s, ${m.frames} frames, to pose ${m.poses}, settled at ${Math.round(m.resolution * 100)}% resolution; per frame ${(t.draw / t.draws).toFixed(2)} ms drawing the pose, ${(t.render / t.frames).toFixed(2)} ms rendering`);
  assert.ok(m.frames > 30, `only ${m.frames} frames drawn`);
  assert.ok(m.fps >= 30, `plays at ${m.fps.toFixed(1)} frames a second`);
  assert.deepEqual(problems, []);
  await page.close();
});
