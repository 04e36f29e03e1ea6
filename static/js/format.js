// Money and time for people. Money stays integer minor units until shown.

const EXPONENTS = { JPY: 0, KRW: 0, ISK: 0, BHD: 3, KWD: 3, JOD: 3, OMR: 3, TND: 3 };

export function money(minor, currency = 'EUR') {
  const exp = EXPONENTS[currency] ?? 2;
  const neg = minor < 0;
  const abs = Math.abs(minor);
  const unit = 10 ** exp;
  const whole = Math.floor(abs / unit);
  const frac = exp ? '.' + String(abs % unit).padStart(exp, '0') : '';
  return `${neg ? '−' : ''}${whole.toLocaleString('en')}${frac} ${currency}`;
}

/** Parses "12.50" / "12,5" into minor units; null when it is not an amount. */
export function parseMoney(text, currency = 'EUR') {
  const exp = EXPONENTS[currency] ?? 2;
  const t = String(text).trim().replace(',', '.');
  if (!/^\d{1,9}(\.\d*)?$/.test(t)) return null;
  const [w, f = ''] = t.split('.');
  if (f.length > exp) return null;
  return Number(w) * 10 ** exp + Number((f + '0'.repeat(exp)).slice(0, exp) || 0);
}

export function duration(ms) {
  if (ms == null) return '—';
  const s = Math.round(ms / 1000);
  if (s < 60) return `${s} s`;
  const m = Math.round(s / 60);
  return `${m} min`;
}

export const PHASES = {
  shopping: 'shopping',
  to_queue: 'driving to queue',
  queued: 'queued',
  to_till: 'entering till',
  at_till: 'at till',
  paid: 'paid',
  to_pickup: 'to pickup',
  ready_for_pickup: 'ready for pickup',
  released: 'released',
  // Issue 13: back to the trolley bay; both are free for the next customer.
  returning: 'returning to bay',
  parked: 'parked',
};

export function phaseLabel(p) {
  return p ? PHASES[p] || p : 'free';
}

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v == null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c == null || c === false) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}
