// The dashboard and the display board in a real browser, driven by puppeteer-core: Debian's
// chromium (over the DevTools protocol) or Debian's firefox-esr (over WebDriver BiDi). One
// script, the same checks in both; nothing downloads a browser.
//
//   node tests/browser/dashboard.mjs <base_url> <credentials.json> <screenshot dir> <chromium|firefox>
//
// tests/browser.rs starts the server and runs this. Steps: sign in as the cashier; the map shows
// the demo trolleys; checkouts made through the scanner REST route appear on the till panels; a
// cashier void from the page; the trolley reaches its till; calling it shows on the board;
// paying cash from the page shows the change and moves the trip on; Print receipt opens the
// server's HTML receipt of that payment in its own window; a server restart; then the
// dashboard on a tablet (landscape and portrait, touch), opened later: the audit flags and the
// server's bill_long alert are there; no horizontal overflow, every till panel and the map
// reachable, a tap opens a bill whose buttons are touch-sized, a one-finger drag pans and a
// pinch and the buttons zoom the map. Screenshots go to the screenshot dir (Chromium's
// under the names docs/dashboard.md shows, Firefox's with a `-firefox` suffix). Exit code 0 only if
// every step passed.
//
// Rejected: playwright-core's Firefox over WebDriver BiDi (channel `moz-firefox`): 1.66 sends
// `emulation.setMediaFeaturesOverride` when it creates a context, which firefox-esr 153 does not
// know ("unknown command"), so no page can be opened at all.

import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { createInterface } from 'node:readline';
import puppeteer from 'puppeteer-core';

const [base, credsPath, shots, which = 'chromium'] = process.argv.slice(2);
if (!base || !credsPath || !shots) {
  console.error('usage: node dashboard.mjs <base_url> <credentials.json> <screenshot dir> <chromium|firefox>');
  process.exit(2);
}
const BROWSERS = {
  chromium: {
    browser: 'chrome',
    executablePath: '/usr/bin/chromium',
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--disable-background-networking'],
    suffix: '',
    shots: ['dashboard', 'bill', 'board', 'tablet', 'tablet-portrait', 'receipt', 'refund'],
  },
  firefox: {
    browser: 'firefox', executablePath: '/usr/bin/firefox-esr', args: [], suffix: '-firefox',
    shots: ['dashboard', 'tablet'], // the rest looks as in Chromium
  },
};
const engine = BROWSERS[which];
if (!engine) {
  console.error(`unknown browser ${which}: chromium or firefox`);
  process.exit(2);
}
/** Saves a screenshot of `page` as `name` (with the browser's suffix) if this browser keeps it. */
async function snap(page, name) {
  if (engine.shots.includes(name)) await page.screenshot({ path: join(shots, `${name}${engine.suffix}.png`) });
}
const creds = JSON.parse(readFileSync(credsPath, 'utf8'));
const LONG = 120_000; // trolleys drive across the store on a busy machine

const log = (...a) => console.log(new Date().toISOString().slice(11, 19), `[${which}]`, ...a);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// tests/browser.rs (which sets TILLWAY_BROWSER_HARNESS=1) answers STOP and START on stdin:
// it stops the server, then starts it again on the same port and data.
const stdinLines = createInterface({ input: process.stdin })[Symbol.asyncIterator]();
async function ask(what, expect) {
  console.log(what);
  const { value, done } = await stdinLines.next();
  check(!done && value.trim() === expect, `the test harness answered ${what} with ${value}`);
}

async function rest(method, path, token, body) {
  const res = await fetch(base + path, {
    method,
    headers: {
      Authorization: `Bearer ${token}`,
      ...(body ? { 'Content-Type': 'application/json' } : {}),
    },
    body: body ? JSON.stringify(body) : undefined,
  });
  const text = await res.text();
  let json = null;
  try { json = JSON.parse(text); } catch { /* not JSON */ }
  return { status: res.status, body: json, text };
}

function check(cond, what) {
  if (!cond) throw new Error(`check failed: ${what}`);
}

// The few page helpers the checks need, on puppeteer's API. Locators wait for the element to
// be visible, enabled and still before acting, as a person would.
const text = (p, sel) => p.$eval(sel, (e) => e.textContent);
const attr = (p, sel, name) => p.$eval(sel, (e, n) => e.getAttribute(n), name);
const count = async (p, sel) => (await p.$$(sel)).length;
const click = (p, sel) => p.locator(sel).click();
const fill = (p, sel, value) => p.locator(sel).fill(value);
// Waits poll on a timer, not on animation frames: puppeteer's default for visibility and
// functions is requestAnimationFrame, which Chromium does not run in a page in the background
// (the board, while the dashboard is in front), so such a wait would never end.
const POLL = 200;
const shown = (sel) => {
  const e = document.querySelector(sel);
  return !!e && e.getClientRects().length > 0 && getComputedStyle(e).visibility !== 'hidden';
};
async function visible(p, sel, timeout) {
  await p.waitForFunction(shown, { polling: POLL, timeout }, sel);
  return p.$(sel);
}
const hidden = (sel) => {
  const e = document.querySelector(sel);
  return !e || e.getClientRects().length === 0 || getComputedStyle(e).visibility === 'hidden';
};
const gone = (p, sel, timeout) => p.waitForFunction(hidden, { polling: POLL, timeout }, sel);
async function tap(p, sel) {
  const h = await visible(p, sel);
  await h.tap();
}

async function products() {
  const r = await rest('GET', '/api/v1/products?limit=200', creds.scanners['1']);
  check(r.status === 200, `product list: ${r.status} ${r.text}`);
  const items = r.body.items.filter((p) => p.active && p.unit_price_minor != null);
  return {
    plain: items.filter((p) => !p.min_age && p.unit_price_minor < 1500),
    adult: items.filter((p) => p.min_age === 18),
  };
}

async function scanAndCheckout(n, lines) {
  const token = creds.scanners[String(n)];
  for (const [i, [p, quantity]] of lines.entries()) {
    const r = await rest('POST', `/api/v1/trolleys/${n}/bill/scans`, token, {
      scan_id: `browser-${which}-${n}-${i}`, code: p.gtin, quantity,
    });
    check(r.status === 201, `scan on trolley ${n}: ${r.status} ${r.text}`);
  }
  const r = await rest('POST', `/api/v1/trolleys/${n}/checkout`, token);
  check(r.status === 200, `checkout of trolley ${n}: ${r.status} ${r.text}`);
  return r.body;
}

/** Waits until trolley `n` stands in its till's lane (queued, or further on). */
async function inLane(n) {
  const until = Date.now() + LONG;
  for (;;) {
    const r = await rest('GET', `/api/v1/trolleys/${n}`, creds.admin);
    check(r.status === 200, `trolley ${n}: ${r.status} ${r.text}`);
    if (['queued', 'to_till', 'at_till'].includes(r.body.phase)) return;
    check(Date.now() < until, `trolley ${n} did not reach its lane: ${r.text}`);
    await sleep(250);
  }
}

/** Signs in through the form (a wrong password first, when `tryWrong`). */
async function signIn(page, tryWrong) {
  await page.goto(base + '/');
  await visible(page, '#login-form');
  if (tryWrong) {
    await fill(page, '#username', creds.cashier_login.username);
    await fill(page, '#password', 'wrong password');
    await click(page, '#login-form button[type=submit]');
    await visible(page, '#login-error');
    log('a wrong password is refused:', await text(page, '#login-error'));
  }
  await fill(page, '#username', creds.cashier_login.username);
  await fill(page, '#password', creds.cashier_login.password);
  await click(page, '#login-form button[type=submit]');
  await visible(page, '#live-view');
}

const consoleErrors = [];
function watch(p, name) {
  p.on('pageerror', (e) => consoleErrors.push(`${name}: ${e}`));
  // The pages run under script-src 'self' and style-src 'self': any violation fails the test.
  p.on('console', (m) => {
    if (/Content.Security.Policy/i.test(m.text())) consoleErrors.push(`${name}: ${m.text()}`);
  });
  p.setDefaultTimeout(30_000);
}

/** The map's viewBox as [x, y, w, h]. */
const viewBox = (p) => p.$eval('#map svg', (s) => s.getAttribute('viewBox').split(/\s+/).map(Number));

/**
 * The dashboard on a tablet-sized touch screen: layout, a tap on a trolley, touch-sized buttons,
 * pan with one finger, zoom with a pinch and with the buttons. `n` is a trolley standing still
 * in a queue (no simulated cashier takes it away).
 */
async function tablet(browser, tills, n) {
  const ctx = await browser.createBrowserContext();
  const page = await ctx.newPage();
  lastPage = page;
  watch(page, 'tablet');
  for (const [name, width, height] of [['tablet', 1024, 768], ['tablet-portrait', 768, 1024]]) {
    await page.setViewport({ width, height, hasTouch: true, isMobile: true });
    if (name === 'tablet') await signIn(page, false);
    else await page.reload();
    await visible(page, '#live-view');
    await page.waitForFunction(() => document.querySelectorAll('#map g.trolley').length >= 20, { polling: POLL, timeout: 30_000 });
    await page.waitForFunction((k) => document.querySelectorAll('.till-panel').length === k, { polling: POLL, timeout: 30_000 }, tills);
    const where = `${name} ${width}×${height}`;
    // Opened after the fact, it still shows what the server knows: the audit flags of the
    // trolleys in line, and the alert of a bill left open at the till for long.
    await page.waitForFunction(() => document.querySelectorAll('.till-panel .flag').length >= 2
      && !document.querySelector('.till-panel .flag-unknown'), { polling: POLL, timeout: 30_000 });
    await page.waitForFunction((k) => [...document.querySelectorAll('#alerts .alert-bill_long')]
      .some((e) => e.textContent.includes(`Trolley ${k}: bill open at the till`)), { polling: POLL, timeout: 30_000 }, n);
    log(`${where}: a dashboard opened later shows the audit flags and the bill_long alert of trolley ${n}`);

    // Nothing sticks out sideways: the page never scrolls horizontally.
    const overflow = await page.evaluate(() => ({
      scroll: document.documentElement.scrollWidth, inner: window.innerWidth,
    }));
    check(overflow.scroll <= overflow.inner, `${where}: no horizontal overflow (${overflow.scroll} > ${overflow.inner} px)`);

    // Every till panel and the map can be scrolled to and then lies whole across the screen.
    const placed = await page.evaluate(() => [...document.querySelectorAll('.till-panel'), document.querySelector('#map svg')]
      .map((e) => {
        e.scrollIntoView({ block: 'nearest' });
        const r = e.getBoundingClientRect();
        return {
          what: e.dataset.till ? `till panel ${e.dataset.till}` : 'map',
          left: r.left, right: r.right, top: r.top, bottom: r.bottom, width: r.width, height: r.height,
          iw: window.innerWidth, ih: window.innerHeight,
        };
      }));
    for (const r of placed) {
      check(r.left >= 0 && r.right <= r.iw + 0.5 && r.top >= -0.5 && r.top < r.ih && r.width > 100 && r.height > 40,
        `${where}: ${r.what} is on screen once scrolled to: ${JSON.stringify(r)}`);
    }
    // Nor does anything stick out of its own box (clipped by the scrolling side column).
    const clipped = await page.evaluate(() => {
      const side = document.querySelector('.side');
      const edge = side.getBoundingClientRect().right;
      return [...side.querySelectorAll('*')].filter((e) => e.getBoundingClientRect().right > edge + 0.5)
        .map((e) => `${e.tagName.toLowerCase()}.${e.className} right ${e.getBoundingClientRect().right.toFixed(1)} > ${edge.toFixed(1)} px`);
    });
    check(clipped.length === 0, `${where}: nothing is cut off on the right: ${clipped.join('; ')}`);
    const links = await page.evaluate(() => [...document.querySelectorAll('.till-panel button')]
      .map((b) => b.getBoundingClientRect().height));
    check(links.length >= 2 && links.every((h) => h >= 40), `${where}: the till panels' buttons are touch-sized: ${links.join(', ')} px`);
    const map = placed.at(-1);
    check(map.height >= 250 && map.bottom <= map.ih + 0.5, `${where}: the map is at least 250 px high and whole: ${JSON.stringify(map)}`);

    // A tap on the trolley opens its bill; every button in it is at least 40 px high.
    const trolley = `#map g.trolley[data-number="${n}"]`;
    await page.$eval('#map', (e) => e.scrollIntoView({ block: 'nearest' }));
    // Where a person sees it: its circle's centre, once drawn inside the map on screen.
    const at = await (await page.waitForFunction((sel) => {
      const c = document.querySelector(`${sel} .body`)?.getBoundingClientRect();
      const m = document.querySelector('#map svg').getBoundingClientRect();
      const x = c && c.left + c.width / 2;
      const y = c && c.top + c.height / 2;
      return c && c.width > 0 && x > m.left && x < m.right && y > m.top && y < m.bottom
        && y > 0 && y < innerHeight && { x, y };
    }, { polling: POLL, timeout: 15_000 }, trolley)).jsonValue();
    await page.touchscreen.tap(at.x, at.y);
    await visible(page, '#bill-dialog[open] .bill-actions button');
    check((await text(page, '#bill-title')).includes(`Trolley ${n}`), `${where}: the tap opened trolley ${n}`);
    // One evaluation, not $$eval: a re-render between finding and measuring detaches them.
    const buttons = await page.evaluate(() => [...document.querySelectorAll('#bill-dialog button')]
      .filter((b) => b.getClientRects().length)
      .map((b) => ({ text: b.textContent.trim(), h: b.getBoundingClientRect().height, w: b.getBoundingClientRect().width })));
    check(buttons.length >= 3, `${where}: the bill shows its actions: ${JSON.stringify(buttons)}`);
    for (const b of buttons) check(b.h >= 40 && b.w >= 40, `${where}: button "${b.text}" is touch-sized: ${b.w}×${b.h} px`);
    const box = await page.$eval('#bill-dialog', (d) => { const r = d.getBoundingClientRect(); return { left: r.left, right: r.right, iw: innerWidth }; });
    check(box.left >= 0 && box.right <= box.iw, `${where}: the bill fits the screen: ${JSON.stringify(box)}`);
    await tap(page, '#bill-dialog [data-close]');
    await gone(page, '#bill-dialog[open]');
    log(`${where}: layout fits; a tap opened trolley ${n}; ${buttons.length} buttons ≥ 40 px`);

    // One finger pans: the view moves against the finger by the distance dragged.
    const m = await page.$eval('#map svg', (s) => { const r = s.getBoundingClientRect(); return { x: r.left + r.width / 2, y: r.top + r.height / 2, w: r.width, h: r.height }; });
    await click(page, '#zoom-reset');
    const v0 = await viewBox(page);
    const scale = Math.min(m.w / v0[2], m.h / v0[3]); // px per metre (xMidYMid meet)
    // Start on empty floor near the centre, not on a trolley (a trolley takes the tap).
    const finger = await page.touchscreen.touchStart(m.x - 40, m.y - 40);
    for (const k of [1, 2, 3, 4]) await finger.move(m.x - 40 + 30 * k, m.y - 40 + 15 * k);
    await finger.end();
    const v1 = await viewBox(page);
    const [dx, dy] = [(v0[0] - v1[0]) * scale, (v0[1] - v1[1]) * scale];
    check(Math.abs(dx - 120) < 12 && Math.abs(dy - 60) < 12 && v1[2] === v0[2],
      `${where}: a one-finger drag of 120×60 px pans the map by it: ${dx.toFixed(1)}×${dy.toFixed(1)} px, ${JSON.stringify([v0, v1])}`);

    // Two fingers moving apart, from 60 to 180 px, zoom in three times.
    const a = await page.touchscreen.touchStart(m.x - 30, m.y + 10);
    const b = await page.touchscreen.touchStart(m.x + 30, m.y + 10);
    for (const k of [1, 2, 3, 4]) {
      await a.move(m.x - 30 - 15 * k, m.y + 10);
      await b.move(m.x + 30 + 15 * k, m.y + 10);
    }
    await a.end();
    await b.end();
    const v2 = await viewBox(page);
    const zoom = v1[2] / v2[2];
    check(Math.abs(zoom - 3) < 0.15, `${where}: a pinch from 60 to 180 px zooms in ×3 (×${zoom.toFixed(2)}): ${JSON.stringify([v1, v2])}`);

    // The buttons, tapped: zoom out, then the whole store again.
    // A tap's click comes after the touch events it is made of, and a loaded Chromium now and
    // then drops a tap that follows a pinch (no click at all): count the clicks the button gets,
    // tap again only while it has none, and check the view against the clicks it got.
    await page.waitForFunction(() => !document.querySelector('#map svg').classList.contains('panning'),
      { polling: POLL, timeout: 10_000 });
    const tapUntilClicked = async (sel) => {
      await page.$eval(sel, (b) => { b.dataset.clicks = '0'; b.onclick = () => { b.dataset.clicks = String(+b.dataset.clicks + 1); }; });
      for (let attempt = 1; ; attempt++) {
        await tap(page, sel);
        try {
          await page.waitForFunction((s) => +document.querySelector(s).dataset.clicks > 0, { polling: POLL, timeout: 4_000 }, sel);
          break;
        } catch (e) {
          if (attempt === 3) throw new Error(`${where}: three taps on ${sel} gave no click`);
          log(`${where}: the browser dropped a tap on ${sel}; tapping again`);
        }
      }
      await sleep(300); // a late click of a dropped tap would show here
      return page.$eval(sel, (b) => { b.onclick = null; return +b.dataset.clicks; });
    };
    const clicks = await tapUntilClicked('#zoom-out');
    const v3 = await viewBox(page);
    check(Math.abs(v3[2] / v2[2] - 1.3 ** clicks) < 0.01 * clicks,
      `${where}: each tap on − zooms out ×1.3 (${clicks} click): ${JSON.stringify([v2, v3])}`);
    await tapUntilClicked('#zoom-reset');
    check(JSON.stringify(await viewBox(page)) === JSON.stringify(v0), `${where}: Whole store resets the view`);
    log(`${where}: drag panned ${dx.toFixed(0)}×${dy.toFixed(0)} px; pinch zoomed ×${zoom.toFixed(2)}; buttons zoom`);
    await page.evaluate(() => window.scrollTo(0, 0));
    await snap(page, name);
  }
  await ctx.close();
}

const browser = await puppeteer.launch({
  browser: engine.browser,
  executablePath: engine.executablePath,
  headless: true,
  args: engine.args,
});
log('browser', await browser.version());
const notes = [];
let failed = false;
let lastPage = null; // shown in failure.png when a check fails
try {
  check(creds.cashier_login, 'the credentials file names the cashier login');
  {
    const r = await fetch(base + '/');
    check((r.headers.get('content-security-policy') || '').includes("script-src 'self'"), 'the dashboard is served with its CSP');
  }
  const ctx = await browser.createBrowserContext();
  const page = await ctx.newPage();
  lastPage = page;
  await page.setViewport({ width: 1366, height: 768 });
  watch(page, 'dashboard');

  // 1. Sign in.
  await signIn(page, true);
  log('signed in');

  // 2. The map with the demo trolleys.
  await page.waitForSelector('#map svg .fixture');
  const fixtures = await count(page, '#map svg .fixture');
  check(fixtures >= 10, `map fixtures drawn: ${fixtures}`);
  await page.waitForFunction(() => document.querySelectorAll('#map g.trolley').length >= 20, { polling: POLL, timeout: 30_000 });
  log('map shows', await count(page, '#map g.trolley'), 'trolleys');

  // At whole-store zoom the labels lie on top of the trolleys and the free trolleys parked at
  // the bay do not run together; zoomed in, their numbers show again.
  {
    const far = () => page.evaluate(() => {
      const svg = document.querySelector('#map svg');
      const layers = [...svg.children].map((g) => g.getAttribute('class'));
      const bodies = [...svg.querySelectorAll('.trolley.phase-free .body')].map((b) => b.getBoundingClientRect());
      let overlaps = 0;
      for (let i = 0; i < bodies.length; i++) {
        for (let j = i + 1; j < bodies.length; j++) {
          const [a, b] = [bodies[i], bodies[j]];
          const w = Math.min(a.right, b.right) - Math.max(a.left, b.left);
          const h = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
          if (w > 0.5 && h > 0.5) overlaps++;
        }
      }
      const numbers = [...svg.querySelectorAll('.trolley.phase-free .number')].filter((t) => t.getClientRects().length && t.getBoundingClientRect().width > 0).length;
      return {
        far: svg.classList.contains('far'), layers, free: bodies.length, overlaps, numbers,
        bayLabel: !!svg.querySelector('.layer-labels .map-label[data-place="trolley_bay"]'),
      };
    });
    const whole = await far();
    check(whole.far && whole.free >= 10 && whole.overlaps === 0 && whole.numbers === 0,
      `whole store: ${whole.free} free trolleys drawn small without numbers, none overlapping: ${JSON.stringify(whole)}`);
    check(whole.layers.at(-1) === 'layer-labels' && whole.layers.at(-2) === 'layer-trolleys' && whole.bayLabel,
      `the labels (the trolley bay's too) are drawn over the trolleys: ${JSON.stringify(whole)}`);
    for (let i = 0; i < 3; i++) await click(page, '#zoom-in');
    const near = await far();
    check(!near.far && near.numbers > 0, `zoomed in, the free trolleys' numbers show: ${JSON.stringify(near)}`);
    await click(page, '#zoom-reset');
    log(`whole store: ${whole.free} free trolleys small, no overlap, labels on top; zoomed in: ${near.numbers} numbers`);
  }

  // People seen by a store camera appear on the map.
  {
    const r = await rest('POST', '/api/v1/obstacles', creds.admin, {
      source: 'browser-test-camera',
      items: [
        { x: 18, y: 20, vx: 0, vy: 0.3, radius_m: 0.3, ttl_ms: 60000 },
        { x: 35.5, y: 12, vx: 0, vy: 0, radius_m: 0.3, ttl_ms: 60000 },
        { x: 8, y: 30, vx: 0.2, vy: 0, radius_m: 0.3, ttl_ms: 60000 },
      ],
    });
    check(r.status === 202, `people reported: ${r.status} ${r.text}`);
    await page.waitForFunction(() => document.querySelectorAll('#map .person').length >= 3, { polling: POLL, timeout: 15_000 });
    // Pushed over the dashboard socket: no polling of GET /api/v1/people while it is up.
    const polls = [];
    const onRequest = (req) => { if (req.url().includes('/api/v1/people')) polls.push(req.url()); };
    page.on('request', onRequest);
    await sleep(2500);
    page.off('request', onRequest);
    check(polls.length === 0, `the page polled the people while its socket was up: ${polls.length} requests`);
    log('the map shows the people a camera reported, pushed over the socket');
  }

  // 3. Checkouts through the scanner REST route appear on the till panels.
  const { plain, adult } = await products();
  check(plain.length >= 5, 'plain demo products');
  const trip = await scanAndCheckout(7, [[plain[0], 3], [plain[1], 1], [plain[2], 2]]);
  log('trolley 7 checked out to till', trip.trip.till);
  // A trolley still on its way gives its place to one already standing in the lane behind it
  // (TillQueues::reorder), so the others check out once trolley 7 stands in its lane: the
  // page then knows which trolley its till serves first.
  await inLane(7);
  const others = [];
  others.push(await scanAndCheckout(12, [[plain[3], 2], ...(adult.length ? [[adult[0], 1]] : [])]));
  others.push(await scanAndCheckout(4, [[plain[4], 4]]));
  const till = trip.trip.till;
  await page.waitForSelector(`.till-panel[data-till="${till}"] .queue-item[data-trolley="7"]`, { timeout: 30_000 });
  log('trolley 7 is on the panel of till', till);

  // 4. A cashier void from the page, while the trolley drives (bill submitted).
  await click(page, '.queue-item[data-trolley="7"] .trolley-link');
  await page.waitForSelector('#bill-dialog[open] tr[data-line="1"]');
  const before = await text(page, '#bill-dialog tr[data-line="1"]');
  check(before.includes('3 ×'), `line 1 has 3 units: ${before}`);
  await click(page, '#bill-dialog tr[data-line="1"] [data-action="void"]');
  await page.waitForSelector('#confirm-dialog[open]');
  await click(page, '#confirm-ok'); // no reason yet: the form refuses
  await sleep(300);
  check(await count(page, '#confirm-dialog[open]') === 1, 'a void without a reason is not sent');
  await fill(page, '#void-reason', 'Damaged');
  await click(page, '#confirm-ok');
  await page.waitForFunction(() => document.querySelector('#bill-dialog tr[data-line="1"]')?.textContent.includes('2 ×'), { polling: POLL });
  await page.waitForSelector('#bill-dialog .notes li');
  log('voided one unit of line 1 from the page');
  await page.waitForSelector('#bill-dialog .log');
  check((await text(page, '#bill-dialog .log summary')).includes('1 void'), 'the scan log shows the void');

  // The board, open meanwhile.
  const board = await ctx.newPage();
  await board.setViewport({ width: 1280, height: 720 });
  watch(board, 'board');
  await board.goto(base + '/display');
  await board.waitForSelector('.till-card');

  // 5. The trolley reaches its till: the page enables Call and Take payment.
  await page.bringToFront();
  await page.waitForSelector('#bill-dialog [data-action="pay"]:not([disabled])', { timeout: LONG });
  log('trolley 7 is at till', till);
  await snap(page, 'bill');

  // 6. Call the customer: the board flashes it.
  await click(page, '#bill-dialog [data-action="call"]');
  await board.waitForSelector(`#call .call-text[data-trolley="7"][data-till="${till}"]`, { timeout: 15_000 });
  const called = await text(board, '#call');
  check(called.includes(`Trolley 7 — till ${till}`), `board call text: ${called}`);
  check(!/[€$£]|\d+\.\d\d/.test(await text(board, 'body')), 'the board shows no prices');
  log('the board shows the call:', called.trim());
  await snap(board, 'board');

  // 7. Take cash; the change shows; the trip moves on.
  const total = Number(await attr(page, '#bill-dialog [data-total]', 'data-total'));
  await click(page, '#bill-dialog [data-action="pay"]');
  await page.waitForSelector('#confirm-dialog[open]');
  await click(page, '#pay-cash');
  const tendered = Math.ceil((total + 1) / 1000) * 1000; // the next 10.00 above
  await fill(page, '#tendered', (tendered / 100).toFixed(2));
  const change = await text(page, '#change');
  check(change.includes(((tendered - total) / 100).toFixed(2)), `change shown before paying: ${change}`);
  await click(page, '#confirm-ok');
  await page.waitForSelector('#bill-dialog .receipt [data-change]');
  const shown = Number(await attr(page, '#bill-dialog [data-change]', 'data-change'));
  check(shown === tendered - total, `receipt change ${shown} = ${tendered} − ${total}`);
  log('paid cash', total, 'tendered', tendered, 'change', shown);
  const billId = await attr(page, '#bill-dialog .receipt', 'data-bill');
  check(/^[0-9]+$/.test(billId || ''), `the receipt names its bill: ${billId}`);

  // 7b. Print receipt: the button opens the server's HTML receipt of this bill in a window of
  //     its own (the session cookie goes along): the store, the number, the total, the change,
  //     styled under the page's own CSP nonce, with a Print button that prints.
  const number = Number(await attr(page, '#bill-dialog [data-receipt-number]', 'data-receipt-number'));
  check(Number.isInteger(number) && number >= 1, `the dialog shows the receipt number: ${number}`);
  const opened = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('the receipt window never opened')), 30_000);
    page.once('popup', (p) => { clearTimeout(timer); resolve(p); });
  });
  await click(page, '#bill-dialog [data-action="print-receipt"]');
  const rp = await opened;
  watch(rp, 'receipt');
  await rp.waitForSelector('#receipt', { timeout: 30_000 });
  check(rp.url().endsWith(`/receipt`) && rp.url().includes('/api/v1/bills/'), `the receipt window's address: ${rp.url()}`);
  check(await attr(rp, '#receipt', 'data-number') === String(number), 'the window shows the receipt of this payment');
  const paper = await text(rp, '#receipt');
  for (const want of ['Tillway Demo Market', (total / 100).toFixed(2), (tendered / 100).toFixed(2), (shown / 100).toFixed(2), creds.cashier_login.username]) {
    check(paper.includes(want), `the receipt shows ${want}: ${paper}`);
  }
  const font = await rp.evaluate(() => getComputedStyle(document.querySelector('#receipt')).fontFamily);
  check(/mono/i.test(font), `the receipt's own style applies (nonce): font ${font}`);
  await rp.evaluate(() => { window.printed = 0; window.print = () => { window.printed += 1; }; });
  await click(rp, '#print');
  check(await rp.evaluate(() => window.printed) === 1, 'the receipt\'s Print button prints');
  if (engine.shots.includes('receipt')) {
    await rp.setViewport({ width: 420, height: 900, deviceScaleFactor: 2 });
    await (await rp.$('#receipt')).screenshot({ path: join(shots, `receipt${engine.suffix}.png`) });
  }
  log('the receipt window shows receipt', number);
  await rp.close();
  await page.bringToFront();
  await page.waitForFunction(() => {
    const g = document.querySelector('#map g.trolley[data-number="7"]');
    return g && /phase-(paid|to_pickup|ready_for_pickup|released|returning|parked|free)/.test(g.getAttribute('class'));
  }, { polling: POLL, timeout: 30_000 });
  const r = await rest('GET', '/api/v1/trolleys/7', creds.cashier);
  check(r.status === 200 && ['paid', 'to_pickup', 'ready_for_pickup', 'released', 'returning', 'parked', null].includes(r.body.phase),
    `trip moved on after payment: ${r.text}`);
  log('trolley 7 moved on:', r.body.phase);
  await click(page, '#bill-dialog .bill-actions .primary');
  await sleep(500);

  // 7c. The day's report: the payment just taken is in it (net at least its total, its
  //     receipt number within the day's range), and its CSV can be downloaded.
  await click(page, '#open-report');
  await page.waitForSelector('#report-dialog[open] .report-summary[data-net]', { timeout: 30_000 });
  const net = Number(await attr(page, '#report-dialog .report-summary', 'data-net'));
  check(net >= total, `the day's net ${net} includes this payment's ${total}`);
  const shown7 = await text(page, '#report-body');
  const range = shown7.match(/Receipts\s*(\d+)\s*–\s*(\d+)/);
  check(range && Number(range[1]) <= number && number <= Number(range[2]),
    `the day's receipts include no. ${number}: ${range && range[0]}`);
  check(await count(page, '#report-csv:not([disabled])') === 1, 'the report offers its CSV');
  log('the day report shows net', net, 'and', range && range[0]);
  await click(page, '#report-dialog [data-close]');
  await sleep(300);

  // 7d. A refund from the page: the bill found by its number, one unit of line 2 given back
  //     (its whole total: it sold one), a reason required; found again, the line has none left.
  const findRefund = async () => {
    await fill(page, '#refund-bill', billId);
    await click(page, '#refund-find button[type=submit]');
    await page.waitForSelector('#refund-dialog tr[data-line="2"] input.qty');
  };
  await click(page, '#open-refund');
  await page.waitForSelector('#refund-dialog[open]');
  await findRefund();
  const line2 = Number((await rest('GET', `/api/v1/bills/${billId}`, creds.cashier)).body.lines.find((l) => l.line === 2).line_total_minor);
  await fill(page, '#refund-dialog tr[data-line="2"] input.qty', '1');
  await click(page, '#refund-submit');
  await sleep(300); // no reason yet: the form refuses
  check(await count(page, '#refund-dialog .refund-done') === 0, 'a refund without a reason is not sent');
  check((await rest('GET', `/api/v1/bills/${billId}/refunds`, creds.cashier)).body.length === 0, 'nothing was refunded');
  await fill(page, '#refund-reason', 'Damaged');
  await snap(page, 'refund');
  await click(page, '#refund-submit');
  await page.waitForSelector('#refund-dialog .refund-done[data-amount]');
  const back = Number(await attr(page, '#refund-dialog .refund-done', 'data-amount'));
  check(back === line2, `the refund gives back line 2's ${line2}: ${back}`);
  const refunds = await rest('GET', `/api/v1/bills/${billId}/refunds`, creds.cashier);
  check(refunds.status === 200 && refunds.body.length === 1 && refunds.body[0].amount_minor === line2,
    `the server recorded one refund of ${line2}: ${refunds.text}`);
  await findRefund();
  check(await count(page, '#refund-dialog tr[data-line="2"] input.qty[disabled]') === 1, 'line 2 has nothing left to refund');
  check((await text(page, '#refund-body')).includes(`receipt ${refunds.body[0].receipt_number}`), 'the earlier refund is listed');
  log('refunded line 2 of bill', billId, 'from the page:', back);
  await click(page, '#refund-dialog [data-close]');
  await sleep(300);

  // 7e. A trolley left in an aisle with an open bill: the cashier returns it from its bill.
  {
    const scan = await rest('POST', '/api/v1/trolleys/15/bill/scans', creds.scanners['15'],
      { scan_id: `browser-${which}-15-0`, code: plain[0].gtin, quantity: 1 });
    check(scan.status === 201, `scan on trolley 15: ${scan.status} ${scan.text}`);
    await click(page, '#map g.trolley[data-number="15"]');
    await page.waitForSelector('#bill-dialog[open] #bill-actions [data-action="return"]');
    await click(page, '#bill-dialog [data-action="return"]');
    await page.waitForSelector('#confirm-dialog[open]');
    check((await text(page, '#confirm-body')).includes('abandoned'), 'the confirmation says the bill is closed as abandoned');
    await click(page, '#confirm-ok');
    await gone(page, '#confirm-dialog', 15_000);
    const t15 = await rest('GET', '/api/v1/trolleys/15', creds.cashier);
    check(t15.status === 200 && ['released', 'returning', 'parked'].includes(t15.body.phase), `trolley 15 goes back to the bay: ${t15.text}`);
    log('returned trolley 15 to the bay from the page:', t15.body.phase);
    await click(page, '#bill-dialog [data-close]');
    await sleep(300);
  }

  // 7f. A checkout pressed by mistake: cancelled from the page while the trolley drives to
  //     its queue; its bill opens again.
  {
    await scanAndCheckout(16, [[plain[1], 1]]);
    await click(page, '#map g.trolley[data-number="16"]');
    await page.waitForSelector('#bill-dialog[open] #bill-actions [data-action="cancel-checkout"]');
    await click(page, '#bill-dialog [data-action="cancel-checkout"]');
    await page.waitForSelector('#confirm-dialog[open]');
    await click(page, '#confirm-ok');
    await gone(page, '#confirm-dialog', 15_000);
    const t16 = await rest('GET', '/api/v1/trolleys/16', creds.cashier);
    const b16 = await rest('GET', '/api/v1/trolleys/16/bill', creds.cashier);
    check(t16.body.phase === 'shopping' && b16.body.state === 'open',
      `trolley 16 shops again with its bill open: ${t16.text} ${b16.text}`);
    log('cancelled the checkout of trolley 16 from the page');
    await click(page, '#bill-dialog [data-close]');
    await sleep(300);
  }

  // 7g. Trolley 12 has an 18+ item: payment waits for the ID check, recorded from the page
  //     (not without a seen ID), and the bill's log names the cashier who did it.
  if (adult.length) {
    await click(page, '.queue-item[data-trolley="12"] .trolley-link');
    await page.waitForSelector('#bill-dialog[open] [data-action="confirm-age"]');
    check(await count(page, '#bill-dialog [data-action="pay"][disabled]') === 1, 'no payment before the ID check');
    await click(page, '#bill-dialog [data-action="confirm-age"]');
    await page.waitForSelector('#confirm-dialog[open] #id-seen');
    await click(page, '#confirm-ok');
    await visible(page, '#confirm-error', 10_000);
    check(await count(page, '#confirm-dialog[open]') === 1, 'an ok without a seen ID is not sent');
    await click(page, '#id-seen');
    await click(page, '#confirm-ok');
    await page.waitForSelector('#bill-dialog [data-check="age"]');
    const audit = await rest('GET', '/api/v1/trolleys/12/audit', creds.cashier);
    check(audit.status === 200 && audit.body.payable === true && audit.body.age_check?.outcome === 'ok',
      `the server recorded the ID check: ${audit.text}`);
    const logText = await text(page, '#bill-dialog .log');
    check(logText.includes(creds.cashier_login.username), `the log names the cashier: ${logText}`);
    log('checked the ID of trolley 12 from the page');
    await click(page, '#bill-dialog [data-close]');
    await sleep(300);
  } else {
    notes.push('the demo catalogue has no age-limited product: the ID check was not tried');
  }
  await snap(page, 'dashboard');

  // 8. A server restart: both pages say they are offline, then come back by themselves.
  if (process.env.TILLWAY_BROWSER_HARNESS === '1') {
    await ask('STOP', 'stopped');
    await visible(page, '#offline', 30_000);
    await visible(board, '#offline', 30_000);
    log('server down: both pages show that they are offline');
    await ask('START', 'started');
    await page.waitForSelector('#conn.conn-online', { timeout: 60_000 });
    check(await count(page, '#offline[hidden]') === 1, 'the offline banner is gone');
    await gone(board, '#offline', 60_000);
    await page.waitForFunction(() => document.querySelectorAll('#map g.trolley').length >= 20, { polling: POLL, timeout: 30_000 });
    log('server back: both pages reconnected by themselves');
  } else {
    notes.push('restart not checked: not run by tests/browser.rs');
  }

  // 9. A tablet, on a trolley that waits in a queue.
  const tills = await rest('GET', '/api/v1/tills', creds.cashier);
  check(tills.status === 200 && tills.body.length >= 2, `the tills: ${tills.status} ${tills.text}`);
  await tablet(browser, tills.body.length, 12);

  // 10. Log out: the page returns to the sign-in form and the session is dead at once.
  lastPage = page;
  await page.bringToFront();
  await click(page, '#logout');
  await visible(page, '#login-form');
  const after = await page.evaluate(async () => (await fetch('/api/v1/sessions/current', { credentials: 'same-origin' })).status);
  check(after === 401, `the session is over after logging out: ${after}`);
  log('logged out');
  check(consoleErrors.length === 0, `no uncaught script errors: ${consoleErrors.join(' | ')}`);
  log('checked out also:', others.map((o) => `trolley → till ${o.trip.till}`).join(', '));
} catch (e) {
  failed = true;
  console.error(e && e.stack ? e.stack : String(e));
  if (lastPage) await lastPage.screenshot({ path: join(shots, `failure-${which}.png`) }).catch(() => {});
} finally {
  await browser.close();
}
for (const n of notes) console.log('note:', n);
stdinLines.return && (await stdinLines.return());
console.log(failed ? `browser test FAILED in ${which}` : `browser test passed in ${which}`);
process.exit(failed ? 1 : 0);
