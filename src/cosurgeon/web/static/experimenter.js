// The experimenter's page: invite, watch progress, pause / resume / end a session, export. Every call carries the
// experimenter's token (from this page's address) in a header.
const token = new URLSearchParams(location.search).get('token') || '';
const $ = (id) => document.getElementById(id);
const headers = { 'X-Experimenter-Token': token, 'Content-Type': 'application/json' };

async function call(path, body) {
  const r = await fetch(`/api/experimenter/${path}`, body === undefined ? { headers }
    : { method: 'POST', headers, body: JSON.stringify(body) });
  const data = await r.json();
  if (!r.ok) $('error').textContent = data.error || `error ${r.status}`;
  return r.ok ? data : null;
}

function cell(tr, text) {
  const td = document.createElement('td');
  td.textContent = text;
  tr.appendChild(td);
  return td;
}

function button(td, label, participant, state) {
  const b = document.createElement('button');
  b.textContent = label;
  b.addEventListener('click', async () => { await call('session', { participant, state }); load(); });
  td.appendChild(b);
}

async function load() {
  const data = await call('status');
  if (!data) return;
  $('study').textContent = `Protocol ${data.protocol}, seed ${data.seed}.`;
  const body = $('people').querySelector('tbody');
  body.replaceChildren();
  for (const p of data.participants) {
    const tr = document.createElement('tr');
    tr.dataset.participant = String(p.participant);
    cell(tr, String(p.participant));
    cell(tr, p.running ? `${p.state} (in a trial)` : p.state);
    cell(tr, p.consent ? 'yes' : 'no');
    cell(tr, `${p.trials_done} / ${p.trials_expected}`);
    cell(tr, String(p.questionnaires));
    const last = p.trials[p.trials.length - 1];
    cell(tr, last ? `${last.phase} ${last.mode}: ${last.status}, ${last.completion_time.toFixed(1)} s` : '-');
    cell(tr, last && last.rtt_p99_ms !== null ? `${last.rtt_p99_ms.toFixed(1)} ms` : '-');
    const td = cell(tr, '');
    if (p.state === 'active') button(td, 'pause', p.participant, 'paused');
    if (p.state === 'paused') button(td, 'resume', p.participant, 'active');
    if (p.state !== 'ended') button(td, 'end', p.participant, 'ended');
    body.appendChild(tr);
  }
}

$('invite-btn').addEventListener('click', async () => {
  const n = parseInt($('invite-n').value, 10) || 1;
  const data = await call('invite', { n });
  if (!data) return;
  for (const row of data.invited) {
    const li = document.createElement('li');
    li.textContent = `participant ${row.participant}: ${row.link}`;
    li.dataset.link = row.link;
    $('links').appendChild(li);
  }
  load();
});

for (const fmt of ['csv', 'parquet']) {
  $(`export-${fmt}`).href = `/api/experimenter/export.${fmt}?token=${encodeURIComponent(token)}`;
}
load();
setInterval(load, 3000);
