// DME scene viewer: a scene cloud, the chosen segment, the runner-up candidates and the returned trajectory in 3-D.
//
// Two ways in, one drawing path:
// * served at /ui/ by `dme serve`: the form sends a PLY/PCD file and the instruction(s) to ../v1/infer
//   (binary body, options in the query string, `alternatives` so the answer lists runner-up candidates);
// * a self-contained file written by `dme-client infer ... --html out.html`: the cloud and the answer are
//   embedded in <script type="application/json" id="dme-data">.
// document.body.dataset.state is "idle", "loading", "done" or "error" (the browser test waits on it).

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/OrbitControls.js';
import { PCDLoader } from 'three/addons/PCDLoader.js';
import { PLYLoader } from 'three/addons/PLYLoader.js';

export const COLORS = {
  background: '#14161a',
  cloud: '#8a9099',
  segment: '#ff00ff', // the chosen segment (the browser test counts pixels of this colour)
  candidate: '#ffa500',
  path: '#ffd400',
  open: '#22c55e',
  closed: '#ef4444',
  holding: '#3b82f6',
};
const MAX_DISPLAY = 250000; // cloud points drawn at most (segment points are always drawn)
const ALTERNATIVES = 4; // runner-up candidates asked for
const CONTENT_TYPES = { ply: 'application/ply', pcd: 'application/x-pcd' };

/** The format of a cloud file from its name: "ply" or "pcd"; throws for anything else. */
export function formatOf(name) {
  const ext = name.toLowerCase().split('.').pop();
  if (!(ext in CONTENT_TYPES)) throw new Error(`${name}: pick a .ply or .pcd file`);
  return ext;
}

/** N×3 positions (Float32Array, row order of the file, holes kept as NaN) of a PLY, PCD or raw float32 cloud. */
export function parseCloud(buffer, format) {
  if (format === 'ply') return new PLYLoader().parse(buffer).getAttribute('position').array;
  if (format === 'pcd') return new PCDLoader().parse(buffer).geometry.getAttribute('position').array;
  if (format === 'f32') return new Float32Array(buffer);
  throw new Error(`unknown cloud format ${format}`);
}

function setState(state, message) {
  document.body.dataset.state = state;
  const status = document.getElementById('status');
  if (status) {
    status.textContent = message;
    status.className = state;
  }
}

export class SceneView {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(COLORS.background);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(55, 1, 0.01, 100);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.addEventListener('change', () => this.render());
    this.group = new THREE.Group();
    this.scene.add(this.group);
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%';
    this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }

  clear() {
    for (const obj of [...this.group.children]) {
      this.group.remove(obj);
      obj.traverse((o) => {
        o.geometry?.dispose();
        o.material?.dispose();
      });
    }
  }

  /** Draw ``positions`` (N×3, the request's rows) and, when given, a scene answer of /v1/infer. */
  show(positions, answer = null, sensorOrigin = null) {
    this.clear();
    const n = Math.floor(positions.length / 3);
    const inSegment = new Uint8Array(n);
    const steps = answer?.steps ?? [];
    for (const step of steps) for (const i of step.segment.point_indices) if (i < n) inSegment[i] = 1;
    const finite = (i) =>
      Number.isFinite(positions[3 * i]) && Number.isFinite(positions[3 * i + 1]) && Number.isFinite(positions[3 * i + 2]);
    let others = 0;
    for (let i = 0; i < n; i++) if (!inSegment[i] && finite(i)) others++;
    const stride = Math.max(1, Math.ceil(others / MAX_DISPLAY));
    const cloud = [];
    const segment = [];
    const box = new THREE.Box3();
    const v = new THREE.Vector3();
    let seen = 0;
    for (let i = 0; i < n; i++) {
      if (!finite(i)) continue;
      v.fromArray(positions, 3 * i);
      box.expandByPoint(v);
      if (inSegment[i]) segment.push(v.x, v.y, v.z);
      else if (seen++ % stride === 0) cloud.push(v.x, v.y, v.z);
    }
    if (box.isEmpty()) throw new Error('the cloud has no finite points');
    const diag = box.getSize(new THREE.Vector3()).length() || 1;
    this.group.add(points(cloud, COLORS.cloud, 2));
    const highlight = points(segment, COLORS.segment, 6);
    highlight.material.depthTest = false; // the chosen segment stays visible through markers and boxes
    highlight.renderOrder = 1;
    this.group.add(highlight);
    let target = box.getCenter(new THREE.Vector3());
    steps.forEach((step, s) => {
      const seg = step.segment;
      this.group.add(boxHelper(seg.bbox_min, seg.bbox_max, COLORS.segment));
      for (const c of step.candidates ?? []) this.group.add(boxHelper(c.bbox_min, c.bbox_max, COLORS.candidate));
      const best = step.trajectories[0];
      if (best) this.group.add(trajectory(best.waypoints_scene, diag));
      if (s === 0) target = new THREE.Box3(vec(seg.bbox_min), vec(seg.bbox_max)).getCenter(new THREE.Vector3());
    });
    const size = box.getSize(new THREE.Vector3());
    const extent = Math.max(size.x, size.y, size.z) || 1;
    this.frameCamera(target, sensorOrigin ? vec(sensorOrigin) : new THREE.Vector3(), diag, extent, answer);
    this.render();
    return { drawn: cloud.length / 3 + segment.length / 3, segment: segment.length / 3, stride };
  }

  /** Look at ``target`` from the sensor's side, near enough for the cloud to fill the view but not farther than
   * a little behind the sensor; up is +z, or −y for an optical-frame cloud. */
  frameCamera(target, origin, diag, extent, answer) {
    const optical = answer?.frame?.convention === 'optical';
    this.camera.up.set(0, optical ? -1 : 0, optical ? 0 : 1);
    const back = origin.clone().sub(target);
    if (back.length() < 1e-6) back.set(0, optical ? 0 : -1, optical ? -1 : 0).multiplyScalar(diag);
    const fit = (0.6 * extent) / Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2);
    const dist = Math.min(1.3 * back.length(), fit);
    this.camera.position.copy(target).addScaledVector(back.normalize(), dist);
    this.camera.near = diag / 1000;
    this.camera.far = diag * 20 + dist * 2;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(target);
    this.controls.update();
  }
}

function vec(a) {
  return new THREE.Vector3(a[0], a[1], a[2]);
}

function points(flat, color, size) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(flat, 3));
  return new THREE.Points(g, new THREE.PointsMaterial({ color, size, sizeAttenuation: false }));
}

function boxHelper(min, max, color) {
  return new THREE.Box3Helper(new THREE.Box3(vec(min), vec(max)), color);
}

/** The waypoints as a polyline plus one marker each, coloured by gripper state. */
function trajectory(waypoints, diag) {
  const group = new THREE.Group();
  const pts = waypoints.map((w) => vec(w.position));
  const line = new THREE.Line(
    new THREE.BufferGeometry().setFromPoints(pts),
    new THREE.LineBasicMaterial({ color: COLORS.path }),
  );
  group.add(line);
  const r = Math.min(0.012, Math.max(0.003, diag * 0.004));
  waypoints.forEach((w, i) => {
    const m = new THREE.Mesh(
      new THREE.SphereGeometry(r, 12, 8),
      new THREE.MeshBasicMaterial({ color: COLORS[w.gripper] ?? COLORS.path }),
    );
    m.position.copy(pts[i]);
    group.add(m);
  });
  return group;
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
}

function fmt(x, digits = 3) {
  return x === null || x === undefined ? '–' : Number(x).toFixed(digits);
}

/** The answer in words, per step: segment, score, trajectories, confidence; plus the colour key. */
export function describe(answer) {
  const legend = document.getElementById('legend');
  if (!legend) return;
  const key = ['segment', 'candidate', 'path', 'open', 'closed', 'holding']
    .map((k) => `<span class="swatch" style="background:${COLORS[k]}"></span>${k}`)
    .join(' ');
  const steps = (answer?.steps ?? []).map((s, i) => {
    const t = s.trajectories
      .map((h) => `#${h.id} (${fmt(h.score)}, ${escapeHtml(h.source.object_id)})`)
      .join(', ');
    return (
      `<li><b>${i + 1}. ${escapeHtml(s.instruction)}</b>: segment of ${s.segment.n_points} points, ` +
      `score ${fmt(s.segment.score)}; ${(s.candidates ?? []).length} runner-up candidates; trajectories ${t}; ` +
      `confidence gap ${fmt(s.confidence.gap)}</li>`
    );
  });
  const meta = answer
    ? `<p>artifact ${escapeHtml(answer.artifact_version)}, ${fmt(answer.timings_ms?.total, 1)} ms, frame ` +
      `${escapeHtml(answer.frame?.convention ?? 'z_up')}</p>`
    : '';
  legend.innerHTML = `<p>${key}</p><ol>${steps.join('')}</ol>${meta}`;
}

function base64Bytes(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out.buffer;
}

function numbers(text, count, what) {
  if (!text.trim()) return null;
  const v = text.split(/[\s,]+/).filter(Boolean).map(Number);
  if (v.length !== count || !v.every(Number.isFinite)) throw new Error(`${what}: ${count} numbers, e.g. 0,0,0`);
  return v;
}

async function sendForm(view, file) {
  const form = document.getElementById('query');
  const lines = form.instruction.value.split('\n').map((l) => l.trim()).filter(Boolean);
  if (!file) throw new Error('drop or pick a .ply or .pcd file first');
  if (!lines.length) throw new Error('type an instruction (one line per step for a manual)');
  const format = formatOf(file.name);
  const buffer = await file.arrayBuffer();
  const origin = numbers(form.sensor_origin.value, 3, 'sensor origin');
  const positions = parseCloud(buffer, format);
  view.show(positions, null, origin);
  const q = new URLSearchParams();
  if (lines.length === 1) q.set('instruction', lines[0]);
  else for (const l of lines) q.append('step', l);
  q.set('k', form.k.value || '1');
  q.set('alternatives', String(ALTERNATIVES));
  q.set('format', format);
  q.set('frame_convention', form.frame_convention.value);
  if (origin) q.set('sensor_origin', origin.join(','));
  const headers = { 'Content-Type': CONTENT_TYPES[format] };
  if (form.api_key.value) headers['X-API-Key'] = form.api_key.value;
  setState('loading', `sending ${file.name} (${positions.length / 3} points)…`);
  const resp = await fetch(new URL(`../v1/infer?${q}`, window.location.href), { method: 'POST', body: buffer, headers });
  const doc = await resp.json().catch(() => ({ detail: resp.statusText }));
  if (!resp.ok) throw new Error(`${resp.status}: ${doc.detail ?? resp.statusText}`);
  const drawn = view.show(positions, doc, origin);
  describe(doc);
  window.dme.answer = doc;
  setState('done', `${file.name}: ${drawn.segment} segment points highlighted (${drawn.drawn} drawn)`);
}

function wireForm(view) {
  const form = document.getElementById('query');
  const drop = document.getElementById('drop');
  let file = null;
  const pick = (f) => {
    file = f ?? null;
    drop.textContent = file ? `${file.name} (${(file.size / 1e6).toFixed(2)} MB)` : 'drop a .ply or .pcd file here';
  };
  form.file.addEventListener('change', () => pick(form.file.files[0]));
  drop.addEventListener('dragover', (e) => {
    e.preventDefault();
    drop.classList.add('over');
  });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    pick(e.dataTransfer.files[0]);
  });
  drop.addEventListener('click', () => form.file.click());
  form.addEventListener('submit', (e) => {
    e.preventDefault();
    sendForm(view, file).catch((err) => setState('error', err.message));
  });
  setState('idle', 'drop a cloud, type an instruction, send');
}

function main() {
  window.dme = { answer: null };
  let view;
  try {
    view = new SceneView(document.getElementById('view'));
  } catch (err) {
    setState('error', `WebGL is not available in this browser: ${err.message}`);
    return;
  }
  window.dme.view = view;
  const embedded = document.getElementById('dme-data');
  if (embedded) {
    try {
      const data = JSON.parse(embedded.textContent);
      const positions = parseCloud(base64Bytes(data.cloud.base64), data.cloud.format);
      const drawn = view.show(positions, data.answer, data.sensor_origin);
      describe(data.answer);
      window.dme.answer = data.answer;
      setState('done', `${data.title ?? 'scene'}: ${drawn.segment} segment points highlighted (${drawn.drawn} drawn)`);
    } catch (err) {
      setState('error', err.message);
    }
  } else {
    wireForm(view);
  }
}

main();
