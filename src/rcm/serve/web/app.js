// rcm serve's page: picks two images, posts them to /api/match once per
// chosen method, and draws each answer. No framework, no build step; talks
// to this server only.
'use strict';

const state = {
  files: [null, null],     // Blob per image (a picked file or an example)
  names: ['image0', 'image1'],
  bitmaps: [null, null],   // decoded once for drawing
  methods: [],
  controller: null,        // AbortController of the running request
  results: new Map(),      // method -> answer JSON
};

const $ = (id) => document.getElementById(id);

function setStatus(text, isError) {
  const s = $('status');
  s.textContent = text;
  s.classList.toggle('error', Boolean(isError));
}

async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return r.json();
}

// --- inputs -----------------------------------------------------------------

async function setImage(index, blob, name) {
  state.files[index] = blob;
  state.names[index] = name;
  state.bitmaps[index] = null;
  $(`name${index}`).textContent = name;
  const thumb = $(`thumb${index}`);
  if (thumb.src) URL.revokeObjectURL(thumb.src);
  thumb.src = URL.createObjectURL(blob);
  thumb.hidden = false;
  try {
    state.bitmaps[index] = await createImageBitmap(blob);
  } catch (e) {
    // The server says what is wrong with it when matching.
    state.bitmaps[index] = null;
  }
}

function setupDrop(index) {
  const drop = $(`drop${index}`);
  const input = $(`image${index}-input`);
  input.addEventListener('change', () => {
    if (input.files.length > 0) setImage(index, input.files[0], input.files[0].name);
  });
  drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    const files = e.dataTransfer.files;
    if (files.length >= 2 && index === 0) {  // two files dropped at once: both images
      setImage(0, files[0], files[0].name);
      setImage(1, files[1], files[1].name);
    } else if (files.length >= 1) {
      setImage(index, files[0], files[0].name);
    }
  });
}

async function loadExamples() {
  const { examples } = await getJson('/api/examples');
  const select = $('example-select');
  for (const ex of examples) {
    const o = document.createElement('option');
    o.value = String(ex.id);
    o.textContent = `${ex.name}: ${ex.images[0]}, ${ex.images[1]}`;
    select.appendChild(o);
  }
  $('example-button').addEventListener('click', async () => {
    const ex = examples.find((e) => String(e.id) === select.value);
    if (!ex) return;
    for (const i of [0, 1]) {
      const r = await fetch(ex.urls[i]);
      await setImage(i, await r.blob(), ex.images[i]);
    }
  });
}

async function loadMethods() {
  const info = await getJson('/api/methods');
  state.methods = info.methods.map((m) => m.name);
  const box = $('methods');
  for (const m of info.methods) {
    const label = document.createElement('label');
    const cb = document.createElement('input');
    cb.type = 'checkbox';
    cb.className = 'method-checkbox';
    cb.value = m.name;
    cb.checked = m.name === info.defaults.method;
    label.appendChild(cb);
    label.appendChild(document.createTextNode(` ${m.name}` + (m.weights ? ` (${m.weights})` : '')));
    box.appendChild(label);
  }
}

// The request's fields: only those the user changed from the CLI's defaults
// are sent, so that the server's defaults (the weights' calibrated threshold)
// stay in charge otherwise.
function optionFields() {
  const f = {
    precision: $('opt-precision').value,
    resize: $('opt-resize').value.trim() || 'none',
    max_keypoints: $('opt-max-keypoints').value.trim(),
    max_features: $('opt-max-features').value.trim(),
    ransac: $('opt-ransac').value,
    ransac_threshold: $('opt-ransac-threshold').value.trim(),
  };
  const t = $('opt-match-threshold').value.trim();
  if (t !== '') f.match_threshold = t;
  for (const k of Object.keys(f)) if (f[k] === '') delete f[k];
  return f;
}

// --- matching ---------------------------------------------------------------

async function matchOne(method, fields, signal) {
  const form = new FormData();
  form.append('image0', state.files[0], state.names[0]);
  form.append('image1', state.files[1], state.names[1]);
  form.append('method', method);
  for (const [k, v] of Object.entries(fields)) form.append(k, v);
  const r = await fetch('/api/match', { method: 'POST', body: form, signal });
  let body = null;
  try { body = await r.json(); } catch (e) { body = null; }
  if (!r.ok) {
    const retry = r.headers.get('Retry-After');
    const msg = body && body.error ? body.error : `HTTP ${r.status}`;
    throw new Error(`HTTP ${r.status}: ${msg}` + (retry ? ` (retry after ${retry} s)` : ''));
  }
  return body;
}

async function runMatching() {
  const methods = [...document.querySelectorAll('.method-checkbox:checked')].map((c) => c.value);
  if (!state.files[0] || !state.files[1]) return setStatus('pick two images first', true);
  if (methods.length === 0) return setStatus('pick at least one method', true);
  const fields = optionFields();
  state.results.clear();
  $('summary').querySelector('tbody').replaceChildren();
  $('figures').replaceChildren();
  $('results').hidden = false;
  for (const m of methods) addRow(m);

  state.controller = new AbortController();
  $('match-button').disabled = true;
  $('cancel-button').disabled = false;
  const started = performance.now();
  let current = '';
  const timer = setInterval(() => {
    setStatus(`${current}: ${((performance.now() - started) / 1000).toFixed(1)} s`);
  }, 100);
  let failures = 0;
  try {
    for (let i = 0; i < methods.length; ++i) {
      const m = methods[i];
      current = `matching with ${m} (${i + 1} of ${methods.length})`;
      setRow(m, { status: 'running…' });
      try {
        const answer = await matchOne(m, fields, state.controller.signal);
        state.results.set(m, answer);
        setRow(m, { answer });
        drawFigure(m, answer);
      } catch (e) {
        if (e.name === 'AbortError') {
          for (const rest of methods.slice(i)) setRow(rest, { error: 'cancelled' });
          throw e;
        }
        ++failures;
        setRow(m, { error: e.message });
      }
    }
    setStatus(failures ? `done, ${failures} failed` : 'done', failures > 0);
  } catch (e) {
    setStatus('cancelled', true);
  } finally {
    clearInterval(timer);
    state.controller = null;
    $('match-button').disabled = false;
    $('cancel-button').disabled = true;
  }
  document.body.dataset.done = String(Date.now());  // for tests: a run has ended
}

// --- the table --------------------------------------------------------------

function addRow(method) {
  const tr = document.createElement('tr');
  tr.dataset.method = method;
  for (const cls of ['method', 'matches num', 'inliers num', 'share num', 'time num', 'switcher', 'download']) {
    const td = document.createElement('td');
    td.className = cls;
    tr.appendChild(td);
  }
  tr.querySelector('.method').textContent = method;
  $('summary').querySelector('tbody').appendChild(tr);
}

function setRow(method, { status, answer, error }) {
  const tr = $('summary').querySelector(`tr[data-method="${method}"]`);
  const cell = (c) => tr.querySelector(`.${c}`);
  tr.dataset.state = error ? 'error' : answer ? 'done' : 'running';
  if (status) cell('matches').textContent = status;
  if (error) {
    cell('matches').textContent = '';
    cell('switcher').textContent = error;
    cell('switcher').classList.add('error');
    return;
  }
  if (!answer) return;
  const n = answer.num_matches;
  const r = answer.ransac;
  cell('matches').textContent = String(n);
  if (r.model !== 'none') {
    cell('inliers').textContent = String(r.num_inliers);
    cell('share').textContent = n > 0 ? (r.num_inliers / n).toFixed(3) : '–';
  } else {
    cell('inliers').textContent = '–';
    cell('share').textContent = '–';
  }
  cell('time').textContent = answer.timings.match_s.toFixed(3);
  if (answer.method === 'rcm' || answer.method === 'rcm-lite') {
    cell('switcher').textContent = `source: image ${answer.source_image}` +
      ` (p(switch) ${answer.switch_probability.toFixed(2)})`;
  }
  const links = cell('download');
  links.replaceChildren(
    downloadLink('txt', () => new Blob([matchesText(answer)], { type: 'text/plain' }), `${method}_matches.txt`),
    downloadLink('json', () => new Blob([JSON.stringify(answer, null, 1)], { type: 'application/json' }), `${method}_matches.json`),
    downloadLink('png', () => fullPicture(answer), `${method}_matches.png`));
}

function downloadLink(label, makeBlob, filename) {
  const a = document.createElement('a');
  a.href = '#';
  a.textContent = label;
  a.addEventListener('click', async (e) => {
    e.preventDefault();
    const blob = await makeBlob();
    const url = URL.createObjectURL(blob);
    const link = document.createElement('a');
    link.href = url;
    link.download = filename;
    link.click();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  });
  return a;
}

// The text file `rcm match --output FILE.txt` writes.
function matchesText(a) {
  const head = [
    '# rcm matches', `# method: ${a.method}`, `# image0: ${a.image0}`, `# image1: ${a.image1}`,
    `# size0: ${a.size0[0]} ${a.size0[1]}`, `# size1: ${a.size1[0]} ${a.size1[1]}`,
    `# switched: ${a.switched}`, `# switch_probability: ${a.switch_probability}`,
    `# num_matches: ${a.num_matches}`, '# columns: x0 y0 x1 y1 confidence'];
  return head.concat(a.matches.map((m) => m.join(' '))).join('\n') + '\n';
}

// --- pictures ---------------------------------------------------------------

const GAP = 10;

function layout(answer) {
  const [w0, h0] = answer.size0;
  const [w1, h1] = answer.size1;
  return { w0, h0, w1, h1, width: w0 + GAP + w1, height: Math.max(h0, h1), x1: w0 + GAP };
}

function matchColor(answer, i) {
  const r = answer.ransac;
  if (r.model !== 'none') return r.inliers[i] ? 'rgba(46, 204, 64, 0.85)' : 'rgba(255, 65, 54, 0.7)';
  const c = answer.matches[i][4];
  return `hsla(${Math.round(240 * (1 - c))}, 90%, 55%, 0.85)`;
}

// Draws the pair and its matches into ctx, already transformed to image pixels.
function paint(ctx, answer, pixel) {
  const L = layout(answer);
  ctx.fillStyle = '#20242c';
  ctx.fillRect(0, 0, L.width, L.height);
  if (state.bitmaps[0]) ctx.drawImage(state.bitmaps[0], 0, 0, L.w0, L.h0);
  if (state.bitmaps[1]) ctx.drawImage(state.bitmaps[1], L.x1, 0, L.w1, L.h1);
  ctx.lineWidth = 1.2 * pixel;
  const r = 2 * pixel;
  // Outliers first, so that the inliers stay visible on top.
  const order = answer.matches.map((_, i) => i);
  if (answer.ransac.model !== 'none') order.sort((a, b) => answer.ransac.inliers[a] - answer.ransac.inliers[b]);
  for (const i of order) {
    const [x0, y0, x1, y1] = answer.matches[i];
    ctx.strokeStyle = matchColor(answer, i);
    ctx.beginPath();
    ctx.moveTo(x0, y0);
    ctx.lineTo(x1 + L.x1, y1);
    ctx.stroke();
    ctx.beginPath();
    ctx.arc(x0, y0, r, 0, 2 * Math.PI);
    ctx.arc(x1 + L.x1, y1, r, 0, 2 * Math.PI);
    ctx.stroke();
  }
}

function fullPicture(answer) {
  const L = layout(answer);
  const c = document.createElement('canvas');
  c.width = L.width;
  c.height = L.height;
  paint(c.getContext('2d'), answer, 1);
  return new Promise((resolve) => c.toBlob(resolve, 'image/png'));
}

function drawFigure(method, answer) {
  const fig = document.createElement('figure');
  fig.dataset.method = method;
  const cap = document.createElement('figcaption');
  const r = answer.ransac;
  cap.textContent = `${answer.method}: ${answer.num_matches} matches` +
    (r.model !== 'none' ? `, ${r.num_inliers} ${r.model} inliers` : '');
  const canvas = document.createElement('canvas');
  canvas.className = 'viewer';
  fig.append(cap, canvas);
  $('figures').appendChild(fig);

  const L = layout(answer);
  const view = { scale: 1, x: 0, y: 0 };  // image px -> canvas px: p * scale + (x, y)
  const fit = () => {
    const cssWidth = canvas.clientWidth || 1200;
    canvas.width = Math.round(cssWidth * devicePixelRatio);
    canvas.height = Math.round(canvas.width * L.height / L.width);
    view.scale = canvas.width / L.width;
    view.x = 0;
    view.y = 0;
  };
  const render = () => {
    const ctx = canvas.getContext('2d');
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.setTransform(view.scale, 0, 0, view.scale, view.x, view.y);
    paint(ctx, answer, 1 / Math.min(view.scale, 1));
  };
  fit();
  render();
  canvas.dataset.ready = '1';
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    const rect = canvas.getBoundingClientRect();
    const px = (e.clientX - rect.left) * canvas.width / rect.width;
    const py = (e.clientY - rect.top) * canvas.height / rect.height;
    const k = Math.exp(-e.deltaY * 0.0015);
    const s = Math.min(Math.max(view.scale * k, 0.05), 40);
    view.x = px - (px - view.x) * s / view.scale;
    view.y = py - (py - view.y) * s / view.scale;
    view.scale = s;
    render();
  }, { passive: false });
  let drag = null;
  canvas.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY, vx: view.x, vy: view.y };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener('pointermove', (e) => {
    if (!drag) return;
    const k = canvas.width / canvas.getBoundingClientRect().width;
    view.x = drag.vx + (e.clientX - drag.x) * k;
    view.y = drag.vy + (e.clientY - drag.y) * k;
    render();
  });
  canvas.addEventListener('pointerup', () => { drag = null; });
  canvas.addEventListener('dblclick', () => { fit(); render(); });
}

// --- start ------------------------------------------------------------------

async function main() {
  setupDrop(0);
  setupDrop(1);
  $('match-button').addEventListener('click', runMatching);
  $('cancel-button').addEventListener('click', () => { if (state.controller) state.controller.abort(); });
  try {
    await loadMethods();
    await loadExamples();
    document.body.dataset.ready = '1';
  } catch (e) {
    setStatus(`cannot reach the server: ${e.message}`, true);
  }
}

main();
