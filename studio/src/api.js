// Calls to the studio's server: every request carries the session's token.
const token = new URLSearchParams(window.location.search).get('token') || '';

async function reply(response) {
  const body = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
  if (!response.ok) throw new Error(body.error || `HTTP ${response.status}`);
  return body;
}

export async function get(path, params = {}) {
  const query = new URLSearchParams(params).toString();
  const response = await fetch(query ? `${path}?${query}` : path, {
    headers: { 'X-Studio-Token': token },
  });
  return reply(response);
}

export async function post(path, body) {
  const response = await fetch(path, {
    method: 'POST',
    headers: { 'X-Studio-Token': token, 'Content-Type': 'application/json' },
    body: JSON.stringify(body),
  });
  return reply(response);
}

export function fileUrl(path) {
  return `/api/file?${new URLSearchParams({ path, token })}`;
}

// A run over the WebSocket: onmessage gets each progress message, the promise the last one.
export function run(request, onmessage) {
  const scheme = window.location.protocol === 'https:' ? 'wss' : 'ws';
  const socket = new WebSocket(`${scheme}://${window.location.host}/ws/run?token=${encodeURIComponent(token)}`);
  const finished = new Promise((resolve) => {
    let last = null;
    socket.onopen = () => socket.send(JSON.stringify(request));
    socket.onmessage = (event) => {
      const message = JSON.parse(event.data);
      if (message.type === 'done' || message.type === 'failed') last = message;
      else onmessage(message);
    };
    socket.onclose = () => resolve(last || { type: 'failed', message: 'the connection closed', result: null });
  });
  return { finished, stop: () => socket.readyState === 1 && socket.send('stop') };
}
