// The participant's page: a timeline over the server's state (consent, questionnaire, trial, finish). The trial runs
// on the server; this page only sends the input state and draws what the server streams (cosurgeon.web.app).
import { SceneView } from '/static/render.js';

const token = decodeURIComponent(location.pathname.split('/').pop());
const $ = (id) => document.getElementById(id);
const SECTIONS = ['consent', 'form', 'trial', 'paused', 'ended', 'done'];

// What tests and curious people can read: the page's own state, nothing else.
const page = { step: null, frames: 0, scene: null, hud: null, trialEnd: null, view: null, closed: null };
window.cosurgeonPage = page;

function show(step) {
  page.step = step;
  $('loading').hidden = true;
  for (const s of SECTIONS) $(s).hidden = s !== step;
}

async function api(path, body) {
  const opts = body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  };
  const r = await fetch(`/api/p/${encodeURIComponent(token)}/${path}`, opts);
  const data = await r.json();
  return { ok: r.ok, status: r.status, data };
}

async function refresh() {
  const { ok, data } = await api('state');
  if (!ok) {
    $('loading').textContent = 'This link is not valid.';
    return;
  }
  render(data);
}

function render(state) {
  const p = state.progress;
  $('progress').textContent = p ? `Trials done: ${p.trials_done} of at least ${p.trials_expected}.` : '';
  if (state.step === 'consent') {
    $('consent-protocol').textContent =
      `${state.description}. Each trial lasts at most ${Math.round(state.time_limit)} s.`;
  } else if (state.step === 'form') {
    buildForm(state);
  } else if (state.step === 'trial') {
    $('announce').textContent = state.announcement;
    $('start-btn').hidden = false;
    $('trial-help').hidden = false;
    $('continue-btn').hidden = true;
    $('trial-msg').textContent = '';
  }
  show(state.step);
}

// ---------------------------------------------------------------------------------------------- consent
$('agree').addEventListener('change', () => { $('consent-btn').disabled = !$('agree').checked; });
$('consent-btn').addEventListener('click', async () => {
  const { ok, data } = await api('consent', {});
  if (ok) render(data);
});

// ---------------------------------------------------------------------------------------------- forms
let currentForm = null;

function buildForm(state) {
  currentForm = state;
  const titles = { 'paper-tlx': 'Workload questionnaire', 'paper-preference': 'Preferences', 'nasa-tlx': 'NASA-TLX' };
  $('form-title').textContent = titles[state.instrument] || state.instrument;
  const form = $('form-el');
  form.replaceChildren();
  $('form-error').textContent = '';
  let n = 0;
  for (const item of state.items) {
    const div = document.createElement('div');
    div.className = 'item';
    if (item.kind === 'text') {
      div.className = 'heading';
      div.textContent = item.text;
    } else {
      const q = document.createElement('span');
      q.className = 'q';
      q.textContent = item.text;
      div.appendChild(q);
      if (item.kind === 'rating') {
        const input = document.createElement('input');
        Object.assign(input, { type: 'number', min: item.min, max: item.max, step: item.step, required: true });
        input.name = `a${n}`;
        input.dataset.answer = String(n);
        div.appendChild(input);
      } else {
        const sel = document.createElement('select');
        sel.name = `a${n}`;
        sel.dataset.answer = String(n);
        const blank = document.createElement('option');
        blank.value = '';
        blank.textContent = '(choose)';
        sel.appendChild(blank);
        for (const o of item.options) {
          const opt = document.createElement('option');
          opt.value = o;
          opt.textContent = o;
          sel.appendChild(opt);
        }
        div.appendChild(sel);
      }
      n += 1;
    }
    form.appendChild(div);
  }
}

$('form-el').addEventListener('submit', (e) => e.preventDefault());
$('form-submit').addEventListener('click', async () => {
  const answers = [...$('form-el').querySelectorAll('[data-answer]')].map((el) => el.value.trim());
  if (answers.some((a) => a === '')) {
    $('form-error').textContent = 'Please answer every question.';
    return;
  }
  const { ok, data } = await api('form', { form_id: currentForm.form_id, answers });
  if (ok) render(data);
  else $('form-error').textContent = data.error || 'The answers were refused.';
});

// ---------------------------------------------------------------------------------------------- input
const KEYS = { KeyW: 'W', KeyA: 'A', KeyS: 'S', KeyD: 'D', KeyQ: 'Q', KeyE: 'E', KeyJ: 'J', KeyL: 'L', KeyC: 'C',
  KeyP: 'P' };
const held = new Set();
let jawPresses = 0;

window.addEventListener('keydown', (e) => {
  if (page.step !== 'trial') return;
  if (e.code === 'Space') {
    if (!e.repeat) jawPresses += 1;
    e.preventDefault();
  } else if (KEYS[e.code]) {
    held.add(KEYS[e.code]);
    e.preventDefault();
  }
});
window.addEventListener('keyup', (e) => { if (KEYS[e.code]) held.delete(KEYS[e.code]); });
window.addEventListener('blur', () => held.clear()); // a key released outside the page must not stay held

function padState() {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()] : [];
  const pad = pads.find((g) => g && g.connected && g.mapping === 'standard');
  if (!pad) return null;
  const ax = (i) => Math.max(-1, Math.min(1, pad.axes[i] || 0));
  const btn = (i) => (pad.buttons[i] ? pad.buttons[i] : { pressed: false, value: 0 });
  return {
    axes: [ax(0), ax(1), ax(2), ax(3)],
    trigger: Math.max(0, Math.min(1, btn(7).value)),
    clutch: btn(4).pressed,
    pedal: btn(0).pressed,
  };
}

// ---------------------------------------------------------------------------------------------- the trial
let ws = null;
let seq = 0;
let echo = null;
let timer = null;
let view = null;
let latest = null;
let drawing = false;

// Draw the latest frame once per display frame: a slow machine skips frames instead of delaying the input.
function paint() {
  drawing = false;
  if (!latest) return;
  $('hud').textContent = hudText(latest.hud);
  view.draw(latest.bodies);
}

function send() {
  if (!ws || ws.readyState !== WebSocket.OPEN) return;
  const msg = { type: 'input', seq: seq++, keys: [...held].join(''), jaw: jawPresses };
  const pad = padState();
  if (pad) msg.pad = pad;
  if (echo !== null) { msg.echo = echo; echo = null; }
  ws.send(JSON.stringify(msg));
}

function hudText(h) {
  const on = (b) => (b ? 'ON' : 'off');
  return `mode ${h.mode.toUpperCase()}   alpha ${h.k_alpha.toFixed(2)}   ${h.authority}\n`
    + `clutch ${on(h.clutch)}   pedal ${on(h.pedal)}\nt ${h.time.toFixed(1)} s   ${h.stage}`;
}

function endTrial(msg) {
  page.trialEnd = msg;
  clearInterval(timer);
  let text;
  if (msg.stored) {
    const outcome = msg.success ? 'placed' : (msg.placed ? 'placed, with a failure' : msg.status);
    text = `Trial done (${outcome}, ${msg.completion_time.toFixed(1)} s). It is stored.`;
  } else {
    text = msg.message || 'The trial was not stored.';
  }
  $('trial-msg').textContent = text;
  $('continue-btn').hidden = false;
}

$('start-btn').addEventListener('click', () => {
  $('start-btn').hidden = true;
  $('trial-help').hidden = true;
  $('trial-msg').textContent = 'Connecting...';
  page.trialEnd = null;
  page.frames = 0;
  if (!view) { view = new SceneView($('canvas')); page.view = view.mode; }
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  ws = new WebSocket(`${proto}://${location.host}/ws/p/${encodeURIComponent(token)}`);
  ws.onopen = () => {
    ws.send(JSON.stringify({ type: 'ready' }));
    send();
    timer = setInterval(send, 20);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === 'hello') {
      $('trial-msg').textContent = 'Starting...';
    } else if (msg.type === 'scene') {
      page.scene = { geoms: msg.geoms.length, bodies: msg.bodies };
      view.setScene(msg);
      $('trial-msg').textContent = '';
      $('canvas').focus();
    } else if (msg.type === 'frame') {
      page.frames += 1;
      page.hud = msg.hud;
      if (msg.ping !== undefined) { echo = msg.ping; send(); }
      latest = msg;
      if (!drawing) { drawing = true; requestAnimationFrame(paint); }
    } else if (msg.type === 'trial_end') {
      endTrial(msg);
    }
  };
  ws.onclose = (ev) => {
    page.closed = { code: ev.code, reason: ev.reason };
    clearInterval(timer);
    if (!page.trialEnd) {
      page.trialEnd = { stored: false, message: `The connection closed (${ev.code} ${ev.reason}).` };
      $('trial-msg').textContent = `${page.trialEnd.message} Continue to try again.`;
      $('continue-btn').hidden = false;
    }
  };
});

$('continue-btn').addEventListener('click', refresh);

refresh();
