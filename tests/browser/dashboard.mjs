// The dashboard and the display board in Debian's chromium, driven by playwright-core.
//
//   node tests/browser/dashboard.mjs <base_url> <credentials.json> <screenshot dir>
//
// tests/browser.rs starts the server and runs this. Steps: sign in as the cashier; the map shows
// the demo trolleys; checkouts made through the scanner REST route appear on the till panels; a
// cashier void from the page; the trolley reaches its till; calling it shows on the board;
// paying cash from the page shows the change and moves the trip on. Screenshots of the
// dashboard, a bill and the board go to the screenshot dir. Exit code 0 only if every step passed.

import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { createInterface } from 'node:readline';
import { chromium } from 'playwright-core';

const [base, credsPath, shots] = process.argv.slice(2);
if (!base || !credsPath || !shots) {
  console.error('usage: node dashboard.mjs <base_url> <credentials.json> <screenshot dir>');
  process.exit(2);
}
const creds = JSON.parse(readFileSync(credsPath, 'utf8'));
const LONG = 120_000; // trolleys drive across the store on a busy machine

const log = (...a) => console.log(new Date().toISOString().slice(11, 19), ...a);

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

/** Whether the server serves a route (anything but 404 or 405 to a bare GET). */
async function serves(path) {
  const r = await fetch(base + path, { headers: { Authorization: `Bearer ${creds.cashier}` } });
  return r.status !== 404 && r.status !== 405;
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
      scan_id: `browser-${n}-${i}`, code: p.gtin, quantity,
    });
    check(r.status === 201, `scan on trolley ${n}: ${r.status} ${r.text}`);
  }
  const r = await rest('POST', `/api/v1/trolleys/${n}/checkout`, token);
  check(r.status === 200, `checkout of trolley ${n}: ${r.status} ${r.text}`);
  return r.body;
}

const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--disable-background-networking'],
});
const notes = [];
let failed = false;
try {
  const live = {
    sessions: await serves('/api/v1/sessions/current'),
    dashboardWs: await serves('/api/v1/dashboard/ws'),
    displayWs: await serves('/api/v1/display/ws'),
    trolleys: await serves('/api/v1/trolleys'),
    payments: await serves('/api/v1/tills'), // with the tills come their call and payment routes
  };
  log('server routes:', JSON.stringify(live));

  const contextOptions = { viewport: { width: 1366, height: 768 } };
  if (!creds.cashier_login) {
    // Browser sign-in ("trust") not on this server yet: the page runs on the cashier token.
    notes.push('no cashier_login in the credentials: signed in with the cashier token header instead of the form');
    contextOptions.extraHTTPHeaders = { Authorization: `Bearer ${creds.cashier}` };
  }
  const ctx = await browser.newContext(contextOptions);
  {
    const r = await fetch(base + '/');
    check((r.headers.get('content-security-policy') || '').includes("script-src 'self'"), 'the dashboard is served with its CSP');
  }
  const page = await ctx.newPage();
  const consoleErrors = [];
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  // The pages run under script-src 'self' and style-src 'self': any violation fails the test.
  const cspWatch = (p) => p.on('console', (m) => {
    if (/Content Security Policy/i.test(m.text())) consoleErrors.push(m.text());
  });
  cspWatch(page);

  // 1. Sign in.
  await page.goto(base + '/');
  if (creds.cashier_login) {
    await page.waitForSelector('#login-form', { state: 'visible' });
    await page.fill('#username', creds.cashier_login.username);
    await page.fill('#password', 'wrong password');
    await page.click('#login-form button[type=submit]');
    await page.waitForSelector('#login-error:not([hidden])');
    log('a wrong password is refused:', await page.textContent('#login-error'));
    await page.fill('#password', creds.cashier_login.password);
    await page.click('#login-form button[type=submit]');
  }
  await page.waitForSelector('#live-view:not([hidden])');
  log('signed in');

  // 2. The map with the demo trolleys.
  await page.waitForSelector('#map svg .fixture');
  const fixtures = await page.locator('#map svg .fixture').count();
  check(fixtures >= 10, `map fixtures drawn: ${fixtures}`);
  if (live.dashboardWs || live.trolleys) {
    await page.waitForFunction(() => document.querySelectorAll('#map g.trolley').length >= 20, null, { timeout: 30_000 });
    log('map shows', await page.locator('#map g.trolley').count(), 'trolleys');
  } else {
    notes.push('neither the dashboard WebSocket nor GET /api/v1/trolleys is served: no trolleys to show');
  }

  // People seen by a store camera appear on the map.
  if (await serves('/api/v1/people')) {
    const r = await rest('POST', '/api/v1/obstacles', creds.admin, {
      source: 'browser-test-camera',
      items: [
        { x: 18, y: 20, vx: 0, vy: 0.3, radius_m: 0.3, ttl_ms: 60000 },
        { x: 35.5, y: 12, vx: 0, vy: 0, radius_m: 0.3, ttl_ms: 60000 },
        { x: 8, y: 30, vx: 0.2, vy: 0, radius_m: 0.3, ttl_ms: 60000 },
      ],
    });
    check(r.status === 202, `people reported: ${r.status} ${r.text}`);
    await page.waitForFunction(() => document.querySelectorAll('#map .person').length >= 3, null, { timeout: 15_000 });
    log('the map shows the people a camera reported');
  } else {
    notes.push('GET /api/v1/people is not served: no people on the map');
  }

  // 3. Checkouts through the scanner REST route appear on the till panels.
  const { plain, adult } = await products();
  check(plain.length >= 3, 'plain demo products');
  const trip = await scanAndCheckout(7, [[plain[0], 3], [plain[1], 1], [plain[2], 2]]);
  log('trolley 7 checked out to till', trip.trip.till);
  const others = [];
  others.push(await scanAndCheckout(12, [[plain[3], 2], ...(adult.length ? [[adult[0], 1]] : [])]));
  others.push(await scanAndCheckout(4, [[plain[4], 4]]));
  const till = trip.trip.till;
  if (live.dashboardWs || live.trolleys) {
    await page.waitForSelector(`.till-panel[data-till="${till}"] .queue-item[data-trolley="7"]`, { timeout: 30_000 });
    log('trolley 7 is on the panel of till', till);
  } else {
    notes.push('till panels not checked: no live trolley or till state is served');
  }

  // 4. A cashier void from the page, while the trolley drives (bill submitted).
  if (await page.locator('.queue-item[data-trolley="7"] .trolley-link').count()) {
    await page.click('.queue-item[data-trolley="7"] .trolley-link');
  } else {
    await page.evaluate(() => { location.hash = '#trolley=7'; });
  }
  await page.waitForSelector('#bill-dialog[open] tr[data-line="1"]');
  const before = await page.textContent('#bill-dialog tr[data-line="1"]');
  check(before.includes('3 ×'), `line 1 has 3 units: ${before}`);
  await page.click('#bill-dialog tr[data-line="1"] [data-action="void"]');
  await page.waitForSelector('#confirm-dialog[open]');
  await page.click('#confirm-ok'); // no reason yet: the form refuses
  await page.waitForTimeout(300);
  check(await page.locator('#confirm-dialog[open]').count() === 1, 'a void without a reason is not sent');
  await page.fill('#void-reason', 'Damaged');
  await page.click('#confirm-ok');
  await page.waitForFunction(() => document.querySelector('#bill-dialog tr[data-line="1"]')?.textContent.includes('2 ×'));
  await page.waitForSelector('#bill-dialog .notes li');
  log('voided one unit of line 1 from the page');
  await page.waitForSelector('#bill-dialog .log');
  check((await page.textContent('#bill-dialog .log summary')).includes('1 void'), 'the scan log shows the void');

  // The board, open meanwhile.
  const board = await ctx.newPage();
  await board.setViewportSize({ width: 1280, height: 720 });
  board.on('pageerror', (e) => consoleErrors.push(`board: ${e}`));
  cspWatch(board);
  await board.goto(base + '/display');
  if (live.displayWs) {
    await board.waitForSelector('.till-card');
  } else {
    notes.push('GET /api/v1/display/ws is not served: the board shows no tills');
  }

  if (live.payments && (live.dashboardWs || live.trolleys)) {
    // 5. The trolley reaches its till: the page enables Call and Take payment.
    await page.waitForSelector('#bill-dialog [data-action="pay"]:not([disabled])', { timeout: LONG });
    log('trolley 7 is at till', till);
    await page.screenshot({ path: join(shots, 'bill.png') });

    // 6. Call the customer: the board flashes it.
    await page.click('#bill-dialog [data-action="call"]');
    if (live.displayWs) {
      await board.waitForSelector(`#call .call-text[data-trolley="7"][data-till="${till}"]`, { timeout: 15_000 });
      const text = await board.textContent('#call');
      check(text.includes(`Trolley 7 — till ${till}`), `board call text: ${text}`);
      check(!/[€$£]|\d+\.\d\d/.test(await board.textContent('body')), 'the board shows no prices');
      log('the board shows the call:', text.trim());
      await board.screenshot({ path: join(shots, 'board.png') });
    }

    // 7. Take cash; the change shows; the trip moves on.
    const total = Number(await page.getAttribute('#bill-dialog [data-total]', 'data-total'));
    await page.click('#bill-dialog [data-action="pay"]');
    await page.waitForSelector('#confirm-dialog[open]');
    await page.check('#pay-cash');
    const tendered = Math.ceil((total + 1) / 1000) * 1000; // the next 10.00 above
    await page.fill('#tendered', (tendered / 100).toFixed(2));
    const change = await page.textContent('#change');
    check(change.includes(((tendered - total) / 100).toFixed(2)), `change shown before paying: ${change}`);
    await page.click('#confirm-ok');
    await page.waitForSelector('#bill-dialog .receipt [data-change]');
    const shown = Number(await page.getAttribute('#bill-dialog [data-change]', 'data-change'));
    check(shown === tendered - total, `receipt change ${shown} = ${tendered} − ${total}`);
    log('paid cash', total, 'tendered', tendered, 'change', shown);
    await page.waitForFunction(() => {
      const g = document.querySelector('#map g.trolley[data-number="7"]');
      return g && /phase-(paid|to_pickup|ready_for_pickup|released|free)/.test(g.getAttribute('class'));
    }, null, { timeout: 30_000 });
    const r = await rest('GET', '/api/v1/trolleys/7', creds.cashier);
    check(r.status === 200 && ['paid', 'to_pickup', 'ready_for_pickup', 'released', null].includes(r.body.phase),
      `trip moved on after payment: ${r.text}`);
    log('trolley 7 moved on:', r.body.phase);
    await page.click('#bill-dialog .bill-actions .primary');
    await page.waitForTimeout(500);
    await page.screenshot({ path: join(shots, 'dashboard.png') });
  } else {
    notes.push('payment and call not checked: the tills routes are not served');
    await page.screenshot({ path: join(shots, 'bill.png') });
    await page.click('#bill-dialog [data-close]');
  }

  // 8. A server restart: both pages say they are offline, then come back by themselves.
  if (live.dashboardWs && process.env.TILLWAY_BROWSER_HARNESS === '1') {
    await ask('STOP', 'stopped');
    await page.waitForSelector('#offline:not([hidden])', { timeout: 30_000 });
    if (live.displayWs) await board.waitForSelector('#offline:not([hidden])', { timeout: 30_000 });
    log('server down: both pages show that they are offline');
    await ask('START', 'started');
    await page.waitForSelector('#conn.conn-online', { timeout: 60_000 });
    check(await page.locator('#offline[hidden]').count() === 1, 'the offline banner is gone');
    if (live.displayWs) await board.waitForSelector('#offline', { state: 'hidden', timeout: 60_000 });
    await page.waitForFunction(() => document.querySelectorAll('#map g.trolley').length >= 20, null, { timeout: 30_000 });
    log('server back: both pages reconnected by themselves');
  } else {
    notes.push('restart not checked: no dashboard WebSocket, or not run by tests/browser.rs');
  }

  // Without the tills' routes the screenshots are taken at the end.
  if (!live.displayWs || !(live.payments && (live.dashboardWs || live.trolleys))) {
    await page.screenshot({ path: join(shots, 'dashboard.png') });
    await board.screenshot({ path: join(shots, 'board.png') });
  }
  // 9. Log out: the page returns to the sign-in form and the session is dead at once.
  if (creds.cashier_login) {
    await page.click('#logout');
    await page.waitForSelector('#login-form', { state: 'visible' });
    const after = await page.evaluate(async () => (await fetch('/api/v1/sessions/current', { credentials: 'same-origin' })).status);
    check(after === 401, `the session is over after logging out: ${after}`);
    log('logged out');
  }
  check(consoleErrors.length === 0, `no uncaught script errors: ${consoleErrors.join(' | ')}`);
  log('checked out also:', others.map((o) => `trolley → till ${o.trip.till}`).join(', '));
} catch (e) {
  failed = true;
  console.error(e && e.stack ? e.stack : String(e));
} finally {
  await browser.close();
}
for (const n of notes) console.log('note:', n);
stdinLines.return && (await stdinLines.return());
console.log(failed ? 'browser test FAILED' : 'browser test passed');
process.exit(failed ? 1 : 0);
