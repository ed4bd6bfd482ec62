// motionspace viewer: plays the .glb motions of manifest.json side by side in one scene (so one
// orbit camera serves every panel), on a ground grid, with a time slider over the decoded
// timestamps and a "ghost" of the anchor meshes coloured by frame time (viridis, the paper's Fig. 4).
// URL: ?t=SECONDS&paused=1 opens paused at that time; &k=STEP at an interpolation step.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import * as SkeletonUtils from "three/addons/utils/SkeletonUtils.js";

const kPanelSpacing = 1.4;  // metres between panels along X
const kGhostCount = 6;      // anchor meshes in the ghost
const params = new URLSearchParams(location.search);

// Viridis at u in [0, 1] (matplotlib's map, 5 stops, linear in between).
function viridis(u) {
  const stops = [[0.267, 0.005, 0.329], [0.231, 0.322, 0.546], [0.128, 0.567, 0.551], [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]];
  const x = Math.min(Math.max(u, 0), 1) * (stops.length - 1), i = Math.min(Math.floor(x), stops.length - 2), f = x - i;
  return new THREE.Color(...stops[i].map((c, j) => c + f * (stops[i + 1][j] - c)));
}

const container = document.getElementById("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
container.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xf4f4f2);
scene.add(new THREE.HemisphereLight(0xffffff, 0x777788, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(3, 6, 4);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(35, 1, 0.05, 200);
const controls = new OrbitControls(camera, renderer.domElement);

/// One motion: its scene (animated by a mixer), its ghost, its duration (the last anchor's τ).
class Panel {
  constructor(gltf, name, x) {
    this.name = name;
    this.root = gltf.scene;
    this.root.position.x = x;
    this.clip = gltf.animations[0];
    this.times = this.clip.tracks[0].times;  // the anchors' τ: the keys sit at the decoded timestamps
    this.duration = this.times[this.times.length - 1];
    const body = new THREE.MeshStandardMaterial({ color: 0xb8bcc4, metalness: 0, roughness: 0.75 });
    this.root.traverse((o) => {
      if (!o.isMesh) return;
      if (!o.geometry.attributes.normal) o.geometry.computeVertexNormals();  // our .glb carries positions only
      o.material = body;
    });
    this.mixer = new THREE.AnimationMixer(this.root);
    this.mixer.clipAction(this.clip).play();
    this.ghost = this.makeGhost(gltf, x);
  }
  /// Copies of the body posed at kGhostCount anchors, coloured by their time, translucent.
  makeGhost(gltf, x) {
    const group = new THREE.Group();
    for (let g = 0; g < kGhostCount; ++g) {
      const anchor = Math.round((g * (this.times.length - 1)) / (kGhostCount - 1));
      const copy = SkeletonUtils.clone(gltf.scene);
      copy.position.x = x;
      const mixer = new THREE.AnimationMixer(copy);
      mixer.clipAction(this.clip).play();
      mixer.setTime(this.times[anchor]);
      const colour = viridis(this.times[anchor] / this.duration);
      const material = new THREE.MeshLambertMaterial({ color: colour, emissive: colour, emissiveIntensity: 0.35, transparent: true, opacity: 0.45, depthWrite: false });
      copy.traverse((o) => { if (o.isMesh) o.material = material; });
      group.add(copy);
    }
    return group;
  }
  /// Observed points over the motion ({"frames": [{"t", "p": [x,y,z,…]}]}): each frame shown from its time on.
  addPoints(json) {
    this.pointFrames = json.frames.map((f) => {
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.Float32BufferAttribute(f.p, 3));
      const cloud = new THREE.Points(geometry, new THREE.PointsMaterial({ color: 0xd62728, size: 0.012 }));
      cloud.position.x = this.root.position.x;
      cloud.visible = false;
      return { t: f.t, cloud };
    });
    this.points = new THREE.Group();
    for (const f of this.pointFrames) this.points.add(f.cloud);
    return this.points;
  }
  setTime(t) {
    this.mixer.setTime(Math.min(t, this.duration - 1e-6));
    if (!this.pointFrames) return;
    let shown = 0;  // the last observed frame at or before t
    this.pointFrames.forEach((f, i) => { if (f.t <= t + 1e-6) shown = i; });
    this.pointFrames.forEach((f, i) => { f.cloud.visible = i === shown; });
  }
}

// columns: side by side, each one motion ({fixed: Panel}) or the steps of an interpolation ({steps: [Panel]}),
// all step columns switched together by the k slider.
const state = { columns: [], step: 0, steps: 0, playing: params.get("paused") !== "1", speed: 1, time: Number(params.get("t") || 0), loop: true };
const ui = Object.fromEntries(["play", "speed", "time", "time-label", "loop", "ghost", "k-control", "k", "k-label", "labels"].map((id) => [id, document.getElementById(id)]));

function visiblePanels() { return state.columns.map((c) => c.fixed || c.steps[state.step]); }
function allPanels() { return state.columns.flatMap((c) => (c.fixed ? [c.fixed] : c.steps)); }
function duration() { return Math.max(...visiblePanels().map((p) => p.duration)); }

function setTime(t) {
  const d = duration();
  state.time = state.loop ? ((t % d) + d) % d : Math.min(Math.max(t, 0), d);
  for (const p of visiblePanels()) p.setTime(state.time);
  ui.time.max = d;
  ui.time.value = state.time;
  ui["time-label"].textContent = `${state.time.toFixed(3)} s / ${d.toFixed(3)} s`;
}
function showStep(i) {
  state.step = Math.min(Math.max(i, 0), state.steps - 1);
  for (const c of state.columns)
    if (c.steps) c.steps.forEach((p, j) => { p.root.visible = j === state.step; p.ghost.visible = j === state.step && ui.ghost.checked; });
  ui.k.value = state.step;
  const k = state.columns.find((c) => c.steps).steps[state.step].k;
  ui["k-label"].textContent = `${k.toFixed(3)} (step ${state.step + 1}/${state.steps})`;
  labelPanels();
  setTime(state.time);
}
function labelPanels() {
  ui.labels.replaceChildren(...visiblePanels().map((p) => Object.assign(document.createElement("span"), { textContent: p.name })));
}
/// Each label above its panel: the panel's start position projected to the screen.
function placeLabels() {
  const panels = visiblePanels(), spans = ui.labels.children;
  panels.forEach((p, i) => {
    if (!spans[i]) return;
    const at = new THREE.Vector3(p.root.position.x, 0, 0).project(camera);
    spans[i].style.left = `${((at.x + 1) / 2) * container.clientWidth}px`;
  });
}
/// The time slider's ticks at the anchors' decoded timestamps (of the first panel).
function markAnchors() {
  const first = visiblePanels()[0];
  if (!first) return;
  document.getElementById("anchor-times").replaceChildren(...Array.from(first.times, (t) => Object.assign(document.createElement("option"), { value: t })));
}

function frameCamera() {
  const box = new THREE.Box3();
  // From the joints over the whole motion (the skinned meshes' own boxes follow the rest pose).
  for (const p of allPanels())
    for (const f of [0, 0.25, 0.5, 0.75, 1]) {
      p.setTime(f * p.duration);
      p.root.updateMatrixWorld(true);
      p.root.traverse((o) => { if (o.isBone) box.expandByPoint(o.getWorldPosition(new THREE.Vector3())); });
    }
  box.expandByVector(new THREE.Vector3(0.3, 0.15, 0.3));  // the body around its joints
  const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
  const grid = new THREE.GridHelper(Math.ceil(Math.max(size.x, size.z) + 4), Math.ceil(Math.max(size.x, size.z) + 4), 0x999999, 0xcccccc);
  grid.position.set(centre.x, box.min.y, centre.z);
  scene.add(grid);
  controls.target.copy(centre);
  // Far enough for the box's bounding sphere to fit the narrower field of view.
  const radius = size.length() / 2, aspect = container.clientWidth / Math.max(container.clientHeight, 1);
  const half = THREE.MathUtils.degToRad(camera.fov / 2), narrow = Math.min(half, Math.atan(Math.tan(half) * aspect));
  const distance = (radius / Math.sin(narrow)) * 0.7;
  const direction = new THREE.Vector3(0.25, 0.25, 1).normalize();
  camera.position.copy(centre).addScaledVector(direction, distance);
  controls.update();
}

function resize() {
  const w = container.clientWidth, h = container.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}

async function load() {
  const manifest = await (await fetch("manifest.json")).json();
  const loader = new GLTFLoader();
  const columns = manifest.columns;
  const xOf = (i) => (i - (columns.length - 1) / 2) * kPanelSpacing;
  for (const [i, c] of columns.entries()) {
    if (c.file) {
      const panel = new Panel(await loader.loadAsync(c.file), c.name, xOf(i));
      if (c.points) scene.add(panel.addPoints(await (await fetch(c.points)).json()));
      state.columns.push({ fixed: panel });
      continue;
    }
    const steps = [];
    for (const s of c.steps) {
      const panel = new Panel(await loader.loadAsync(s.file), c.name, xOf(i));  // k: on the slider
      panel.k = s.k;
      steps.push(panel);
    }
    state.columns.push({ steps });
    state.steps = state.steps ? Math.min(state.steps, steps.length) : steps.length;
  }
  for (const p of allPanels()) scene.add(p.root, p.ghost);
  frameCamera();
  labelPanels();
  if (state.steps) {
    ui["k-control"].hidden = false;
    ui.k.max = state.steps - 1;
    showStep(params.has("k") ? Number(params.get("k")) : 0);
  }
  markAnchors();
  setTime(state.time);
}

ui.play.textContent = state.playing ? "pause" : "play";
ui.play.onclick = () => { state.playing = !state.playing; ui.play.textContent = state.playing ? "pause" : "play"; };
ui.speed.onchange = () => { state.speed = Number(ui.speed.value); };
ui.time.oninput = () => { state.playing = false; ui.play.textContent = "play"; setTime(Number(ui.time.value)); };
ui.loop.onchange = () => { state.loop = ui.loop.checked; };
ui.ghost.onchange = () => { for (const p of visiblePanels()) p.ghost.visible = ui.ghost.checked; };
ui.k.oninput = () => showStep(Number(ui.k.value));
window.addEventListener("keydown", (e) => { if (e.code === "Space") ui.play.onclick(); });
window.addEventListener("resize", resize);
resize();

const clock = new THREE.Clock();
let frames = 0;
renderer.setAnimationLoop(() => {
  const dt = clock.getDelta();
  if (state.playing && state.columns.length) setTime(state.time + dt * state.speed);
  controls.update();
  placeLabels();
  renderer.render(scene, camera);
  ++frames;
});

// For tests and scripted screenshots: the state, a way to set the time, and when loading ended.
window.motionspaceViewer = {
  ready: load().then(() => true),
  setTime: (t) => { state.playing = false; ui.play.textContent = "play"; setTime(t); },
  showStep,
  state,
  camera,
  frames: () => frames,
  panelNames: () => visiblePanels().map((p) => p.name),
};
