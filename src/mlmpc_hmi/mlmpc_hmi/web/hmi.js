// The operator screen: polls /api/state and draws it with plotly.js (served from the
// plotly Python package by the screen's own server; nothing comes from the internet).
// A logged-in operator sends phase commands: POSTs that carry the session's CSRF token.
'use strict';

const PLOT_OPTS = {displaylogo: false, responsive: true};
const LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'};
let cfg = null;
let selected = null;
const drawn = {};

function changed(part, data, draw) {
  const key = JSON.stringify(data);
  if (drawn[part] !== key) { drawn[part] = key; draw(); }
}

function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function fmt(v, digits) {
  return (v === null || v === undefined) ? '–' : Number(v).toPrecision(digits || 6);
}

function boundLines(x0, x1) {
  const line = {dash: 'dot', color: '#9ca3af', width: 1};
  return [
    {x: [x0, x1], y: [cfg.u_min, cfg.u_min], mode: 'lines', name: 'u_min', line, yaxis: 'y2', hoverinfo: 'skip'},
    {x: [x0, x1], y: [cfg.u_max, cfg.u_max], mode: 'lines', name: 'u_max', line, yaxis: 'y2', hoverinfo: 'skip'},
  ];
}

function trackingLayout(title) {
  return {
    margin: {l: 55, r: 55, t: title ? 30 : 10, b: 40}, title: title ? {text: title, font: {size: 13}} : undefined,
    xaxis: {title: {text: 't [min]'}, range: [0, cfg.t[cfg.t.length - 1]]},
    yaxis: {title: {text: cfg.y_label}},
    yaxis2: {title: {text: cfg.u_label}, overlaying: 'y', side: 'right', tickmode: 'auto', showgrid: false,
             range: [cfg.u_min - 0.05 * (cfg.u_max - cfg.u_min), cfg.u_max + 0.05 * (cfg.u_max - cfg.u_min)]},
    legend: {orientation: 'h', y: 1.12}, uirevision: 'keep',
  };
}

function drawTrend(s) {
  const tr = s.trend, dt = cfg.dt;
  const xy = tr.k.map(k => k * dt);
  // u_applied at sample k is the input held over [t_(k-1), t_k): a step from t_(k-1)
  const xu = [], yu = [];
  tr.k.forEach((k, i) => { if (k >= 1 && tr.u[i] !== null) { xu.push((k - 1) * dt); yu.push(tr.u[i]); } });
  if (xu.length) { xu.push(xu[xu.length - 1] + dt); yu.push(yu[yu.length - 1]); }
  const t = cfg.t;
  const data = [
    {x: xy, y: tr.y, mode: 'lines', name: 'T (measured)', line: {color: '#dc2626'}},
    {x: t, y: cfg.reference, mode: 'lines', name: 'reference', line: {color: '#111', dash: 'dash'}},
    {x: xu, y: yu, mode: 'lines', name: 'Tj (applied)', line: {color: '#2563eb', shape: 'hv'}, yaxis: 'y2'},
    ...boundLines(t[0], t[t.length - 1]),
  ];
  const div = document.getElementById('trend');
  Plotly.react(div, data, trackingLayout(), PLOT_OPTS);
  div.dataset.batch = s.run ? s.run[0] : 0;
  div.dataset.attempt = s.run ? s.run[1] : 0;
  div.dataset.samples = tr.k.length;
}

function drawProgress(p) {
  const text = p.batch ? `batch ${p.batch} of ${p.batches}` + (p.attempt > 1 ? ` (attempt ${p.attempt})` : '') +
    ` · sample ${p.sample} of ${p.K}` + (p.done ? ' · campaign done' : '') : 'waiting for the first batch';
  document.getElementById('progress-text').textContent = text;
  document.getElementById('progress-bar').style.width = (p.batch ? 100 * p.sample / p.K : 0) + '%';
}

function drawErrorNorm(rows) {
  Plotly.react('errnorm', [{x: rows.map(r => r.batch), y: rows.map(r => r.error_norm), mode: 'lines+markers',
                            name: 'error_norm', line: {color: '#111'}}],
               {margin: {l: 55, r: 15, t: 10, b: 40}, xaxis: {title: {text: 'batch'}, dtick: 1},
                yaxis: {title: {text: '||r - y||'}, type: 'log'}, uirevision: 'keep'}, PLOT_OPTS);
  const body = document.querySelector('#errnorm-table tbody');
  body.replaceChildren(...rows.map(r => {
    const tr = el('tr', {id: `en-${r.batch}`, 'data-batch': r.batch});
    tr.append(el('td', {}, String(r.batch)), el('td', {class: 'num en-value'}, fmt(r.error_norm)),
              el('td', {class: 'num'}, String(r.missed_samples ?? '–')),
              el('td', {class: 'num'}, String(r.fallbacks ?? '–')), el('td', {}, r.model_update ?? '–'));
    if (r.degraded) tr.classList.add('warn');
    return tr;
  }));
}

function drawModel(m) {
  const text = document.getElementById('model-text');
  if (!m) { text.textContent = '(none yet)'; Plotly.react('model', [], {margin: {t: 10}}, PLOT_OPTS); return; }
  text.textContent = `for batch ${m.for_batch} · ${m.method}` + (m.kept ? ` · kept the model of batch ${m.batch}: ${m.kept}` : '');
  const x = cfg.t.slice(0, m.theta_hat.length);
  Plotly.react('model', [
    {x, y: m.theta_hat, mode: 'lines', name: 'theta_hat', line: {color: '#7c3aed'}},
    {x, y: m.d_hat, mode: 'lines', name: 'd_hat', line: {color: '#059669'}, yaxis: 'y2'},
  ], {margin: {l: 55, r: 55, t: 10, b: 40}, xaxis: {title: {text: 't [min]'}},
      yaxis: {title: {text: 'theta_hat'}}, yaxis2: {title: {text: 'd_hat'}, overlaying: 'y', side: 'right', tickmode: 'auto', showgrid: false},
      legend: {orientation: 'h', y: 1.12}, uirevision: 'keep'}, PLOT_OPTS);
}

function drawAlarms(alarms) {
  const ul = document.getElementById('alarms');
  if (!alarms.length) { ul.replaceChildren(el('li', {class: 'none'}, 'none')); return; }
  ul.replaceChildren(...alarms.map(a => el('li', {class: `alarm lvl-${a.level}`, 'data-node': a.node}, a.text)));
}

function drawNodes(nodes) {
  const body = document.querySelector('#nodes tbody');
  const diag = document.getElementById('diag');
  const rows = [], blocks = [];
  for (const [role, n] of Object.entries(nodes)) {
    const state = !n.up ? 'DOWN' : LEVELS[n.level];
    const cls = !n.up ? 'down' : `lvl-${n.level}`;
    const tr = el('tr', {id: `node-${role}`, 'data-state': state});
    const badge = el('td');
    badge.append(el('span', {class: `badge ${cls}`}, state));
    tr.append(el('td', {}, role), badge, el('td', {}, n.age_s === null ? '' : `${n.age_s.toFixed(1)} s ago`));
    rows.push(tr);
    const block = el('div', {class: 'node'});
    block.append(el('strong', {}, `${role}: `), el('span', {}, n.message));
    const kv = el('div', {class: 'kv'});
    for (const [k, v] of Object.entries(n.values)) kv.append(el('span', {}, `${k}=${v}`));
    block.append(kv);
    blocks.push(block);
  }
  body.replaceChildren(...rows);
  diag.replaceChildren(...blocks);
}

function drawLog(log) {
  const ul = document.getElementById('log');
  ul.replaceChildren(...log.map(e => el('li', {class: `lvl-${e.level}`},
    `${new Date(e.wall * 1000).toLocaleTimeString([], {hour12: false})}  ${e.text}`)));
}

function drawFinished(list) {
  const box = document.getElementById('finished');
  if (!list.length) { box.replaceChildren(el('span', {class: 'none'}, 'none yet')); return; }
  box.replaceChildren(...list.map(f => {
    const b = el('button', {id: `batch-${f.batch}`, title: f.has_log ? 'show its tracking figure' : 'no log in out_dir'},
                 `batch ${f.batch}` + (f.error_norm !== null && f.error_norm !== undefined ? ` (${fmt(f.error_norm, 4)})` : ''));
    if (!f.has_log) b.disabled = true;
    if (f.batch === selected) b.classList.add('selected');
    b.addEventListener('click', () => showBatch(f.batch));
    return b;
  }));
}

async function showBatch(batch) {
  selected = batch;
  document.querySelectorAll('#finished button').forEach(b => b.classList.toggle('selected', b.id === `batch-${batch}`));
  const note = document.getElementById('batchfig-text');
  note.textContent = `loading batch ${batch}…`;
  const res = await fetch(`/api/batch/${batch}`);
  const f = await res.json();
  if (!res.ok) { note.textContent = f.error; return; }
  const xu = [], yu = [];
  f.u.forEach((u, k) => { xu.push(f.t[k]); yu.push(u); });
  xu.push(f.t[f.t.length - 1]); yu.push(f.u[f.u.length - 1]);
  const t = f.t;
  const div = document.getElementById('batchfig');
  Plotly.react(div, [
    {x: t, y: f.y, mode: 'lines', name: 'T', line: {color: '#dc2626'}},
    {x: t, y: f.reference, mode: 'lines', name: 'reference', line: {color: '#111', dash: 'dash'}},
    {x: xu, y: yu, mode: 'lines', name: 'Tj', line: {color: '#2563eb', shape: 'hv'}, yaxis: 'y2'},
    ...boundLines(t[0], t[t.length - 1]),
  ], trackingLayout(`batch ${f.batch}: tracking (${f.log})`), PLOT_OPTS);
  div.dataset.batch = f.batch;
  note.textContent = `error_norm ${fmt(f.error_norm)}` + (f.held.length ? ` · ${f.held.length} held samples` : '');
}

function setLink(ok, text) {
  const b = document.getElementById('link');
  b.className = 'badge ' + (ok ? 'ok' : 'error');
  b.textContent = text;
}

async function poll() {
  try {
    const res = await fetch('/api/state', {cache: 'no-store'});
    const s = await res.json();
    setLink(true, 'live');
    // alarms, ages and the log change with time; the plots only when the data did
    drawAlarms(s.alarms); drawNodes(s.nodes); drawLog(s.log); drawProgress(s.progress);
    // the plots are redrawn only when their data changed (plotting is the page's cost)
    changed('trend', [s.run, s.trend.k.length], () => drawTrend(s));
    changed('errnorm', s.error_norm, () => drawErrorNorm(s.error_norm));
    changed('model', s.model, () => drawModel(s.model));
    changed('finished', s.finished, () => drawFinished(s.finished));
    changed('phase', s.phase, () => refreshSession());
  } catch (err) {
    setLink(false, 'screen server not answering');
  }
  setTimeout(poll, cfg.poll_ms);
}

// --- operator control: login, buttons that follow the phase, the audit trail ----------
let session = {user: null, csrf: null, offered: []};

function drawControl(phase) {
  const badge = document.getElementById('phase');
  badge.textContent = phase; badge.dataset.phase = phase;
  const logged = Boolean(session.user);
  document.getElementById('login').hidden = logged;
  document.getElementById('session').hidden = !logged;
  document.getElementById('session-user').textContent = logged ? `${session.user} (${session.role})` : '';
  for (const b of document.querySelectorAll('#commands button')) {
    b.disabled = !(session.offered || []).includes(b.dataset.command);
  }
}

async function refreshSession() {
  session = await (await fetch('/api/session', {cache: 'no-store'})).json();
  drawControl(session.phase);
  if (session.user) drawAudit();
}

async function drawAudit() {
  const res = await fetch('/api/audit', {cache: 'no-store'});
  if (!res.ok) return;
  const body = document.querySelector('#audit tbody');
  body.replaceChildren(...(await res.json()).entries.slice().reverse().map(e => {
    const tr = el('tr');
    for (const v of [new Date(e.time * 1000).toLocaleTimeString(), e.user, e.command,
                     e.status, e.state_before, e.state_after, e.reason]) tr.append(el('td', {}, v ?? ''));
    return tr;
  }));
}

async function post(path, doc) {
  return fetch(path, {method: 'POST', cache: 'no-store', body: JSON.stringify(doc || {}),
                      headers: {'Content-Type': 'application/json', 'X-CSRF-Token': session.csrf || ''}});
}

document.getElementById('login').addEventListener('submit', async ev => {
  ev.preventDefault();
  const res = await post('/api/login', {user: document.getElementById('login-user').value,
                                        password: document.getElementById('login-password').value});
  document.getElementById('login-password').value = '';
  document.getElementById('login-error').textContent = res.ok ? '' : (await res.json()).error;
  await refreshSession();
});
document.getElementById('logout-button').addEventListener('click', async () => {
  await post('/api/logout');
  await refreshSession();
});
for (const b of document.querySelectorAll('#commands button')) {
  b.addEventListener('click', async () => {
    const res = await post('/api/command', {command: b.dataset.command});
    const doc = await res.json();
    document.getElementById('command-result').textContent = res.ok ?
      `${b.dataset.command}: ${doc.audit.state_before} -> ${doc.audit.state_after}` : doc.error || doc.audit.reason;
    if (doc.phase) { session.offered = doc.offered; drawControl(doc.phase); }
    await refreshSession();
  });
}

async function main() {
  cfg = await (await fetch('/api/config')).json();
  await refreshSession();
  document.getElementById('what').textContent = `${cfg.plant} · method ${cfg.method} · ${cfg.batches} batches of ${cfg.K} samples`;
  poll();
}

main();
