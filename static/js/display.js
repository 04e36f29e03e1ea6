// The customer display board: who is at each till, who is next and about how long each waits,
// and calls that flash.
// No login, no prices, no names: the display WebSocket carries trolley numbers only.

import { liveSocket } from './socket.js';
import { el } from './format.js';

const CALL_MS = 12000; // how long a call stays up
const $ = (id) => document.getElementById(id);
let tills = [];
const calls = []; // {till, trolley, until}

function render() {
  const box = $('tills');
  if (!tills.length) {
    box.replaceChildren(el('p', { class: 'board-empty', text: 'Waiting for the store…' }));
    return;
  }
  box.replaceChildren(...tills.map((t) => {
    const called = calls.find((c) => c.till === t.id && c.until > Date.now());
    const next = t.queue.slice(0, 4);
    const wait = new Map((t.waits || []).map((w) => [w.trolley, w.minutes]));
    return el('section', { class: `till-card${t.open ? '' : ' closed'}${called ? ' calling' : ''}`, 'data-till': t.id },
      el('h2', { text: t.name || `Till ${t.id}` }),
      t.open ? null : el('p', { class: 'closed-note', text: 'Closed' }),
      el('p', { class: 'serving' },
        el('span', { class: 'label', text: 'Now at the till' }),
        t.serving != null
          ? el('span', { class: 'big-number', 'data-trolley': t.serving, text: `Trolley ${t.serving}` })
          : el('span', { class: 'free', text: t.open ? '—' : '' })),
      el('div', { class: 'next' },
        el('span', { class: 'label', text: 'Next' }),
        next.length
          ? el('ol', {}, next.map((n) => el('li', { 'data-trolley': n },
            el('span', { class: 'queue-number', text: String(n) }),
            wait.has(n) ? el('span', { class: 'queue-wait', 'data-minutes': wait.get(n), text: waitText(wait.get(n)) }) : null)))
          : el('span', { class: 'none', text: '—' })));
  }));
}

// An estimate, never a promise: "next" for the head of a free till, else "about N min".
function waitText(minutes) {
  return minutes <= 0 ? 'next' : `about ${minutes} min`;
}

function showCalls() {
  const live = calls.filter((c) => c.until > Date.now());
  calls.splice(0, calls.length, ...live);
  const banner = $('call');
  if (!live.length) {
    banner.hidden = true;
    banner.replaceChildren();
  } else {
    const c = live[live.length - 1];
    banner.hidden = false;
    // Restart the flash for every new call.
    banner.classList.remove('flash');
    void banner.offsetWidth;
    banner.classList.add('flash');
    banner.replaceChildren(el('span', { class: 'call-text', 'data-trolley': c.trolley, 'data-till': c.till,
      text: `Trolley ${c.trolley} — till ${c.till}` }));
  }
  render();
}

let ticker = null;
liveSocket('/api/v1/display/ws', {
  onMessage: (msg) => {
    if (msg.type === 'board') {
      tills = [...msg.tills].sort((a, b) => a.id - b.id);
      render();
    } else if (msg.type === 'call') {
      calls.push({ till: msg.till, trolley: msg.trolley, until: Date.now() + CALL_MS });
      showCalls();
      setTimeout(showCalls, CALL_MS + 50);
    }
  },
  onStatus: (s) => {
    const off = s.state === 'offline';
    $('offline').hidden = !off;
    document.body.classList.toggle('is-offline', off);
    $('board-status').textContent = s.state === 'online' ? '' : off ? 'Offline' : 'Connecting…';
    clearInterval(ticker);
    if (off) {
      const tick = () => {
        const left = Math.max(0, Math.ceil((s.retryAt - Date.now()) / 1000));
        $('offline-retry').textContent = left ? `(${left} s)` : '';
      };
      tick();
      ticker = setInterval(tick, 500);
    }
  },
});
render();
