// The page of `plf-eval view`: the points of each field as round splats, each sized from its
// own neighbourhood (the CPU renderer's radius, times the panel's slider), orbit / zoom / pan,
// and for each new eye every point's colour from the server (the library's batch kernel),
// 8-bit display RGB. One colour request per field is in flight at a
// time; eyes that arrive meanwhile collapse into the newest, sent when it returns.
//
// `window.plf` is the page's interface for scripts (the end-to-end test): `ready`, `setEye`,
// `setMean`, `probe`, `nearestPoint`, `pixel`, `stats`.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const client = (globalThis.crypto && crypto.randomUUID) ? crypto.randomUUID() : String(Math.random()).slice(2);

// A splat faces the eye; one whose normal faces away is a point of the far side, seen through
// a gap of the near one, and is not drawn (moved outside the clip volume). three.js declares
// `position`, `normal` and `cameraPosition` for a ShaderMaterial.
const vertexShader = `
  attribute vec3 rgb;
  attribute float radius;
  uniform float size;
  uniform float scale;
  varying vec3 vRgb;
  void main() {
    vRgb = rgb;
    vec4 mv = modelViewMatrix * vec4(position, 1.0);
    gl_Position = projectionMatrix * mv;
    gl_PointSize = max(1.0, 2.0 * radius * size * scale / -mv.z);
    if (dot(normal, cameraPosition - position) < 0.0) gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
  }`;
// The colour is written as the server sent it: display values, no tone mapping, no conversion.
const fragmentShader = `
  varying vec3 vRgb;
  void main() {
    vec2 c = gl_PointCoord * 2.0 - 1.0;
    if (dot(c, c) > 1.0) discard;
    gl_FragColor = vec4(vRgb, 1.0);
  }`;

// Splat radius over the CPU renderer's (`/api/field/<i>/radii`; the panel's slider); 1.25
// times theirs by default: the page draws the nearest splat where the CPU renderer blends those
// within a depth range, so its discs overlap more to leave no gap.
const state = { fields: [], frames: 0, mean: false, renderQueued: false, waiters: [], splat: 1.25 };
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setClearColor(0x202020, 1);
$('view').appendChild(renderer.domElement);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
camera.up.set(0, 0, 1); // until the server says (plf-eval view --up)
const controls = new OrbitControls(camera, renderer.domElement);

function fail(message) {
  $('error').textContent = message;
  console.error(message);
}

async function fetchOk(url) {
  const r = await fetch(url);
  if (!r.ok && r.status !== 204) throw new Error(`${url}: ${r.status} ${await r.text()}`);
  return r;
}

function layout() {
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h);
  const k = Math.max(1, state.fields.length);
  camera.aspect = (w / k) / h;
  camera.updateProjectionMatrix();
  const scale = (h * renderer.getPixelRatio()) / (2 * Math.tan((camera.fov * Math.PI) / 360));
  for (const f of state.fields) f.material.uniforms.scale.value = scale;
  requestRender();
}

function requestRender() {
  if (state.renderQueued) return;
  state.renderQueued = true;
  requestAnimationFrame(() => {
    state.renderQueued = false;
    draw();
  });
}

function draw() {
  const w = window.innerWidth, h = window.innerHeight, k = Math.max(1, state.fields.length);
  renderer.setScissorTest(true);
  state.fields.forEach((f, i) => {
    const x = Math.floor((i * w) / k), width = Math.floor(((i + 1) * w) / k) - x;
    renderer.setViewport(x, 0, width, h);
    renderer.setScissor(x, 0, width, h);
    renderer.render(f.scene, camera);
  });
  state.frames += 1;
  $('frames').textContent = state.frames;
  const e = camera.position;
  $('eye').textContent = `${e.x.toFixed(3)}, ${e.y.toFixed(3)}, ${e.z.toFixed(3)}`;
  const now = performance.now();
  for (const f of state.fields) {
    if (f.drawPending) {
      f.drawPending = false;
      f.latencyMs = now - f.shownChangedAt;
    }
  }
  showTiming();
  // Resolve the waiters whose eye every field now shows.
  state.waiters = state.waiters.filter((w) => {
    if (state.fields.every((f) => f.shownKey === w.key)) {
      w.resolve();
      return false;
    }
    return true;
  });
}

function showTiming() {
  $('timing').textContent = state.fields
    .map((f) => `${f.info.name}: kernel ${f.reconstructMs.toFixed(1)} ms, colours in ${f.arrivedMs.toFixed(1)} ms, on screen ${f.latencyMs.toFixed(1)} ms`)
    .join(' | ');
}

function eyeKey() {
  const e = camera.position;
  return `${e.x},${e.y},${e.z}${state.mean ? ',mean' : ''}`;
}

function eyeChanged() {
  const at = performance.now();
  for (const f of state.fields) {
    f.changedAt = at;
    request(f);
  }
  requestRender();
}

async function request(f) {
  if (f.inFlight) {
    f.pending = true;
    return;
  }
  const key = eyeKey();
  if (key === f.shownKey) return;
  f.inFlight = true;
  const e = camera.position, changedAt = f.changedAt;
  f.seq += 1;
  const url = `/api/field/${f.info.index}/colours?eye=${e.x},${e.y},${e.z}&seq=${f.seq}&client=${client}${state.mean ? '&mean=1' : ''}`;
  try {
    const r = await fetchOk(url);
    if (r.status === 200) {
      const bytes = new Uint8Array(await r.arrayBuffer());
      if (bytes.length !== f.colours.array.length) throw new Error(`${url}: ${bytes.length} bytes for ${f.info.points} points`);
      f.arrivedMs = performance.now() - changedAt;
      f.colours.array.set(bytes);
      f.colours.needsUpdate = true;
      f.reconstructMs = Number(r.headers.get('X-Reconstruct-Ms') || 0);
      f.shownKey = key;
      f.shownChangedAt = changedAt;
      f.drawPending = true;
      requestRender();
    }
  } catch (err) {
    fail(String(err));
  } finally {
    f.inFlight = false;
    if (f.pending) {
      f.pending = false;
      request(f);
    }
  }
}

function fieldRow(info) {
  const tr = document.createElement('tr');
  for (const text of [info.name, info.describe, `${info.points.toLocaleString()} points`, `${info.bytes_per_point.toFixed(1)} B/point`]) {
    const td = document.createElement('td');
    td.textContent = text;
    tr.appendChild(td);
  }
  return tr;
}

async function init() {
  const { fields, up } = await (await fetchOk('/api/fields')).json();
  camera.up.set(...up);
  for (const info of fields) {
    const buf = await (await fetchOk(`/api/field/${info.index}/points`)).arrayBuffer();
    const positions = new Float32Array(buf);
    const normals = new Float32Array(await (await fetchOk(`/api/field/${info.index}/normals`)).arrayBuffer());
    const radii = new Float32Array(await (await fetchOk(`/api/field/${info.index}/radii`)).arrayBuffer());
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    geometry.setAttribute('normal', new THREE.BufferAttribute(normals, 3));
    geometry.setAttribute('radius', new THREE.BufferAttribute(radii, 1));
    const colours = new THREE.BufferAttribute(new Uint8Array(info.points * 3), 3, true);
    colours.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute('rgb', colours);
    const material = new THREE.ShaderMaterial({
      uniforms: { size: { value: state.splat }, scale: { value: 1 } },
      vertexShader,
      fragmentShader,
    });
    const scene = new THREE.Scene();
    const points = new THREE.Points(geometry, material);
    points.frustumCulled = false;
    scene.add(points);
    state.fields.push({
      info, positions, geometry, colours, material, scene,
      seq: 0, inFlight: false, pending: false, shownKey: null, changedAt: 0, shownChangedAt: 0,
      drawPending: false, reconstructMs: 0, latencyMs: 0, arrivedMs: 0,
    });
    $('fields').appendChild(fieldRow(info));
  }
  const first = fields[0];
  const c = new THREE.Vector3(...first.centre);
  controls.target.copy(c);
  // A first eye above the horizon of the up axis, off every axis.
  const u = new THREE.Vector3(...up);
  const side = new THREE.Vector3(0.8, -0.9, 0.3).projectOnPlane(u).normalize();
  camera.position.copy(c).add(side.add(u.clone().multiplyScalar(0.45)).normalize().multiplyScalar(first.radius * 3.2 || 3));
  camera.near = Math.max(1e-4, first.radius * 0.01);
  camera.far = first.radius * 100 + 10;
  controls.update();
  controls.addEventListener('change', eyeChanged);
  $('splat').value = state.splat;
  $('splat').addEventListener('input', (ev) => {
    state.splat = Number(ev.target.value);
    for (const f of state.fields) f.material.uniforms.size.value = state.splat;
    requestRender();
  });
  $('mean').addEventListener('change', (ev) => {
    state.mean = ev.target.checked;
    eyeChanged();
  });
  window.addEventListener('resize', layout);
  layout();
  await whenShown();
}

/** A promise resolved once every field shows the current eye (or mean) and it is drawn. */
function whenShown() {
  const key = eyeKey();
  return new Promise((resolve) => {
    state.waiters.push({ key, resolve });
    eyeChanged();
  });
}

window.plf = {
  ready: null,
  /** Move the eye (the orbit target stays) and resolve when its colours are on screen. */
  setEye(x, y, z) {
    camera.position.set(x, y, z);
    controls.update();
    return whenShown();
  },
  setMean(on) {
    state.mean = Boolean(on);
    $('mean').checked = state.mean;
    return whenShown();
  },
  /** The colour the page holds for point `p` of field `i` (0 to 255) and its pixel (CSS px). */
  probe(i, p) {
    const f = state.fields[i];
    const v = new THREE.Vector3(f.positions[3 * p], f.positions[3 * p + 1], f.positions[3 * p + 2]).project(camera);
    const w = window.innerWidth, h = window.innerHeight, k = state.fields.length;
    const x0 = Math.floor((i * w) / k), width = Math.floor(((i + 1) * w) / k) - x0;
    return {
      rgb: Array.from(f.colours.array.slice(3 * p, 3 * p + 3)),
      pixel: [x0 + ((v.x + 1) / 2) * width, ((1 - v.y) / 2) * h],
    };
  },
  /** The point of field `i` nearest the eye. */
  nearestPoint(i) {
    const f = state.fields[i], e = camera.position;
    let best = 0, bestD = Infinity;
    for (let p = 0; p < f.info.points; p++) {
      const dx = f.positions[3 * p] - e.x, dy = f.positions[3 * p + 1] - e.y, dz = f.positions[3 * p + 2] - e.z;
      const d = dx * dx + dy * dy + dz * dz;
      if (d < bestD) { bestD = d; best = p; }
    }
    return best;
  },
  /** The drawn RGB at a CSS pixel (read back from the canvas). */
  pixel(x, y) {
    const gl = renderer.getContext(), r = renderer.getPixelRatio();
    const out = new Uint8Array(4);
    gl.readPixels(Math.floor(x * r), Math.floor(gl.drawingBufferHeight - 1 - y * r), 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, out);
    return Array.from(out.slice(0, 3));
  },
  stats() {
    return {
      frames: state.frames,
      eye: camera.position.toArray(),
      fields: state.fields.map((f) => ({ name: f.info.name, reconstructMs: f.reconstructMs, arrivedMs: f.arrivedMs, latencyMs: f.latencyMs })),
    };
  },
};
window.plf.ready = init().catch((err) => {
  fail(String(err));
  throw err;
});
