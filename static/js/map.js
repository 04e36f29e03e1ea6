// The live store map in SVG, drawn from GET /api/v1/map: fixtures, tills with their queue
// lanes, places, trolleys (number, phase colour, heading), each moving trolley's path ahead,
// and people. Pan by dragging (mouse or one finger), zoom with the wheel, a pinch or the
// buttons. Store frame: x east, y north, metres; SVG y grows down, so y is flipped once here
// (sy = ymax − y).

const NS = 'http://www.w3.org/2000/svg';
const MOVING = new Set(['to_queue', 'queued', 'to_till', 'to_pickup', 'released', 'returning']);
const FAR_PX_PER_M = 16; // below this a trolley's number (0.54 m type) is under 9 px

function svg(tag, attrs = {}, text) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v != null) e.setAttribute(k, v);
  if (text != null) e.textContent = text;
  return e;
}

/** Distance from (x, y) to the segment a–b [m]. */
function segmentDistance(x, y, a, b) {
  const dx = b[0] - a[0];
  const dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const k = len2 > 0 ? Math.max(0, Math.min(1, ((x - a[0]) * dx + (y - a[1]) * dy) / len2)) : 0;
  return Math.hypot(x - (a[0] + k * dx), y - (a[1] + k * dy));
}

export class StoreMapView {
  constructor(container, onPick) {
    this.container = container;
    this.onPick = onPick;
    this.trolleys = new Map(); // number → { g, path }
    this.root = svg('svg', { class: 'store-map', role: 'img', 'aria-label': 'Store map' });
    container.replaceChildren(this.root);
    this.layers = {};
    // Labels last: on top of the trolleys parked around them, always readable.
    for (const name of ['floor', 'fixtures', 'places', 'paths', 'people', 'trolleys', 'labels']) {
      this.layers[name] = svg('g', { class: `layer-${name}` });
      this.root.append(this.layers[name]);
    }
    this.installPanZoom();
    // Also when the map first gets its size (it is drawn while the page is still hidden).
    new ResizeObserver(() => this.applyView()).observe(this.root);
  }

  p(x, y) {
    return [x, this.ymax - y];
  }

  points(list) {
    return list.map(([x, y]) => this.p(x, y).map((v) => v.toFixed(2)).join(',')).join(' ');
  }

  setMap(map) {
    this.map = map;
    const [[x0, y0], [x1, y1]] = map.bounds;
    this.ymax = y1;
    this.home = [x0 - 1, 0 - 1, x1 - x0 + 2, y1 - y0 + 2];
    this.view = [...this.home];
    this.applyView();
    const { floor, fixtures, places, labels } = this.layers;
    floor.replaceChildren(svg('rect', {
      class: 'floor', x: x0, y: this.ymax - y1, width: x1 - x0, height: y1 - y0, rx: 0.4,
    }));
    fixtures.replaceChildren();
    for (const f of map.fixtures) {
      const cls = `fixture fixture-${f.kind}`;
      if (f.polygon) fixtures.append(svg('polygon', { class: cls, points: this.points(f.polygon) }));
      else if (f.circle || f.center) {
        const c = f.circle ? f.circle.center : f.center;
        const r = f.circle ? f.circle.radius : f.radius;
        const [cx, cy] = this.p(c[0], c[1]);
        fixtures.append(svg('circle', { class: cls, cx, cy, r }));
      }
    }
    places.replaceChildren();
    labels.replaceChildren();
    for (const [i, t] of map.tills.entries()) {
      if (t.queue_slots.length) {
        places.append(svg('polyline', { class: 'lane', points: this.points([t.stop, ...t.queue_slots]) }));
        for (const s of t.queue_slots) {
          const [cx, cy] = this.p(s[0], s[1]);
          places.append(svg('circle', { class: 'slot', cx, cy, r: 0.18 }));
        }
      }
      const [sx, sy] = this.p(t.stop[0], t.stop[1]);
      places.append(svg('rect', { class: 'till-stop', x: sx - 0.5, y: sy - 0.5, width: 1, height: 1, rx: 0.2 }));
      labels.append(svg('text', { class: 'map-label', x: sx, y: sy - 1.1, 'data-till': i + 1 }, t.name));
    }
    const names = { pickup_bay: 'Pickup', trolley_bay: 'Trolley bay', rest_area: 'Rest area' };
    for (const pl of map.places) {
      const [cx, cy] = this.p(pl.center[0], pl.center[1]);
      places.append(svg('circle', { class: `place place-${pl.kind}`, cx, cy, r: pl.radius_m }));
      labels.append(svg('text', { class: 'map-label', x: cx, y: cy + 0.3, 'data-place': pl.kind }, names[pl.kind] || pl.id));
    }
  }

  /** Draws or moves trolley `t` (a TrolleyView-like object). */
  setTrolley(t) {
    let entry = this.trolleys.get(t.number);
    if (!entry) {
      const g = svg('g', { class: 'trolley', 'data-number': t.number, tabindex: 0, role: 'button',
        'aria-label': `Trolley ${t.number}` });
      g.append(svg('circle', { class: 'body', r: 0.48 }));
      g.append(svg('line', { class: 'heading', x1: 0, y1: 0, x2: 0.75, y2: 0 }));
      g.append(svg('text', { class: 'number', y: 0.19 }, String(t.number)));
      g.addEventListener('click', () => this.onPick(t.number));
      g.addEventListener('keydown', (e) => { if (e.key === 'Enter') this.onPick(t.number); });
      const path = svg('polyline', { class: 'path', 'data-number': t.number });
      this.layers.paths.append(path);
      this.layers.trolleys.append(g);
      entry = { g, path, pathPoints: [] };
      this.trolleys.set(t.number, entry);
    }
    const pose = t.pose || { x: 0, y: 0, heading_rad: 0 };
    entry.pose = pose;
    const [x, y] = this.p(pose.x, pose.y);
    const deg = (-(pose.heading_rad || 0) * 180) / Math.PI;
    entry.g.setAttribute('transform', `translate(${x.toFixed(2)} ${y.toFixed(2)})`);
    entry.g.querySelector('.heading').setAttribute('transform', `rotate(${deg.toFixed(1)})`);
    entry.g.setAttribute('class', `trolley phase-${t.phase || 'free'}${t.stopped ? ' stopped' : ''}`);
    if (t.path) entry.pathPoints = t.path;
    this.drawPath(entry, t);
  }

  setPath(number, points) {
    const entry = this.trolleys.get(number);
    if (!entry) return;
    entry.pathPoints = points || [];
    this.drawPath(entry, null);
  }

  drawPath(entry, t) {
    const phase = t ? t.phase : entry.g.getAttribute('class').match(/phase-(\S+)/)?.[1];
    const pts = entry.pathPoints;
    if (!pts.length || !MOVING.has(phase)) {
      entry.path.setAttribute('points', '');
      return;
    }
    // Only the path ahead: from the trolley to the end of the route segment nearest to it.
    const pose = entry.pose || { x: pts[0][0], y: pts[0][1] };
    let best = 0;
    let bestD = Infinity;
    for (let i = 0; i + 1 < pts.length; i++) {
      const d = segmentDistance(pose.x, pose.y, pts[i], pts[i + 1]);
      if (d < bestD) { bestD = d; best = i; }
    }
    const ahead = pts.length > 1 ? pts.slice(best + 1) : pts;
    entry.path.setAttribute('points', this.points([[pose.x, pose.y], ...ahead]));
  }

  setPeople(people) {
    const layer = this.layers.people;
    layer.replaceChildren();
    for (const pr of people || []) {
      const x = pr.x ?? pr[0]?.[0] ?? pr.position?.[0];
      const y = pr.y ?? pr[0]?.[1] ?? pr.position?.[1];
      if (x == null || y == null) continue;
      const [cx, cy] = this.p(x, y);
      layer.append(svg('circle', { class: 'person', cx, cy, r: pr.radius_m || 0.3 }));
    }
  }

  highlight(number) {
    for (const [n, e] of this.trolleys) e.g.classList.toggle('selected', n === number);
  }

  // ---- pan and zoom (viewBox) ----
  applyView() {
    if (!this.view) return;
    this.root.setAttribute('viewBox', this.view.map((v) => v.toFixed(3)).join(' '));
    // Far out (the whole store on a small screen) a trolley is a few pixels wide and the free
    // ones parked side by side at the bay run together over its label: draw those smaller and
    // without their unreadable numbers; zoom in to read them.
    const r = this.root.getBoundingClientRect();
    const pxPerM = Math.min(r.width / this.view[2], r.height / this.view[3]);
    this.root.classList.toggle('far', pxPerM > 0 && pxPerM < FAR_PX_PER_M);
  }

  zoom(factor, cx, cy) {
    const [x, y, w, h] = this.view;
    const nw = Math.min(Math.max(w * factor, 6), this.home[2] * 2);
    const k = nw / w;
    const px = cx ?? x + w / 2;
    const py = cy ?? y + h / 2;
    this.view = [px - (px - x) * k, py - (py - y) * k, w * k, h * k];
    this.applyView();
  }

  reset() {
    this.view = [...this.home];
    this.applyView();
  }

  toStore(clientX, clientY) {
    const r = this.root.getBoundingClientRect();
    const [x, y, w, h] = this.view;
    // preserveAspectRatio xMidYMid meet: one scale, centred.
    const s = Math.min(r.width / w, r.height / h);
    const ox = (r.width - w * s) / 2;
    const oy = (r.height - h * s) / 2;
    return [x + (clientX - r.left - ox) / s, y + (clientY - r.top - oy) / s, s];
  }

  installPanZoom() {
    this.root.addEventListener('wheel', (e) => {
      e.preventDefault();
      const [px, py] = this.toStore(e.clientX, e.clientY);
      this.zoom(e.deltaY > 0 ? 1.15 : 1 / 1.15, px, py);
    }, { passive: false });
    // One pointer pans; two (a pinch on a tablet) zoom about their midpoint and pan with it.
    // Each gesture restarts from the current view whenever a finger is added or lifted.
    const pointers = new Map(); // pointerId → { x, y } [client px]
    let gesture = null;
    const restart = () => {
      const pts = [...pointers.values()];
      if (pts.length === 1) {
        const [p] = pts;
        gesture = { kind: 'pan', x: p.x, y: p.y, view: [...this.view], s: this.toStore(p.x, p.y)[2] };
      } else if (pts.length >= 2) {
        const [a, b] = pts;
        const mx = (a.x + b.x) / 2;
        const my = (a.y + b.y) / 2;
        gesture = { kind: 'pinch', d: Math.hypot(a.x - b.x, a.y - b.y), mid: this.toStore(mx, my), view: [...this.view] };
      } else {
        gesture = null;
      }
      this.root.classList.toggle('panning', gesture != null);
    };
    this.root.addEventListener('pointerdown', (e) => {
      if (e.target.closest('.trolley')) return;
      pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      this.root.setPointerCapture(e.pointerId);
      restart();
    });
    this.root.addEventListener('pointermove', (e) => {
      if (!pointers.has(e.pointerId) || !gesture) return;
      pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      const g = gesture;
      if (g.kind === 'pan') {
        const dx = (e.clientX - g.x) / g.s;
        const dy = (e.clientY - g.y) / g.s;
        this.view = [g.view[0] - dx, g.view[1] - dy, g.view[2], g.view[3]];
        this.applyView();
        return;
      }
      const [a, b] = [...pointers.values()];
      const d = Math.hypot(a.x - b.x, a.y - b.y);
      this.view = [...g.view];
      this.zoom(g.d / Math.max(d, 1), g.mid[0], g.mid[1]);
      // Keep the store point that was under the fingers' midpoint under it.
      const [sx, sy] = this.toStore((a.x + b.x) / 2, (a.y + b.y) / 2);
      this.view[0] += g.mid[0] - sx;
      this.view[1] += g.mid[1] - sy;
      this.applyView();
    });
    const end = (e) => {
      if (pointers.delete(e.pointerId)) restart();
    };
    this.root.addEventListener('pointerup', end);
    this.root.addEventListener('pointercancel', end);
  }
}
