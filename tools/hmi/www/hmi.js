// bincell HMI page: one section per cell, filled from cell-hmi's event stream (/api/stream).
// Controls go to /api/control as POST with the session's CSRF token. Nothing is loaded from
// anywhere but this server.
'use strict';

const hmi = {
  csrf: '',
  cells: [],          // per cell: {root, seen_seq, view_version, cloud_version, state_at, time_in_state}
  latencies: [],      // ms from the HMI's receipt of a message to this page's DOM showing it
  updates: 0,
  lastRx: [],
};
window.hmi = hmi;

function el(root, cls) { return root.querySelector('.' + cls); }
function text(root, cls, value) { const e = el(root, cls); if (e.textContent !== String(value)) e.textContent = value; }
function fmt(x, digits) { return (typeof x === 'number' && isFinite(x)) ? x.toFixed(digits) : '–'; }

function makeCell(i, name) {
  const t = document.getElementById('cell-template').content.firstElementChild.cloneNode(true);
  t.dataset.cell = i;
  el(t, 'name').textContent = name;
  for (const b of t.querySelectorAll('button[data-command]')) b.addEventListener('click', () => control(i, b.dataset.command));
  document.getElementById('cells').appendChild(t);
  return { root: t, seen_seq: 0, view_version: -1, cloud_version: -1, state_at: 0, time_in_state: 0 };
}

async function control(i, command) {
  const c = hmi.cells[i];
  text(c.root, 'control-result', command + '…');
  try {
    const r = await fetch('/api/control', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', 'X-CSRF-Token': hmi.csrf },
      body: JSON.stringify({ cell: i, command: command }),
    });
    const j = await r.json();
    text(c.root, 'control-result', r.ok ? command + ': ' + JSON.stringify(j.answer) : command + ' refused: ' + (j.error || r.status));
  } catch (e) {
    text(c.root, 'control-result', command + ' failed: ' + e);
  }
}

function bars(canvas, values, labels) {
  const g = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height;
  g.clearRect(0, 0, w, h);
  const max = Math.max(1, ...values);
  const bw = w / values.length;
  g.fillStyle = '#58a6ff';
  values.forEach((v, k) => {
    const bh = v > 0 ? Math.max(2, (h - 16) * Math.log1p(v) / Math.log1p(max)) : 0;
    g.fillRect(k * bw + 1, h - 14 - bh, bw - 2, bh);
  });
  g.fillStyle = '#9aa4ad';
  g.font = '9px sans-serif';
  labels.forEach((s, k) => { if (s) g.fillText(s, k * bw + 1, h - 3); });
}

function line(canvas, values) {
  const g = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height;
  g.clearRect(0, 0, w, h);
  g.fillStyle = '#9aa4ad';
  g.font = '10px sans-serif';
  if (values.length < 1) { g.fillText('no picks yet', 8, 16); return; }
  const max = Math.max(...values) * 1.1, min = 0;
  g.strokeStyle = '#3fb950';
  g.beginPath();
  values.forEach((v, k) => {
    const x = values.length > 1 ? 30 + (w - 36) * k / (values.length - 1) : w / 2;
    const y = h - 14 - (h - 24) * (v - min) / (max - min);
    if (k === 0) g.moveTo(x, y); else g.lineTo(x, y);
  });
  g.stroke();
  g.fillStyle = '#3fb950';
  values.forEach((v, k) => {
    const x = values.length > 1 ? 30 + (w - 36) * k / (values.length - 1) : w / 2;
    g.fillRect(x - 1.5, h - 14 - (h - 24) * (v - min) / (max - min) - 1.5, 3, 3);
  });
  g.fillStyle = '#9aa4ad';
  g.fillText(max.toFixed(1) + ' s', 2, 12);
  g.fillText('0', 2, h - 14);
  g.fillText('pick →', w - 40, h - 2);
}

function rows(tbody, list, cells) {
  tbody.replaceChildren(...list.map((r) => {
    const tr = document.createElement('tr');
    for (const [v, cls] of cells(r)) {
      const td = document.createElement('td');
      td.textContent = v;
      if (cls) td.className = cls;
      tr.appendChild(td);
    }
    return tr;
  }));
}

function apply(c, p) {
  const r = c.root;
  const st = el(r, 'state');
  if (st.textContent !== p.state) { st.textContent = p.state; st.className = 'state badge ' + p.state; }
  c.state_at = performance.now();
  c.time_in_state = p.time_in_state_s;
  text(r, 'why', p.why ? (p.previous ? p.previous + ' → ' + p.state + ': ' : '') + p.why : '');
  text(r, 'picked', p.picked + (p.objects > 0 ? ' / ' + p.objects : ''));
  text(r, 'pph', p.picks_per_hour > 0 ? p.picks_per_hour.toFixed(0) : '–');
  text(r, 'first-attempt', p.picks_seen > 0 ? p.first_attempt_success + ' of ' + p.picks_seen + ' (' + (100 * p.first_attempt_rate).toFixed(0) + ' %)' : '–');
  text(r, 'failed', p.failed_picks);
  text(r, 'silent', p.silent_s < 0 ? 'nothing received yet' : p.silent_s > 5 ? 'silent for ' + p.silent_s.toFixed(0) + ' s' : 'live');
  if (p.rsi) {
    const link = el(r, 'rsi-link');
    const up = p.rsi.link_up ? 'up' : 'down';
    if (link.textContent !== up) { link.textContent = up; link.className = 'rsi-link badge ' + up; }
    text(r, 'rsi-answered', p.rsi.answered + ' of ' + p.rsi.packets);
    text(r, 'rsi-late', p.rsi.late);
    text(r, 'rsi-p99', p.rsi.p99_reply_us > 0 ? '≤ ' + p.rsi.p99_reply_us + ' µs' : '–');
    bars(el(r, 'rsi-hist'), p.rsi.hist_last_minute, p.rsi.hist_last_minute.map((_, k) => (k % 3 === 0 ? String(2 ** k) : '')));
  }
  for (const t of p.transitions) {
    if (t.seq <= c.seen_seq) continue;
    const li = document.createElement('li');
    li.dataset.seq = t.seq;
    li.dataset.state = t.state;
    li.textContent = new Date(t.wall_ms).toLocaleTimeString() + '  ' + t.state + (t.why ? ' (' + t.why + ')' : '');
    el(r, 'transitions').appendChild(li);
    c.seen_seq = t.seq;
  }
  const ol = el(r, 'transitions');
  ol.scrollTop = ol.scrollHeight;
  const ev = el(r, 'events');
  ev.replaceChildren(...p.events.slice().reverse().map((e) => {
    const li = document.createElement('li');
    li.className = e.level;
    li.textContent = e.level + ': ' + e.text;
    return li;
  }));
  rows(el(r, 'detections').tBodies[0], p.detections.map((d, k) => ({ ...d, k })),
    (d) => [[d.k], [d.kind], [fmt(d.radius_mm, 1)], [d.graspable ? 'yes' : (d.refusal || 'no'), d.graspable ? '' : 'no']]);
  rows(el(r, 'picks').tBodies[0], p.last_picks.slice().reverse(),
    (q) => [[q.n], [q.success ? 'picked' : 'failed', q.success ? '' : 'no'], [q.kind], [q.attempts], [fmt(q.pick_s, 1)]]);
  line(el(r, 'cycle'), p.cycle_s);
  if (p.has_view && p.view_version !== c.view_version) {
    c.view_version = p.view_version;
    el(r, 'camera').src = '/api/picture?which=camera&cell=' + r.dataset.cell + '&v=' + p.view_version;
  }
  if (p.has_cloud && p.cloud_version !== c.cloud_version) {
    c.cloud_version = p.cloud_version;
    el(r, 'top').src = '/api/picture?which=top&cell=' + r.dataset.cell + '&v=' + p.cloud_version;
  }
}

function onMessage(ev) {
  const m = JSON.parse(ev.data);
  m.cells.forEach((p, i) => {
    if (!hmi.cells[i]) hmi.cells[i] = makeCell(i, p.name);
    apply(hmi.cells[i], p);
  });
  // After the DOM has the update: how long since the HMI received the newest message of a cell.
  const now = Date.now();
  m.cells.forEach((p, i) => {
    if (p.rx_wall_ms > 0 && p.rx_wall_ms !== hmi.lastRx[i]) {
      hmi.lastRx[i] = p.rx_wall_ms;
      hmi.latencies.push(now - p.rx_wall_ms);
      if (hmi.latencies.length > 5000) hmi.latencies.shift();
    }
  });
  hmi.updates++;
  document.body.dataset.updates = hmi.updates;
}

function tick() {
  for (const c of hmi.cells) {
    if (!c) continue;
    const s = c.time_in_state + (performance.now() - c.state_at) / 1000;
    text(c.root, 'time-in-state', 'for ' + (s < 120 ? s.toFixed(0) + ' s' : (s / 60).toFixed(0) + ' min'));
  }
}

async function main() {
  const s = await (await fetch('/api/session')).json();
  hmi.csrf = s.csrf;
  s.cells.forEach((name, i) => { hmi.cells[i] = makeCell(i, name); });
  const link = document.getElementById('link');
  const es = new EventSource('/api/stream');
  es.onopen = () => { link.textContent = 'live'; link.className = 'badge up'; };
  es.onerror = () => { link.textContent = 'reconnecting…'; link.className = 'badge down'; };
  es.onmessage = onMessage;
  setInterval(tick, 500);
}

main();
