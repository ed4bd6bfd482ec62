// motionspace viewer: plays the .glb motions of manifest.json side by side in one scene (so one
// orbit camera serves every panel), on a ground grid, with a time slider over the decoded
// timestamps and, when switched on, a "ghost" of the anchor meshes coloured by frame time (viridis,
// the paper's Fig. 4), drawn behind the bodies.
// URL: ?t=SECONDS&paused=1 opens paused at that time; &k=STEP at an interpolation step; &ghost=1 with the ghost;
// &follow=0 with a camera that stays put (by default it travels with the bodies).
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import * as SkeletonUtils from "three/addons/utils/SkeletonUtils.js";

const kPanelSpacing = 1.4;  // metres between panels along X
const kGhostCount = 6;      // anchor meshes in the ghost
const kFillHeight = 0.85;   // share of the view's height the bodies' box fills (its width: at most kFillWidth)
const kFillWidth = 0.95;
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
    // Sorted with the ghost (both "transparent", the body at full opacity) and drawn after it, so
    // the ghost never covers the body.
    const body = new THREE.MeshStandardMaterial({ color: 0x8fa3c0, metalness: 0, roughness: 0.75, transparent: true, opacity: 1 });
    this.root.traverse((o) => {
      if (!o.isMesh) return;
      if (!o.geometry.attributes.normal) o.geometry.computeVertexNormals();  // our .glb carries positions only
      o.material = body;
      o.renderOrder = 1;
    });
    this.mixer = new THREE.AnimationMixer(this.root);
    this.mixer.clipAction(this.clip).play();
    this.ghost = this.makeGhost(gltf, x);
    this.root.traverse((o) => { if (o.isBone && !this.pelvis) this.pelvis = o; });  // the skeleton's root joint
  }
  /// How far the body has travelled on the floor from its panel's place: the pelvis' (x − panel x, 0, z).
  travel() {
    this.root.updateMatrixWorld(true);
    const p = this.pelvis.getWorldPosition(new THREE.Vector3());
    return new THREE.Vector3(p.x - this.root.position.x, 0, p.z);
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
      copy.traverse((o) => { if (o.isMesh) { o.material = material; o.renderOrder = 0; } });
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
const state = { columns: [], step: 0, steps: 0, playing: params.get("paused") !== "1", speed: 1, time: Number(params.get("t") || 0), loop: true,
                follow: params.get("follow") !== "0", followed: new THREE.Vector3() };
const ui = Object.fromEntries(["play", "speed", "time", "time-label", "loop", "ghost", "follow", "k-control", "k", "k-label", "labels"].map((id) => [id, document.getElementById(id)]));

function visiblePanels() { return state.columns.map((c) => c.fixed || c.steps[state.step]); }
function allPanels() { return state.columns.flatMap((c) => (c.fixed ? [c.fixed] : c.steps)); }
function duration() { return Math.max(...visiblePanels().map((p) => p.duration)); }

function setTime(t) {
  const d = duration();
  state.time = state.loop ? ((t % d) + d) % d : Math.min(Math.max(t, 0), d);
  for (const p of visiblePanels()) p.setTime(state.time);
  follow();
  ui.time.max = d;
  ui.time.value = state.time;
  ui["time-label"].textContent = `${state.time.toFixed(3)} s / ${d.toFixed(3)} s`;
}
function showStep(i) {
  state.step = Number.isFinite(i) ? Math.min(Math.max(Math.round(i), 0), state.steps - 1) : 0;  // a bad ?k= shows the first step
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
/// Each label under its body: a point on the floor just in front of the pelvis, projected to the screen.
function placeLabels() {
  const panels = visiblePanels(), spans = ui.labels.children;
  panels.forEach((p, i) => {
    if (!spans[i] || !state.box) return;
    const travel = p.travel();
    const at = new THREE.Vector3(p.root.position.x + travel.x, state.box.min.y, travel.z + 0.25).project(camera);
    spans[i].style.left = `${((at.x + 1) / 2) * container.clientWidth}px`;
    spans[i].style.top = `${Math.min(((1 - at.y) / 2) * container.clientHeight + 6, container.clientHeight - 22)}px`;
  });
}
/// The time slider's ticks at the anchors' decoded timestamps (of the first panel).
function markAnchors() {
  const first = visiblePanels()[0];
  if (!first) return;
  document.getElementById("anchor-times").replaceChildren(...Array.from(first.times, (t) => Object.assign(document.createElement("option"), { value: t })));
}

/// Where the camera looks while following: the visible bodies' mean travel.
function meanTravel() {
  const panels = visiblePanels(), sum = new THREE.Vector3();
  for (const p of panels) sum.add(p.travel());
  return sum.divideScalar(Math.max(panels.length, 1));
}

const kBodyPad = new THREE.Vector3(0.2, 0.12, 0.2);  // the body around its joints (m)

/// The panels' joints over their whole motions (the skinned meshes' own boxes follow the rest
/// pose): `bodies` as if each stood at its panel's place (what following keeps in view), with
/// their box padded by the body around its joints, and `path`'s box where they go.
function bodiesPoints() {
  const points = [], bodies = new THREE.Box3(), path = new THREE.Box3();
  for (const p of allPanels())
    for (const f of [0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1]) {
      p.setTime(f * p.duration);
      const travel = p.travel();
      p.root.traverse((o) => {
        if (!o.isBone) return;
        const at = o.getWorldPosition(new THREE.Vector3());
        path.expandByPoint(at);
        const still = at.clone().sub(travel);
        bodies.expandByPoint(still);
        points.push({ still, at });
      });
    }
  return { points, bodies: bodies.expandByVector(kBodyPad), path: path.expandByVector(kBodyPad) };
}

/// The camera on `direction` from the bodies' box centre, as close as lets every joint, padded
/// by the body around it, project within kFillHeight of the view's height and kFillWidth of its
/// width. (The box's corners would be a looser bound: no body fills the box's nearest corners.)
function frameCamera() {
  const boxes = bodiesPoints(), box = state.follow ? boxes.bodies : boxes.path;
  state.box = box;
  const path = boxes.path, pathSize = path.getSize(new THREE.Vector3()), pathCentre = path.getCenter(new THREE.Vector3());
  const gridSize = Math.ceil(Math.max(pathSize.x, pathSize.z) + 4);
  const grid = new THREE.GridHelper(gridSize, gridSize, 0x999999, 0xcccccc);
  grid.position.set(pathCentre.x, path.min.y, pathCentre.z);
  scene.add(grid);
  state.grid = grid;
  setTime(state.time);
  state.followed = state.follow ? meanTravel() : new THREE.Vector3();
  const boxCentre = box.getCenter(new THREE.Vector3()), centre = boxCentre.clone().add(state.followed);
  controls.target.copy(centre);
  const aspect = container.clientWidth / Math.max(container.clientHeight, 1);
  const tanV = Math.tan(THREE.MathUtils.degToRad(camera.fov / 2)), tanH = tanV * aspect;
  const direction = new THREE.Vector3(0.35, 0.18, 1).normalize();
  const right = new THREE.Vector3(0, 1, 0).cross(direction).normalize(), up = direction.clone().cross(right);
  // The pad seen along each camera axis: the padding box's half extent projected on it.
  const padAlong = (axis) => Math.abs(axis.x) * kBodyPad.x + Math.abs(axis.y) * kBodyPad.y + Math.abs(axis.z) * kBodyPad.z;
  const padRight = padAlong(right), padUp = padAlong(up), padTowards = padAlong(direction);
  let distance = 0;
  for (const { still, at } of boxes.points) {
    const v = (state.follow ? still : at).clone().sub(boxCentre);  // following moves the box, not its shape
    const towards = v.dot(direction) + padTowards;  // how much nearer the camera than the centre
    distance = Math.max(distance, towards + (Math.abs(v.dot(right)) + padRight) / (tanH * kFillWidth),
                        towards + (Math.abs(v.dot(up)) + padUp) / (tanV * kFillHeight));
  }
  camera.position.copy(centre).addScaledVector(direction, distance);
  camera.near = Math.max(0.01, distance / 100);
  camera.far = distance * 20 + 50;
  camera.updateProjectionMatrix();
  controls.update();
}

/// Moves the camera and its target with the bodies' mean travel (the user's orbit is kept).
function follow() {
  if (!state.follow || !state.box) return;
  const now = meanTravel(), moved = now.clone().sub(state.followed);
  camera.position.add(moved);
  controls.target.add(moved);
  state.followed = now;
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
  for (const c of state.columns) if (c.fixed) c.fixed.ghost.visible = ui.ghost.checked;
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

ui.ghost.checked = params.get("ghost") === "1";
ui.follow.checked = state.follow;
ui.follow.onchange = () => { state.follow = ui.follow.checked; state.followed = meanTravel(); };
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
  /// How many of the shown panels draw their anchor ghost (off unless ?ghost=1 or the toggle).
  ghostsShown: () => visiblePanels().filter((p) => p.ghost.visible).length,
  /// Hides or shows the ground grid (a test measures the drawn bodies alone).
  showGrid: (on) => { if (state.grid) state.grid.visible = on; },
};
