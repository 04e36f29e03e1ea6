// REST calls of the dashboard: same-origin, the session cookie only (never a token in JS).
// Errors come back as application/problem+json; ApiError carries its status and detail.

export class ApiError extends Error {
  constructor(status, detail, body) {
    super(detail || `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

/** True when the failure was the network (server down, offline), not an HTTP answer. */
export function isNetworkError(e) {
  return !(e instanceof ApiError);
}

export async function api(method, path, body) {
  const init = {
    method,
    credentials: 'same-origin',
    headers: { Accept: 'application/json' },
  };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const type = res.headers.get('content-type') || '';
  const data = type.includes('json') ? await res.json().catch(() => null) : null;
  if (!res.ok) {
    const detail = data && (data.detail || data.title);
    throw new ApiError(res.status, detail, data);
  }
  return data;
}

/** A scanner-style idempotency key (1–64 printable ASCII), made once per intended action. */
export function newKey(prefix) {
  const rand = (crypto.randomUUID && crypto.randomUUID()) ||
    Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, '0')).join('');
  return `${prefix}-${rand}`.slice(0, 64);
}
