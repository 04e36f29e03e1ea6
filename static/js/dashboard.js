// The cashier dashboard: sign-in, the live store map, a panel per till, alerts, and the bill of
// a trolley with its actions (call, void a line, take payment, receipt).
//
// Live data comes from the dashboard WebSocket (a snapshot, then events); the REST routes fill
// in what events do not carry (queue estimates, audits, bills) and keep the page useful while
// the socket is down. Every change arrives as an event, so all open dashboards agree.

import { api, ApiError, isNetworkError, newKey } from './api.js';
import { liveSocket } from './socket.js';
import { StoreMapView } from './map.js';
import { money, parseMoney, duration, phaseLabel, el } from './format.js';

const TILLS_REFRESH_MS = 5000;
const PEOPLE_REFRESH_MS = 1000;
const $ = (id) => document.getElementById(id);
const missingRoutes = new Set(); // REST routes this server does not serve (404/405)

const state = {
  me: null,
  mapView: null,
  mapVersion: null,
  currency: 'EUR',
  trolleys: new Map(),
  tills: new Map(),
  estimates: new Map(), // trolley → estimated_wait_ms (REST)
  bills: new Map(), // trolley → {state,total_minor,item_count}
  atTillSince: new Map(), // trolley → ms when first seen with its bill at the till (for text)
  atPickupSince: new Map(), // trolley → ms when seen arriving at the pickup bay (for text)
  billChangedAt: new Map(), // trolley → ms of its bill's last change seen (for `abandoned`'s text)
  audits: new Map(),
  auditLoading: new Set(),
  alerts: new Map(), // `${kind}:${trolley}` → { kind, trolley, since }: the server decides them
  called: new Map(), // trolley → ms of its last call
  selected: null,
  socket: null,
  wsStatus: null,
  poll: null,
  restOnline: true,
};

// ---------- connection status ----------

function setConn(kind, text) {
  const c = $('conn');
  c.className = `conn conn-${kind}`;
  c.textContent = text;
  $('offline').hidden = kind !== 'offline';
  document.body.classList.toggle('is-offline', kind === 'offline');
}

let retryTicker = null;
function showOffline(retryAt) {
  setConn('offline', 'Offline');
  clearInterval(retryTicker);
  const tick = () => {
    const s = Math.max(0, Math.ceil((retryAt - Date.now()) / 1000));
    $('offline-retry').textContent = s > 0 ? `Reconnecting in ${s} s…` : 'Reconnecting…';
  };
  tick();
  retryTicker = setInterval(tick, 500);
}

// ---------- sign-in ----------

async function boot() {
  try {
    state.me = await api('GET', '/api/v1/sessions/current');
  } catch (e) {
    if (isNetworkError(e)) {
      showOffline(Date.now() + 3000);
      setTimeout(boot, 3000);
      return;
    }
    if (e.status === 401) return showLogin();
    // A server without browser sessions: usable if this browser is otherwise authorised.
    try {
      await api('GET', '/api/v1/map');
      state.me = { username: 'cashier (token)', role: 'cashier' };
    } catch {
      return showLogin();
    }
  }
  startLive();
}

function showLogin(message) {
  stopLive();
  $('live-view').hidden = true;
  $('who').hidden = true;
  $('login-view').hidden = false;
  setConn('idle', 'Signed out');
  const err = $('login-error');
  err.hidden = !message;
  err.textContent = message || '';
  $('username').focus();
}

$('login-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const err = $('login-error');
  err.hidden = true;
  const button = ev.submitter || $('login-form').querySelector('button');
  button.disabled = true;
  try {
    state.me = await api('POST', '/api/v1/sessions', {
      username: $('username').value.trim(),
      password: $('password').value,
    });
    $('password').value = '';
    startLive();
  } catch (e) {
    err.hidden = false;
    if (isNetworkError(e)) err.textContent = 'The server cannot be reached. Try again in a moment.';
    else if (e.status === 401) err.textContent = 'Wrong user name or password.';
    else if (e.status === 429) err.textContent = 'Too many attempts. Wait a minute, then try again.';
    else err.textContent = e.message;
  } finally {
    button.disabled = false;
  }
});

$('logout').addEventListener('click', async () => {
  try {
    await api('DELETE', '/api/v1/sessions/current');
  } catch {
    // Signed out either way on this page.
  }
  state.me = null;
  showLogin();
});

// ---------- live store ----------

async function startLive() {
  $('login-view').hidden = true;
  $('live-view').hidden = false;
  $('who').hidden = false;
  $('who-name').textContent = state.me.username;
  if (!state.mapView) {
    state.mapView = new StoreMapView($('map'), openBill);
    $('zoom-in').addEventListener('click', () => state.mapView.zoom(1 / 1.3));
    $('zoom-out').addEventListener('click', () => state.mapView.zoom(1.3));
    $('zoom-reset').addEventListener('click', () => state.mapView.reset());
  }
  await loadMap();
  state.socket = liveSocket('/api/v1/dashboard/ws', {
    onMessage: onEvent,
    onStatus: (s) => {
      state.wsStatus = s;
      showStatus();
      if (s.state === 'offline') refreshRest();
    },
    onClose: (ev) => {
      if (ev.code === 4401) {
        showLogin('Your session has ended. Please sign in again.');
        return false;
      }
      return true;
    },
  });
  refreshRest();
  state.poll = setInterval(refreshRest, TILLS_REFRESH_MS);
  state.peoplePoll = setInterval(refreshPeople, PEOPLE_REFRESH_MS);
  openFromHash();
}

/** `#trolley=17` opens that trolley's bill (a link from elsewhere, or a bookmark). */
function openFromHash() {
  const m = location.hash.match(/^#trolley=(\d{1,6})$/);
  if (m && state.me) openBill(Number(m[1]));
}
window.addEventListener('hashchange', openFromHash);

function stopLive() {
  if (state.socket) state.socket.close();
  state.socket = null;
  clearInterval(state.poll);
  clearInterval(state.peoplePoll);
}

/** People on the floor, polled only while the dashboard socket is down (it pushes them). */
async function refreshPeople() {
  if (missingRoutes.has('people') || document.hidden || state.socket?.connected) return;
  try {
    state.mapView.setPeople(await api('GET', '/api/v1/people'));
  } catch (e) {
    if (e instanceof ApiError && (e.status === 404 || e.status === 405)) missingRoutes.add('people');
  }
}

async function loadMap() {
  try {
    const m = await api('GET', '/api/v1/map');
    state.mapVersion = m.version;
    state.mapView.setMap(m.map);
    for (const t of state.trolleys.values()) state.mapView.setTrolley(t);
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) return showLogin('Please sign in.');
    setTimeout(loadMap, 3000);
  }
}

/** REST view of trolleys and tills: estimates always, everything while the socket is down. */
async function refreshRest() {
  const socketUp = state.socket && state.socket.connected;
  // The health probe tells "offline" from "this route is not served" when nothing else runs.
  const jobs = [['health', api('GET', '/api/v1/health')]];
  if (!missingRoutes.has('tills')) {
    jobs.push(['tills', api('GET', '/api/v1/tills').then((tills) => {
      for (const t of tills) {
        for (const q of t.queue || []) state.estimates.set(q.trolley, q.estimated_wait_ms);
        if (!socketUp) state.tills.set(t.id, { ...t, queue: (t.queue || []).map((q) => q.trolley) });
      }
    })]);
  }
  if (!socketUp && !missingRoutes.has('trolleys')) {
    jobs.push(['trolleys', api('GET', '/api/v1/trolleys').then((list) => {
      for (const t of list) upsertTrolley(t);
    })]);
  }
  const results = await Promise.allSettled(jobs.map(([, job]) => job));
  let online = true;
  results.forEach((r, i) => {
    if (r.status === 'rejected') {
      if (isNetworkError(r.reason)) online = false;
      else if (r.reason.status === 404 || r.reason.status === 405) missingRoutes.add(jobs[i][0]);
      else if (r.reason.status === 401) showLogin('Your session has ended. Please sign in again.');
    }
  });
  state.restOnline = online;
  showStatus();
  scheduleRender();
}

/** Live (socket up), polling (socket down, REST answers), or offline (nothing answers). */
function showStatus() {
  const s = state.wsStatus || { state: 'connecting' };
  if (s.state === 'online') {
    clearInterval(retryTicker);
    setConn('online', 'Live');
  } else if (!state.restOnline) {
    showOffline(s.retryAt || Date.now() + TILLS_REFRESH_MS);
  } else if (s.state === 'offline') {
    clearInterval(retryTicker);
    setConn('polling', `Live feed reconnecting · updating every ${TILLS_REFRESH_MS / 1000} s`);
  } else {
    setConn('connecting', 'Connecting…');
  }
}

function upsertTrolley(t) {
  const prev = state.trolleys.get(t.number) || {};
  const next = { ...prev, ...t };
  state.trolleys.set(t.number, next);
  state.mapView.setTrolley(next);
  return next;
}

function onEvent(msg) {
  switch (msg.type) {
    case 'snapshot': {
      if (state.mapVersion != null && msg.map_version != null && msg.map_version !== state.mapVersion) loadMap();
      state.trolleys.clear();
      state.mapView.layers.trolleys.replaceChildren();
      state.mapView.layers.paths.replaceChildren();
      state.mapView.trolleys.clear();
      for (const t of msg.trolleys || []) upsertTrolley(t);
      // The server's list of active alerts replaces ours (a reload or a resync sees the same).
      state.alerts.clear();
      for (const a of msg.alerts || []) addAlert(a.kind, a.trolley, a.since_ms);
      state.tills.clear();
      for (const t of msg.tills || []) {
        state.tills.set(t.id, t);
        // A dashboard opened later gets no phase or queue event for a trolley already in line.
        for (const n of [...t.queue, t.serving].filter((x) => x != null)) ensureAudit(n);
      }
      for (const b of msg.bills || []) setBill(b);
      // Nobody until the next `people` message (the server sends one when someone is there).
      state.mapView.setPeople([]);
      break;
    }
    case 'waypoint': {
      const t = state.trolleys.get(msg.trolley);
      if (t) {
        t.pose = msg.pose;
        state.mapView.setTrolley(t);
      }
      return; // nothing else changes: no re-render
    }
    case 'path': {
      const t = state.trolleys.get(msg.trolley);
      if (t) t.path = msg.points;
      state.mapView.setPath(msg.trolley, msg.points);
      return;
    }
    case 'phase': {
      const before = state.trolleys.get(msg.trolley)?.phase;
      const t = upsertTrolley({
        number: msg.trolley, phase: msg.phase, till: msg.till,
        queue_position: msg.queue_position, slot: msg.slot,
      });
      if (t.phase === 'queued' || t.phase === 'to_queue' || t.phase === 'to_till' || t.phase === 'at_till') ensureAudit(t.number);
      // When alerts end, by the server's rules (api.yaml, AlertKind).
      if (t.phase !== before) {
        removeAlert('unreachable', t.number);
        removeAlert('help', t.number);
        removeAlert('stuck', t.number);
      }
      if (t.phase !== 'at_till') removeAlert('bill_long', t.number);
      if (t.phase !== 'ready_for_pickup') removeAlert('pickup_long', t.number);
      else if (before !== 'ready_for_pickup') state.atPickupSince.set(t.number, Date.now());
      if (state.selected === t.number) refreshBillDialog();
      break;
    }
    case 'queue':
      state.tills.set(msg.id, msg);
      for (const n of [...msg.queue, msg.serving].filter((x) => x != null)) ensureAudit(n);
      break;
    case 'alert':
      if (msg.kind === 'pose_recovered') removeAlert('stale_pose', msg.trolley);
      else if (msg.kind === 'unstuck') removeAlert('stuck', msg.trolley);
      else if (msg.kind === 'on_plan') removeAlert('off_plan', msg.trolley);
      else if (msg.kind === 'bill_long') addAlert('bill_long', msg.trolley, state.atTillSince.get(msg.trolley));
      else if (msg.kind === 'pickup_long') addAlert('pickup_long', msg.trolley, state.atPickupSince.get(msg.trolley));
      else if (msg.kind === 'abandoned') addAlert('abandoned', msg.trolley, state.billChangedAt.get(msg.trolley));
      else addAlert(msg.kind, msg.trolley);
      break;
    case 'call':
      state.called.set(msg.trolley, Date.now());
      setTimeout(scheduleRender, 8000);
      break;
    case 'map':
      loadMap();
      return;
    case 'bill':
      // Any committed change of its bill (a scan, a checkout, a return) ends `abandoned`.
      removeAlert('abandoned', msg.trolley);
      state.billChangedAt.set(msg.trolley, Date.now());
      setBill(msg);
      state.audits.delete(msg.trolley);
      if (inLine(msg.trolley)) ensureAudit(msg.trolley);
      if (state.selected === msg.trolley) refreshBillDialog();
      break;
    case 'people':
      state.mapView.setPeople(msg.people);
      return;
    default:
      return;
  }
  scheduleRender();
}

function setBill(b) {
  state.bills.set(b.trolley, b);
  if (b.state === 'at_till') {
    if (!state.atTillSince.has(b.trolley)) state.atTillSince.set(b.trolley, Date.now());
  } else {
    state.atTillSince.delete(b.trolley);
    removeAlert('bill_long', b.trolley);
  }
}

function inLine(n) {
  for (const t of state.tills.values()) if (t.serving === n || t.queue.includes(n)) return true;
  return false;
}

async function ensureAudit(n) {
  if (state.audits.has(n) || state.auditLoading.has(n)) return;
  state.auditLoading.add(n);
  try {
    state.audits.set(n, await api('GET', `/api/v1/trolleys/${n}/audit`));
    scheduleRender();
  } catch {
    // Shown as unknown; retried on the next change.
  } finally {
    state.auditLoading.delete(n);
  }
}

// ---------- alerts ----------

const ALERT_TEXT = {
  stale_pose: (n) => `Trolley ${n}: no position from its device — stopped`,
  unreachable: (n) => `Trolley ${n}: the planner cannot reach its goal`,
  stuck: (n) => `Trolley ${n}: no progress for 30 s — something stands in its way`,
  off_plan: (n) => `Trolley ${n}: its device is off the plan — slowed`,
  help: (n) => `Trolley ${n}: the customer asks for help`,
  bill_long: (n, since) => `Trolley ${n}: bill open at the till for ${duration(Date.now() - since)}`,
  pickup_long: (n, since) => `Trolley ${n}: waiting at the pickup bay for ${duration(Date.now() - since)}`,
  abandoned: (n, since) => `Trolley ${n}: no scan for ${duration(Date.now() - since)} — left in the store?`,
};

function addAlert(kind, trolley, since) {
  const key = `${kind}:${trolley}`;
  if (!state.alerts.has(key)) state.alerts.set(key, { kind, trolley, since: since ?? Date.now() });
  scheduleRender();
}

function removeAlert(kind, trolley) {
  if (state.alerts.delete(`${kind}:${trolley}`)) scheduleRender();
}

// The alerts' durations ("bill open at the till for 6 min") grow.
setInterval(() => {
  if (state.alerts.size) scheduleRender();
}, 15000);

// ---------- rendering ----------

let renderQueued = false;
function scheduleRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => {
    renderQueued = false;
    renderTills();
    renderAlerts();
  });
}

function auditFlag(n) {
  const a = state.audits.get(n);
  if (!a) return el('span', { class: 'flag flag-unknown', text: '…' });
  const why = (a.reasons || []).map((r) => r.detail).join('; ');
  if (a.decision === 'ready') return el('span', { class: 'flag flag-ready', title: 'Nothing to check', text: 'Ready' });
  if (a.decision === 'partial') return el('span', { class: 'flag flag-partial', title: why, text: `Check ${a.items}` });
  return el('span', { class: 'flag flag-age', title: why, text: `ID ${a.min_age}+${a.items ? ` · check ${a.items}` : ''}` });
}

function itemsOf(n) {
  const b = state.bills.get(n);
  if (b) return `${b.item_count} item${b.item_count === 1 ? '' : 's'}`;
  const t = state.trolleys.get(n);
  return t && t.lines ? `${t.lines} lines` : '';
}

function trolleyRow(n, label, extra) {
  const called = state.called.has(n) && Date.now() - state.called.get(n) < 8000;
  return el('li', { class: `queue-item${called ? ' called' : ''}`, 'data-trolley': n },
    el('button', { type: 'button', class: 'trolley-link', onclick: () => openBill(n) },
      el('span', { class: 'pos', text: label }),
      el('span', { class: 'num', text: `Trolley ${n}` })),
    el('span', { class: 'eta', text: extra }),
    el('span', { class: 'items', text: itemsOf(n) }),
    auditFlag(n));
}

function renderTills() {
  const box = $('tills');
  const tills = [...state.tills.values()].sort((a, b) => a.id - b.id);
  if (!tills.length) {
    box.replaceChildren(el('p', { class: 'empty', text: 'Waiting for the store…' }));
    return;
  }
  box.replaceChildren(...tills.map((t) => {
    const servingPhase = t.serving != null ? state.trolleys.get(t.serving)?.phase : null;
    const rows = [];
    if (t.serving != null) {
      rows.push(trolleyRow(t.serving, 'Till', servingPhase === 'at_till' ? 'at the till' : 'entering'));
    }
    t.queue.forEach((n, i) => {
      const est = state.estimates.get(n);
      rows.push(trolleyRow(n, `${i + 1}`, est != null ? `~${duration(est)}` : ''));
    });
    return el('article', { class: `till-panel${t.open ? '' : ' closed'}`, 'data-till': t.id },
      el('header', {},
        el('h3', { text: t.name || `Till ${t.id}` }),
        el('span', { class: `badge ${t.open ? 'open' : 'closed'}`, text: t.open ? 'open' : 'closed' }),
        el('span', { class: 'qlen', text: `${t.queue.length} waiting` })),
      rows.length
        ? el('ol', { class: 'queue' }, rows)
        : el('p', { class: 'empty', text: 'No trolley in this queue.' }));
  }));
}

function renderAlerts() {
  const list = $('alerts');
  const alerts = [...state.alerts.values()].sort((a, b) => a.since - b.since);
  $('alert-count').textContent = alerts.length ? String(alerts.length) : '';
  if (!alerts.length) {
    list.replaceChildren(el('li', { class: 'empty', text: 'No alerts.' }));
    return;
  }
  list.replaceChildren(...alerts.map((a) => el('li', { class: `alert alert-${a.kind}`, 'data-kind': a.kind },
    el('span', { text: ALERT_TEXT[a.kind] ? ALERT_TEXT[a.kind](a.trolley, a.since) : `Trolley ${a.trolley}: ${a.kind}` }),
    a.kind === 'abandoned'
      ? el('button', { type: 'button', class: 'quiet', 'data-action': 'return', onclick: () => openBill(a.trolley), text: 'Open · return' })
      : el('button', { type: 'button', class: 'quiet', onclick: () => openBill(a.trolley), text: 'Open' }))));
}

// ---------- the bill dialog ----------

async function openBill(n) {
  state.selected = n;
  state.mapView.highlight(n);
  const d = $('bill-dialog');
  $('bill-title').textContent = `Trolley ${n}`;
  $('bill-body').replaceChildren(el('p', { class: 'empty', text: 'Loading the bill…' }));
  $('bill-actions').replaceChildren();
  if (!d.open) d.showModal();
  await refreshBillDialog();
}

$('bill-dialog').addEventListener('close', () => {
  state.selected = null;
  state.mapView && state.mapView.highlight(null);
});
$('bill-dialog').querySelector('[data-close]').addEventListener('click', () => $('bill-dialog').close());

let billSeq = 0;
async function refreshBillDialog() {
  const n = state.selected;
  if (n == null) return;
  const seq = ++billSeq;
  const [bill, log, audit] = await Promise.allSettled([
    api('GET', `/api/v1/trolleys/${n}/bill`),
    api('GET', `/api/v1/trolleys/${n}/bill/log`),
    api('GET', `/api/v1/trolleys/${n}/audit`),
  ]);
  if (seq !== billSeq || state.selected !== n) return;
  if (bill.status === 'rejected') {
    $('bill-body').replaceChildren(el('p', { class: 'error', text: `The bill cannot be read: ${bill.reason.message}` }));
    return;
  }
  if (audit.status === 'fulfilled') state.audits.set(n, audit.value);
  renderBill(n, bill.value, log.status === 'fulfilled' ? log.value : null);
}

/** Who did a logged act, as the receipts name them (`domain::actor`). */
function actorName(a) {
  if (!a) return '';
  if (a.kind === 'cashier') return a.username;
  if (a.kind === 'device') return `${a.role} device ${a.device_id}`;
  if (a.kind === 'simulated') return 'simulated cashier';
  if (a.kind === 'simulated_shopper') return 'simulated shopper';
  if (a.kind === 'system') return 'system';
  return a.kind || '';
}

function lineAmount(l) {
  if (l.weight_g != null) return `${(l.weight_g / 1000).toFixed(3)} kg`;
  return `${l.quantity} ×`;
}

function linePrice(l, cur) {
  if (l.price_per_kg_minor != null) return `${money(l.price_per_kg_minor, cur)}/kg`;
  return money(l.unit_price_minor, cur);
}

function renderBill(n, bill, log) {
  state.currency = bill.currency || state.currency;
  const cur = state.currency;
  const t = state.trolleys.get(n) || {};
  const phase = $('bill-phase');
  phase.className = `pill phase-${t.phase || 'free'}`;
  phase.textContent = `${phaseLabel(t.phase)}${t.till ? ` · till ${t.till}` : ''}`;
  $('bill-audit').replaceChildren(auditFlag(n));
  const voidable = bill.state === 'submitted' || bill.state === 'at_till';

  const body = [];
  const a = state.audits.get(n);
  if (a && a.reasons && a.reasons.length) {
    body.push(el('ul', { class: 'reasons' }, a.reasons.map((r) => el('li', { text: r.detail }))));
  }
  if (!bill.lines.length) {
    body.push(el('p', { class: 'empty', text: bill.id == null ? 'Nothing scanned on this trolley.' : 'The bill has no lines.' }));
  } else {
    body.push(el('table', { class: 'lines' },
      el('thead', {}, el('tr', {},
        el('th', { text: '#' }), el('th', { text: 'Item' }), el('th', { class: 'num', text: 'Amount' }),
        el('th', { class: 'num', text: 'Price' }), el('th', { class: 'num', text: 'Total' }), el('th', {}))),
      el('tbody', {}, bill.lines.map((l) => el('tr', { 'data-line': l.line },
        el('td', { text: l.line }),
        el('td', {}, l.name, l.min_age ? el('span', { class: 'age', text: ` ${l.min_age}+` }) : null),
        el('td', { class: 'num', text: lineAmount(l) }),
        el('td', { class: 'num', text: linePrice(l, cur) }),
        el('td', { class: 'num', text: money(l.line_total_minor, cur) }),
        el('td', {}, voidable
          ? el('button', { type: 'button', class: 'quiet small', 'data-action': 'void', onclick: () => voidLine(n, l), text: 'Void' })
          : null))))));
  }
  if (bill.notes && bill.notes.length) {
    body.push(el('h4', { text: 'Cashier notes' }),
      el('ul', { class: 'notes' }, bill.notes.map((x) => el('li', {
        text: `${x.action === 'cashier_void' ? `Voided one from line ${x.line}` : 'Reopened'}: ${x.reason}` }))));
  }
  if (log) {
    const voids = log.entries.filter((e) => e.type === 'void' || e.type === 'cashier_void').length;
    body.push(el('details', { class: 'log', open: voids > 0 },
      el('summary', { text: `Scan log: ${log.entries.length} entries, ${voids} void${voids === 1 ? '' : 's'}` }),
      el('table', { class: 'log-table' }, el('tbody', {}, log.entries.map((e) => el('tr', { class: `log-${e.type}` },
        el('td', { text: e.seq + 1 }),
        el('td', { text: e.type.replace('_', ' ') }),
        el('td', { text: e.name || e.code || (e.line != null ? `line ${e.line}` : '') }),
        el('td', { class: 'num', text: e.quantity != null ? `${e.quantity} ×` : e.weight_g != null ? `${e.weight_g} g` : '' }),
        el('td', { text: e.reason || '' }),
        el('td', { class: 'actor', text: actorName(e.actor) })))))));
  }
  body.push(el('table', { class: 'vat' },
    el('thead', {}, el('tr', {}, el('th', { text: 'VAT' }), el('th', { class: 'num', text: 'Net' }),
      el('th', { class: 'num', text: 'VAT' }), el('th', { class: 'num', text: 'Gross' }))),
    el('tbody', {}, bill.vat.map((g) => el('tr', {},
      el('td', { text: `${(g.vat_rate_bp / 100).toFixed(g.vat_rate_bp % 100 ? 1 : 0)} %` }),
      el('td', { class: 'num', text: money(g.net_minor, cur) }),
      el('td', { class: 'num', text: money(g.vat_minor, cur) }),
      el('td', { class: 'num', text: money(g.gross_minor, cur) }))))));
  body.push(el('p', { class: 'total' }, el('span', { text: `Total · ${bill.item_count} items` }),
    el('strong', { 'data-total': bill.total_minor, text: money(bill.total_minor, cur) })));
  $('bill-body').replaceChildren(...body);

  const atTill = t.phase === 'at_till' || bill.state === 'at_till';
  const actions = [];
  actions.push(el('button', {
    type: 'button', 'data-action': 'call', disabled: !(t.till && atTill), onclick: () => callCustomer(n, t.till),
    text: 'Call customer',
  }));
  const checking = bill.state === 'submitted' || bill.state === 'at_till';
  if (a && checking) actions.push(...auditActions(n, a, bill));
  const ageOk = !a || a.payable !== false;
  actions.push(el('button', {
    type: 'button', class: 'primary', 'data-action': 'pay', disabled: !(bill.state === 'at_till' && t.till != null && ageOk),
    onclick: () => takePayment(n, t.till, bill), text: `Take payment · ${money(bill.total_minor, cur)}`,
  }));
  if (a && checking && !ageOk) {
    actions.push(el('span', {
      class: 'hint',
      text: a.age_check && a.age_check.outcome === 'refused'
        ? 'Sale refused: void the age-limited lines to take payment.'
        : `Check the customer's ID (${a.min_age}+) before payment.`,
    }));
  }
  if (t.phase === 'to_queue' || t.phase === 'queued') {
    actions.push(el('button', {
      type: 'button', 'data-action': 'cancel-checkout', onclick: () => cancelCheckout(n), text: 'Cancel checkout',
    }));
  }
  if (returnable(t, bill)) {
    actions.push(el('button', {
      type: 'button', 'data-action': 'return', onclick: () => returnTrolley(n, bill), text: 'Return to bay',
    }));
  }
  if (!atTill) actions.push(el('span', { class: 'hint', text: 'Payment opens when the trolley is at the till.' }));
  $('bill-actions').replaceChildren(...actions);
}

/**
 * What the cashier checks at the till: the ID for an age limit (payment waits for an `ok`),
 * the item count for a partial audit. Each is recorded by `POST …/audit/confirm`, with the
 * cashier as its actor; once recorded it shows as done.
 */
function auditActions(n, a, bill) {
  const out = [];
  const needsAge = (a.min_age || 0) > 0;
  if (needsAge) {
    const done = a.age_check;
    if (done && done.outcome === 'ok' && done.min_age >= a.min_age) {
      out.push(el('span', { class: 'flag flag-ready', 'data-check': 'age', text: `ID ${done.min_age}+ checked` }));
    } else if (done && done.outcome === 'refused') {
      out.push(el('span', { class: 'flag flag-age', 'data-check': 'age', text: 'Sale refused' }));
    } else {
      out.push(el('button', { type: 'button', 'data-action': 'confirm-age', onclick: () => confirmAge(n, a), text: `Check ID ${a.min_age}+` }));
    }
  }
  if ((a.items || 0) > 0 && !a.count_check) {
    out.push(el('button', { type: 'button', 'data-action': 'confirm-count', onclick: () => confirmCount(n, a, bill), text: `Count ${a.items} items` }));
  } else if (a.count_check) {
    out.push(el('span', {
      class: `flag ${a.count_check.outcome === 'ok' ? 'flag-ready' : 'flag-partial'}`, 'data-check': 'count',
      text: a.count_check.outcome === 'ok' ? 'Count checked' : 'Count did not match',
    }));
  }
  return out;
}

function confirmAge(n, a) {
  const seen = el('input', { type: 'checkbox', id: 'id-seen' });
  const ok = el('input', { type: 'radio', name: 'age-outcome', value: 'ok', id: 'age-ok', checked: true });
  const refused = el('input', { type: 'radio', name: 'age-outcome', value: 'refused', id: 'age-refused' });
  confirmAction({
    title: `ID check, trolley ${n}`,
    body: [
      el('p', { text: `The bill has items for customers aged ${a.min_age} or over. The document and the date of birth are not recorded.` }),
      el('label', {}, seen, ' I have seen the customer\'s ID'),
      el('div', { class: 'methods' },
        el('label', {}, ok, ` Old enough (${a.min_age}+)`),
        el('label', {}, refused, ' Refuse the age-limited items')),
    ],
    okText: 'Record the check',
    onOk: async () => {
      const outcome = refused.checked ? 'refused' : 'ok';
      if (outcome === 'ok' && !seen.checked) throw new Error('Tick that you have seen an ID, or refuse the sale.');
      await api('POST', `/api/v1/trolleys/${n}/audit/confirm`, { check: 'age_check', id_seen: seen.checked, outcome });
      await refreshBillDialog();
    },
  });
}

function confirmCount(n, a, bill) {
  const counted = el('input', { type: 'number', id: 'items-counted', min: 1, max: bill.item_count, value: a.items, step: 1 });
  const ok = el('input', { type: 'radio', name: 'count-outcome', value: 'ok', id: 'count-ok', checked: true });
  const off = el('input', { type: 'radio', name: 'count-outcome', value: 'mismatch', id: 'count-mismatch' });
  confirmAction({
    title: `Count check, trolley ${n}`,
    body: [
      el('p', { text: `Count ${a.items} of the bill's ${bill.item_count} items against the bill.` }),
      el('label', {}, 'Items counted ', counted),
      el('div', { class: 'methods' },
        el('label', {}, ok, ' They match the bill'),
        el('label', {}, off, ' They do not (correct the bill with voids and scans)')),
    ],
    okText: 'Record the count',
    onOk: async () => {
      const k = Math.trunc(+counted.value || 0);
      if (k < 1 || k > bill.item_count) throw new Error(`Enter a count from 1 to ${bill.item_count}.`);
      await api('POST', `/api/v1/trolleys/${n}/audit/confirm`, { check: 'partial', items_counted: k, outcome: off.checked ? 'mismatch' : 'ok' });
      await refreshBillDialog();
    },
  });
}

/**
 * The server returns a trolley that is shopping (its open bill closed as abandoned), free, or
 * done with its trip; mid-checkout or paid it is 409, so the button is not offered then.
 */
function returnable(t, bill) {
  const phase = t.phase || null;
  if (bill.state === 'submitted' || bill.state === 'at_till' || bill.state === 'paid') return phase === 'released';
  return phase == null || phase === 'shopping' || phase === 'released';
}

function cancelCheckout(n) {
  confirmAction({
    title: `Cancel the checkout of trolley ${n}?`,
    body: [el('p', { text: 'The trolley leaves its queue, the ones behind it move up, and its bill opens again. It drives back to where checkout was pressed.' })],
    okText: 'Cancel checkout',
    onOk: async () => {
      await api('POST', `/api/v1/trolleys/${n}/checkout/cancel`);
      flash(`Trolley ${n}: checkout cancelled.`);
      await refreshBillDialog();
    },
  });
}

function returnTrolley(n, bill) {
  const open = bill.state === 'open' && bill.lines.length;
  confirmAction({
    title: `Return trolley ${n} to the bay?`,
    body: [el('p', {
      text: open
        ? `Its open bill (${bill.item_count} items, ${money(bill.total_minor, bill.currency || state.currency)}) is closed as abandoned: kept in the log, never paid. The trolley then drives itself to the trolley bay.`
        : 'The trolley drives itself to the trolley bay.',
    })],
    okText: 'Return to bay',
    onOk: async () => {
      await api('POST', `/api/v1/trolleys/${n}/return`);
      removeAlert('abandoned', n);
      flash(`Trolley ${n} is on its way to the bay.`);
      await refreshBillDialog();
    },
  });
}

async function callCustomer(n, till) {
  try {
    await api('POST', `/api/v1/tills/${till}/call`);
    state.called.set(n, Date.now());
    flash(`Trolley ${n} called to till ${till}.`);
  } catch (e) {
    flash(e.status === 409 ? 'Nobody is at this till to call.' : `Could not call: ${e.message}`, true);
  }
}

function flash(text, bad) {
  const p = el('p', { class: `flash${bad ? ' bad' : ''}`, role: 'status', text });
  $('bill-actions').append(p);
  setTimeout(() => p.remove(), 5000);
}

// ---------- confirmations ----------

function confirmAction({ title, body, okText, onOk }) {
  const d = $('confirm-dialog');
  $('confirm-title').textContent = title;
  $('confirm-body').replaceChildren(...body);
  $('confirm-ok').textContent = okText;
  $('confirm-error').hidden = true;
  const form = $('confirm-form');
  const ok = $('confirm-ok');
  const submit = async (ev) => {
    ev.preventDefault();
    ok.disabled = true;
    try {
      await onOk();
      cleanup();
      d.close();
    } catch (e) {
      $('confirm-error').hidden = false;
      $('confirm-error').textContent = e.message;
    } finally {
      ok.disabled = false;
    }
  };
  const cancel = () => { cleanup(); d.close(); };
  const cleanup = () => {
    form.removeEventListener('submit', submit);
    $('confirm-cancel').removeEventListener('click', cancel);
  };
  form.addEventListener('submit', submit);
  $('confirm-cancel').addEventListener('click', cancel);
  d.addEventListener('close', cleanup, { once: true });
  d.showModal();
  const first = d.querySelector('input, textarea');
  (first || ok).focus();
}

function voidLine(n, line) {
  const key = newKey('dash-void'); // one key per intended void: a retry voids once
  const reason = el('input', { id: 'void-reason', required: true, maxlength: 500, autocomplete: 'off' });
  const quick = ['Damaged', 'Scanned twice', 'Customer does not want it'].map((r) =>
    el('button', { type: 'button', class: 'quiet small', onclick: () => { reason.value = r; }, text: r }));
  confirmAction({
    title: `Void one “${line.name}”?`,
    body: [
      el('p', { text: `Trolley ${n}, line ${line.line}: takes ${line.weight_g != null ? 'the weighed item' : 'one unit'} off the bill.` }),
      el('label', {}, 'Reason ', reason),
      el('div', { class: 'quick' }, quick),
    ],
    okText: 'Void line',
    onOk: async () => {
      if (!reason.value.trim()) throw new Error('A reason is required.');
      await api('POST', `/api/v1/trolleys/${n}/bill/cashier-voids`, { scan_id: key, line: line.line, reason: reason.value.trim() });
      await refreshBillDialog();
    },
  });
}

function takePayment(n, till, bill) {
  const cur = bill.currency || state.currency;
  const paymentId = newKey('dash-pay'); // the till's idempotency key: never charged twice
  const total = bill.total_minor;
  const card = el('input', { type: 'radio', name: 'method', value: 'card', id: 'pay-card', checked: true });
  const cash = el('input', { type: 'radio', name: 'method', value: 'cash', id: 'pay-cash' });
  const tendered = el('input', { id: 'tendered', inputmode: 'decimal', autocomplete: 'off', placeholder: money(total, cur) });
  const change = el('output', { id: 'change', class: 'change' });
  const cashBox = el('div', { class: 'cash-box', hidden: true }, el('label', {}, 'Tendered ', tendered), change);
  const ok = () => $('confirm-ok');
  const update = () => {
    cashBox.hidden = !cash.checked;
    if (cash.checked) {
      const t = parseMoney(tendered.value, cur);
      change.textContent = t == null ? 'Enter the amount given.' : t < total ? `Short by ${money(total - t, cur)}` : `Change ${money(t - total, cur)}`;
      ok().textContent = `Take ${money(total, cur)} in cash`;
    } else {
      ok().textContent = `Take ${money(total, cur)} by card`;
    }
  };
  for (const i of [card, cash, tendered]) i.addEventListener('input', update);
  confirmAction({
    title: `Payment, trolley ${n}`,
    body: [
      el('p', { class: 'total' }, el('span', { text: 'To pay' }), el('strong', { text: money(total, cur) })),
      el('div', { class: 'methods' }, el('label', {}, card, ' Card'), el('label', {}, cash, ' Cash')),
      cashBox,
    ],
    okText: `Take ${money(total, cur)} by card`,
    onOk: async () => {
      const body = { trolley: n, method: cash.checked ? 'cash' : 'card', amount_minor: total, payment_id: paymentId };
      if (cash.checked) {
        const t = parseMoney(tendered.value, cur);
        if (t == null) throw new Error('Enter the amount the customer gave.');
        if (t < total) throw new Error(`That is ${money(total - t, cur)} short.`);
        body.tendered_minor = t;
      }
      const paid = await api('POST', `/api/v1/tills/${till}/payments`, body);
      showReceipt(n, bill, paid);
    },
  });
  update();
}

async function showReceipt(n, bill, paid) {
  let receipt = bill;
  if (paid.bill_id != null) {
    try {
      receipt = await api('GET', `/api/v1/bills/${paid.bill_id}`);
    } catch {
      // The bill we showed is the one paid.
    }
  }
  state.selected = null; // the trolley's next bill is another one: stop following it
  const cur = receipt.currency || state.currency;
  $('bill-title').textContent = `Receipt · trolley ${n}`;
  $('bill-audit').replaceChildren();
  $('bill-body').replaceChildren(el('div', { class: 'receipt', 'data-bill': paid.bill_id ?? '' },
    el('p', { class: 'receipt-head', text: 'tillway demo store' }),
    el('table', { class: 'lines' }, el('tbody', {}, receipt.lines.map((l) => el('tr', {},
      el('td', { text: l.name }), el('td', { class: 'num', text: lineAmount(l) }),
      el('td', { class: 'num', text: money(l.line_total_minor, cur) }))))),
    el('table', { class: 'vat' }, el('tbody', {}, receipt.vat.map((g) => el('tr', {},
      el('td', { text: `VAT ${(g.vat_rate_bp / 100).toFixed(g.vat_rate_bp % 100 ? 1 : 0)} %` }),
      el('td', { class: 'num', text: money(g.vat_minor, cur) }),
      el('td', { class: 'num', text: `of ${money(g.gross_minor, cur)}` }))))),
    el('p', { class: 'total' }, el('span', { text: 'Paid' }), el('strong', { text: money(paid.amount_minor, cur) })),
    el('p', { class: 'paid-by', text: `By ${paid.method}${paid.tendered_minor != null ? ` · given ${money(paid.tendered_minor, cur)}` : ''}` }),
    paid.change_minor != null ? el('p', { class: 'change big', 'data-change': paid.change_minor, text: `Change ${money(paid.change_minor, cur)}` }) : null,
    el('p', { class: 'small', text: `Payment ${paid.payment_id}` }),
    el('p', { class: 'small receipt-number', 'data-receipt-number': paid.receipt_number ?? '', text: `Receipt no. ${paid.receipt_number ?? '–'}` })));
  $('bill-actions').replaceChildren(
    el('button', { type: 'button', 'data-action': 'print-receipt', disabled: paid.bill_id == null, onclick: () => printReceipt(paid.bill_id), text: 'Print receipt' }),
    el('button', { type: 'button', class: 'primary', onclick: () => $('bill-dialog').close(), text: 'Done' }));
}

// ---------- the printed receipt ----------

/**
 * Opens the server's HTML receipt of a paid bill (an 80 mm roll page with its own Print
 * button) in a window of its own; the session cookie goes along, the page asks for text/html.
 * Not printed at once: the cashier prints from that window (its button or Ctrl+P).
 */
function printReceipt(billId) {
  const w = window.open(`/api/v1/bills/${billId}/receipt`, `receipt-${billId}`);
  if (!w) flash('The browser blocked the receipt window: allow pop-ups for this page.', true);
}

boot();

// ---------- the day's report ----------

/**
 * Today, `YYYY-MM-DD`, in the store's time zone once a report has named it (the server reads
 * the day there), in the browser's until then.
 */
function todayIso(zone) {
  try {
    // en-CA writes dates as YYYY-MM-DD.
    return new Intl.DateTimeFormat('en-CA', { timeZone: zone, year: 'numeric', month: '2-digit', day: '2-digit' })
      .format(new Date());
  } catch {
    return new Intl.DateTimeFormat('en-CA', { year: 'numeric', month: '2-digit', day: '2-digit' }).format(new Date());
  }
}

function table(head, rows) {
  return el('table', { class: 'report-table' },
    el('thead', {}, el('tr', {}, head.map((h) => el('th', { text: h })))),
    el('tbody', {}, rows.map((r) => el('tr', {}, r.map((c, i) => el(i ? 'td' : 'th', { text: String(c) }))))));
}

function renderReport(r) {
  const m = (v) => money(v, state.currency);
  const tillName = (t) => (t == null ? 'not recorded' : `Till ${t}`);
  const rate = (bp) => `${(bp / 100).toFixed(bp % 100 ? 1 : 0)} %`;
  const receipts = r.first_receipt == null ? 'none' : `${r.first_receipt} – ${r.last_receipt}`;
  $('report-body').replaceChildren(
    el('p', { class: 'report-summary', 'data-net': r.totals.net_minor },
      el('strong', { text: `Net ${m(r.totals.net_minor)}` }),
      ` — sales ${m(r.totals.sales_minor)}, refunds ${m(r.totals.refunds_minor)}; ${r.date} (${r.time_zone})`),
    el('h3', { text: 'Tills' }),
    r.tills.length
      ? table(['Till', 'Method', 'Sales', 'Refunds', 'Net'],
        r.tills.map((t) => [tillName(t.till), t.method, m(t.sales_minor), m(t.refunds_minor), m(t.net_minor)]))
      : el('p', { class: 'empty', text: 'No sales or refunds this day.' }),
    el('h3', { text: 'VAT' }),
    table(['Rate', 'Net', 'VAT', 'Gross'], r.vat.map((v) => [rate(v.vat_rate_bp), m(v.net_minor), m(v.vat_minor), m(v.gross_minor)])),
    el('h3', { text: 'Cashiers' }),
    table(['Cashier', 'Bills', 'Refunds', 'Net'], r.cashiers.map((c) => [c.cashier, c.bills, c.refunds, m(c.net_minor)])),
    el('h3', { text: 'Counts' }),
    table(['', ''], [
      ['Bills paid', r.bills], ['Items', r.items], ['Customer voids', r.voids],
      ['Cashier voids', r.cashier_voids], ['Refunds', r.refunds], ['Abandoned bills', r.abandoned],
      ['Receipts', receipts]]));
}

async function showReport(date, isToday = false) {
  $('report-body').replaceChildren(el('p', { class: 'empty', text: 'Loading…' }));
  $('report-csv').disabled = true;
  try {
    let r = await api('GET', `/api/v1/reports/day?date=${encodeURIComponent(date)}`);
    state.storeZone = r.time_zone;
    // "Today" was the browser's; the store's may be another day.
    const storeToday = todayIso(r.time_zone);
    if (isToday && storeToday !== date) {
      $('report-date').value = storeToday;
      r = await api('GET', `/api/v1/reports/day?date=${encodeURIComponent(storeToday)}`);
    }
    renderReport(r);
    $('report-csv').disabled = false;
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) return showLogin('Please sign in.');
    $('report-body').replaceChildren(el('p', { class: 'error', role: 'alert', text: `No report: ${e.message}` }));
  }
}

/** The same report as CSV, downloaded (the route answers CSV to `Accept: text/csv`). */
async function downloadReportCsv(date) {
  try {
    const res = await fetch(`/api/v1/reports/day?date=${encodeURIComponent(date)}`,
      { credentials: 'same-origin', headers: { Accept: 'text/csv' } });
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    const url = URL.createObjectURL(await res.blob());
    const a = el('a', { href: url, download: `tillway-day-${date}.csv` });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10_000);
  } catch (e) {
    flash(`The CSV could not be downloaded: ${e.message}`, true);
  }
}

$('open-report').addEventListener('click', () => {
  const first = !$('report-date').value;
  if (first) $('report-date').value = todayIso(state.storeZone);
  $('report-dialog').showModal();
  showReport($('report-date').value, first);
});
$('report-form').addEventListener('submit', (e) => {
  e.preventDefault();
  showReport($('report-date').value);
});
$('report-csv').addEventListener('click', () => downloadReportCsv($('report-date').value));
$('report-dialog').querySelector('[data-close]').addEventListener('click', () => $('report-dialog').close());


// ---------- refunds ----------

/**
 * Money back on a paid bill: the cashier finds it by the bill number on its receipt, picks the
 * units each line gives back (never more than remain: the server decides, in one transaction),
 * a reason and a method. One `refund_id` per opened form, so a retry refunds once.
 */
async function findRefundBill(id) {
  const body = $('refund-body');
  body.replaceChildren(el('p', { class: 'empty', text: 'Loading…' }));
  try {
    const [bill, refunds] = await Promise.all([
      api('GET', `/api/v1/bills/${id}`),
      api('GET', `/api/v1/bills/${id}/refunds`),
    ]);
    renderRefundForm(id, bill, refunds);
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) return showLogin('Please sign in.');
    const text = e instanceof ApiError && e.status === 404 ? `There is no bill ${id}.` : `The bill cannot be read: ${e.message}`;
    body.replaceChildren(el('p', { class: 'error', role: 'alert', text }));
  }
}

/** Units of each line already given back over `refunds`. */
function refundedUnits(refunds) {
  const done = new Map();
  for (const r of refunds) for (const l of r.lines) done.set(l.line, (done.get(l.line) || 0) + l.quantity);
  return done;
}

function renderRefundForm(id, bill, refunds) {
  const cur = bill.currency || state.currency;
  const body = $('refund-body');
  if (bill.state !== 'paid' || !bill.payment) {
    body.replaceChildren(el('p', { class: 'error', role: 'alert', text: `Bill ${id} is not paid (${bill.state}): nothing to refund.` }));
    return;
  }
  const done = refundedUnits(refunds);
  const inputs = [];
  const rows = bill.lines.map((l) => {
    const sold = l.weight_g != null ? 1 : l.quantity;
    const left = sold - (done.get(l.line) || 0);
    const input = el('input', {
      type: 'number', min: 0, max: left, value: 0, step: 1, class: 'qty', 'data-line': l.line,
      disabled: left <= 0, 'aria-label': `Units of line ${l.line} to give back`,
    });
    inputs.push(input);
    return el('tr', { 'data-line': l.line },
      el('td', { text: l.line }),
      el('td', { text: l.name }),
      el('td', { class: 'num', text: lineAmount(l) }),
      el('td', { class: 'num', text: money(l.line_total_minor, cur) }),
      el('td', { class: 'num', text: left > 0 ? `${left} left` : 'refunded' }),
      el('td', { class: 'num' }, input));
  });
  const reason = el('input', { id: 'refund-reason', required: true, maxlength: 500, autocomplete: 'off' });
  const quick = ['Damaged', 'Out of date', 'Charged twice', 'Customer changed their mind'].map((r) =>
    el('button', { type: 'button', class: 'quiet small', onclick: () => { reason.value = r; }, text: r }));
  const method = el('select', { id: 'refund-method' },
    ...['card', 'cash'].map((m) => el('option', { value: m, selected: m === bill.payment.method, text: m === 'card' ? 'Card' : 'Cash' })));
  const error = el('p', { class: 'error', role: 'alert', hidden: true });
  const submit = el('button', { type: 'submit', class: 'primary', id: 'refund-submit', text: 'Give money back' });
  const refundId = newKey('dash-refund');
  const form = el('form', { class: 'refund-form' },
    el('table', { class: 'lines' },
      el('thead', {}, el('tr', {}, el('th', { text: '#' }), el('th', { text: 'Item' }), el('th', { class: 'num', text: 'Sold' }),
        el('th', { class: 'num', text: 'Total' }), el('th', { class: 'num', text: 'Left' }), el('th', { class: 'num', text: 'Give back' }))),
      el('tbody', {}, rows)),
    el('label', {}, 'Reason ', reason),
    el('div', { class: 'quick' }, quick),
    el('label', {}, 'Paid back by ', method),
    error,
    el('div', { class: 'confirm-buttons' }, submit));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    error.hidden = true;
    const lines = inputs.map((i) => ({ line: +i.dataset.line, quantity: Math.trunc(+i.value || 0) }))
      .filter((l) => l.quantity > 0);
    const fail = (text) => { error.hidden = false; error.textContent = text; };
    if (!lines.length) return fail('Pick at least one unit to give back.');
    if (!reason.value.trim()) return fail('A reason is required.');
    submit.disabled = true;
    try {
      const refund = await api('POST', `/api/v1/bills/${id}/refunds`,
        { refund_id: refundId, lines, reason: reason.value.trim(), method: method.value });
      renderRefundDone(refund, cur);
    } catch (e) {
      if (e instanceof ApiError && e.status === 401) return showLogin('Please sign in.');
      fail(e.message);
    } finally {
      submit.disabled = false;
    }
  });
  const before = refunds.length
    ? el('p', { class: 'small', text: `Refunded before: ${refunds.map((r) => `${money(r.amount_minor, cur)} (receipt ${r.receipt_number})`).join(', ')}` })
    : null;
  body.replaceChildren(...[
    el('p', {}, el('strong', { text: `Bill ${id}` }),
      ` — paid ${money(bill.payment.amount_minor, cur)} by ${bill.payment.method}${bill.payment.till ? ` at till ${bill.payment.till}` : ''}`),
    before, form].filter(Boolean));
}

function renderRefundDone(refund, cur) {
  $('refund-body').replaceChildren(el('div', { class: 'refund-done', 'data-refund': refund.refund_id, 'data-amount': refund.amount_minor },
    el('p', { class: 'total' }, el('span', { text: `Give back by ${refund.method}` }), el('strong', { text: money(refund.amount_minor, cur) })),
    el('ul', {}, refund.lines.map((l) => el('li', { text: `${l.quantity} × ${l.name}: ${money(l.amount_minor, cur)}` }))),
    el('p', { class: 'small', text: `Refund receipt no. ${refund.receipt_number}, for sale receipt no. ${refund.sale_receipt_number}` }),
    el('div', { class: 'confirm-buttons' },
      el('button', {
        type: 'button', 'data-action': 'print-refund',
        onclick: () => {
          const w = window.open(`/api/v1/refunds/${encodeURIComponent(refund.refund_id)}/receipt`, `refund-${refund.refund_id}`);
          if (!w) flash('The browser blocked the receipt window: allow pop-ups for this page.', true);
        },
        text: 'Print refund receipt',
      }),
      el('button', { type: 'button', class: 'primary', onclick: () => $('refund-dialog').close(), text: 'Done' }))));
}

$('open-refund').addEventListener('click', () => {
  $('refund-dialog').showModal();
  $('refund-bill').focus();
});
$('refund-find').addEventListener('submit', (e) => {
  e.preventDefault();
  const id = $('refund-bill').value.trim();
  if (/^[0-9]+$/.test(id)) findRefundBill(id);
});
$('refund-dialog').querySelector('[data-close]').addEventListener('click', () => $('refund-dialog').close());
