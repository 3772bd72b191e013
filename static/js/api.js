// The REST API (/api, described at /api/openapi.json). Errors become exceptions carrying the
// server's message and its per-line details, so views can show them in place.

export class ApiError extends Error {
  constructor(status, message, details) {
    super(message);
    this.status = status;
    this.details = details || [];
  }
}

// Signing in sets an HttpOnly session cookie (POST /api/session), which the browser sends
// with every request, event stream and report link: no token is kept where scripts read it.
export async function api(path, { method = "GET", json, body, contentType } = {}) {
  const headers = {};
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(json);
  } else if (contentType) {
    headers["Content-Type"] = contentType;
  }
  let res;
  try {
    res = await fetch(path, { method, headers, body });
  } catch (e) {
    throw new ApiError(0, `the server did not answer (${e.message})`);
  }
  const text = await res.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch (_) {
    data = null;
  }
  if (!res.ok) {
    const msg = data?.error || text || res.statusText;
    const hint =
      res.status === 401 && !path.startsWith("/api/session") ? " (sign in at the top right)" : "";
    throw new ApiError(res.status, msg + hint, data?.details);
  }
  return data;
}

// Follows a job's Server-Sent Events until it ends; `onUpdate(job)` on every event.
export function followJob(id, onUpdate) {
  return new Promise((resolve) => {
    const es = new EventSource(`/api/jobs/${id}/events`);
    const handle = (ev, end) => {
      try {
        const job = JSON.parse(ev.data);
        onUpdate(job);
        if (end || ["done", "failed", "cancelled"].includes(job.status)) {
          es.close();
          resolve(job);
        }
      } catch (_) {
        /* keep-alive comments carry no JSON */
      }
    };
    es.addEventListener("progress", (ev) => handle(ev, false));
    es.addEventListener("end", (ev) => handle(ev, true));
    es.onerror = async () => {
      es.close();
      // The stream broke (server restart, proxy): fall back to one read of the job.
      try {
        const job = await api(`/api/jobs/${id}`);
        onUpdate(job);
        resolve(job);
      } catch (_) {
        resolve(null);
      }
    };
  });
}
