// The one client of the REST API (/api/v1): every request of the page goes through here.
// The service asks for no credentials (no auth headers); same origin, JSON both ways.

export const API = "/api/v1";

export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.detail ? body.detail : `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

// the status too: POST /studies answers 202 for a new study, 200 for the stored one
export async function request(path, opts = {}) {
  const r = await fetch(API + path, {
    headers: { "content-type": "application/json", accept: "application/json" },
    ...opts,
  });
  if (r.status === 204) return { status: 204, body: null };
  const body = await r.json().catch(() => null);
  if (!r.ok) throw new ApiError(r.status, body);
  return { status: r.status, body };
}

export async function api(path, opts = {}) {
  return (await request(path, opts)).body;
}

// a run's server-sent events (GET /runs/{id}/events), e.g. "?tail=1"
export const events = (runId, query = "") => new EventSource(`${API}/runs/${runId}/events${query}`);
