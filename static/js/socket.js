// A WebSocket that comes back by itself: exponential backoff with jitter (1 s doubling to
// 15 s), and a status callback for the offline banner. JSON text frames in, objects out.

const MIN_DELAY_MS = 1000;
const MAX_DELAY_MS = 15000;

export function liveSocket(path, { onMessage, onStatus, onClose }) {
  let ws = null;
  let delay = MIN_DELAY_MS;
  let timer = null;
  let stopped = false;

  const url = () => {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    return `${proto}//${location.host}${path}`;
  };

  function connect() {
    if (stopped) return;
    onStatus({ state: 'connecting' });
    ws = new WebSocket(url());
    ws.addEventListener('open', () => {
      delay = MIN_DELAY_MS;
      onStatus({ state: 'online' });
    });
    ws.addEventListener('message', (ev) => {
      let msg;
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return;
      }
      onMessage(msg);
    });
    ws.addEventListener('close', (ev) => {
      ws = null;
      if (onClose && onClose(ev) === false) {
        stopped = true;
      }
      if (stopped) {
        onStatus({ state: 'stopped', code: ev.code });
        return;
      }
      const wait = Math.round(delay * (0.8 + Math.random() * 0.4));
      delay = Math.min(delay * 2, MAX_DELAY_MS);
      onStatus({ state: 'offline', retryAt: Date.now() + wait, code: ev.code });
      timer = setTimeout(connect, wait);
    });
  }

  connect();
  return {
    close() {
      stopped = true;
      clearTimeout(timer);
      if (ws) ws.close();
    },
    /** Reconnect now (e.g. after a login), resetting the backoff. */
    retryNow() {
      clearTimeout(timer);
      delay = MIN_DELAY_MS;
      if (!ws) connect();
    },
    get connected() {
      return ws !== null && ws.readyState === WebSocket.OPEN;
    },
  };
}
