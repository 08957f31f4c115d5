// locoref replay viewer (MIT OR Apache-2.0): plays one recorded episode with three.js.
// Data: #replay-meta (episode facts, geoms), #replay-columns (frame times, column ranges) and
// #replay-data (16-bit codes per column, base64). URL options: ?t=SECONDS, ?paused, ?selftest.

const $ = (id) => document.getElementById(id);
const META = JSON.parse($("replay-meta").textContent);
const COLS = JSON.parse($("replay-columns").textContent);
const PARAMS = new URLSearchParams(location.search);
const SELFTEST = PARAMS.has("selftest");
const LEG_COLORS = ["#e6194b", "#3cb44b", "#4363d8", "#f58231"];
const FORCE_SCALE = 0.002; // m of arrow per N
const PUSH_SCALE = 0.18; // m of arrow per m/s
const PUSH_SHOWN = 0.6; // s the push arrow stays after onset

function fatal(message) {
  console.error(message);
  const b = $("banner");
  b.hidden = false;
  b.className = "fall";
  b.textContent = message;
  throw new Error(message);
}

// ---- data -------------------------------------------------------------------------------
const T = Float64Array.from(COLS.times);
const N = T.length;
const END = T[N - 1];
const D = (() => {
  const text = $("replay-data").textContent.trim();
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  if (bytes.length !== 2 * N * COLS.columns.length) {
    fatal(`replay data has ${bytes.length} bytes, expected ${2 * N * COLS.columns.length}`);
  }
  const view = new DataView(bytes.buffer);
  const out = { t: T };
  COLS.columns.forEach((c, j) => {
    const v = new Float64Array(N);
    const step = (c.hi - c.lo) / 65534;
    for (let i = 0; i < N; i++) {
      const q = view.getUint16(2 * (j * N + i), true);
      v[i] = q === 65535 ? NaN : c.lo + q * step;
    }
    out[c.name] = v;
  });
  return out;
})();
const col = (name) => {
  const c = D[name];
  if (!c) fatal(`replay data lacks column ${name}`);
  return c;
};

/// Frame index i and weight a with T[i] <= t <= T[i+1] (a = 0 at or past the ends).
function locate(t) {
  if (!(t > T[0])) return [0, 0];
  if (t >= END) return [N - 1, 0];
  let i = Math.min(N - 2, Math.max(0, Math.floor(t / META.frame_dt)));
  while (i > 0 && T[i] > t) i--;
  while (i < N - 2 && T[i + 1] <= t) i++;
  return [i, (t - T[i]) / (T[i + 1] - T[i])];
}
const lerp = (c, i, a) => (a > 0 ? c[i] + (c[i + 1] - c[i]) * a : c[i]);
const nearest = (t) => { const [i, a] = locate(t); return a > 0.5 ? i + 1 : i; };

// ---- 3-D library ------------------------------------------------------------------------
async function loadThree() {
  const url = URL.createObjectURL(new Blob([$("three-src").textContent], { type: "text/javascript" }));
  try {
    return await import(url);
  } finally {
    URL.revokeObjectURL(url);
  }
}
let THREE;
try {
  THREE = await loadThree();
} catch (e) {
  fatal(`could not load the inlined three.js: ${e}`);
}

// ---- scene ------------------------------------------------------------------------------
const canvas = $("scene");
let renderer;
try {
  renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
} catch (e) {
  fatal(`WebGL is not available in this browser: ${e.message || e}`);
}
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
renderer.shadowMap.enabled = true;
renderer.shadowMap.type = THREE.PCFSoftShadowMap;
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xdfe6ee);
scene.fog = new THREE.Fog(0xdfe6ee, 12, 40);
const camera = new THREE.PerspectiveCamera(40, 1, 0.02, 200);
camera.up.set(0, 0, 1);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8d8d, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.castShadow = true;
sun.shadow.mapSize.set(1024, 1024);
Object.assign(sun.shadow.camera, { left: -2, right: 2, top: 2, bottom: -2, near: 0.1, far: 20 });
scene.add(sun, sun.target);

// floor: 0.5 m checker squares — MuJoCo's infinite plane at z = 0, or the episode's
// heightfield (`[terrain]`: META.terrain) as a mesh with the same squares
{
  const c = document.createElement("canvas");
  c.width = c.height = 128;
  const g = c.getContext("2d");
  g.fillStyle = "#9fb0c2"; g.fillRect(0, 0, 128, 128);
  g.fillStyle = "#8597ab"; g.fillRect(0, 0, 64, 64); g.fillRect(64, 64, 64, 64);
  g.strokeStyle = "#dce3ea"; g.lineWidth = 2; g.strokeRect(0, 0, 128, 128);
  const tex = new THREE.CanvasTexture(c);
  tex.wrapS = tex.wrapT = THREE.RepeatWrapping;
  tex.anisotropy = 4;
  tex.colorSpace = THREE.SRGBColorSpace;
  const T = META.terrain;
  let floor;
  if (T) {
    // one vertex per recorded sample, in the geom's frame; UVs in metres (1 m per texture tile)
    const n = T.nrow * T.ncol;
    const pos = new Float32Array(3 * n), uv = new Float32Array(2 * n);
    for (let r = 0; r < T.nrow; r++) {
      for (let k = 0; k < T.ncol; k++) {
        const i = r * T.ncol + k;
        const x = T.origin[0] + k * T.step[0], y = T.origin[1] + r * T.step[1];
        pos[3 * i] = x; pos[3 * i + 1] = y; pos[3 * i + 2] = T.heights_mm[i] / 1000;
        uv[2 * i] = x; uv[2 * i + 1] = y;
      }
    }
    const index = [];
    for (let r = 0; r + 1 < T.nrow; r++) {
      for (let k = 0; k + 1 < T.ncol; k++) {
        const a = r * T.ncol + k, b = a + 1, d = a + T.ncol, e = d + 1;
        // MuJoCo's triangulation of a cell: (00, 11, 10) and (00, 01, 11)
        index.push(a, e, d, a, b, e);
      }
    }
    const geo = new THREE.BufferGeometry();
    geo.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    geo.setAttribute("uv", new THREE.BufferAttribute(uv, 2));
    geo.setIndex(index);
    geo.computeVertexNormals();
    // flat shading: risers and facets stay crisp (MuJoCo collides with the flat triangles)
    floor = new THREE.Mesh(geo,
      new THREE.MeshStandardMaterial({ map: tex, roughness: 0.95, flatShading: true }));
    floor.position.set(T.pos_w[0], T.pos_w[1], T.pos_w[2]);
    floor.rotation.z = T.yaw;
  } else {
    tex.repeat.set(200, 200);
    floor = new THREE.Mesh(new THREE.PlaneGeometry(200, 200),
      new THREE.MeshStandardMaterial({ map: tex, roughness: 0.95 }));
  }
  floor.receiveShadow = true;
  scene.add(floor);
}

// robot: one group per recorded body, the MJCF's geoms inside at their body-frame poses
function geometryOf(g) {
  const [a, b, c] = g.size;
  switch (g.shape) {
    case "box": return new THREE.BoxGeometry(2 * a, 2 * b, 2 * c);
    case "sphere": return new THREE.SphereGeometry(a, 24, 16);
    case "ellipsoid": return new THREE.SphereGeometry(1, 24, 16).scale(a, b, c);
    // three.js builds cylinders and capsules along y; MuJoCo's axis is z
    case "cylinder": return new THREE.CylinderGeometry(a, a, 2 * b, 28).rotateX(Math.PI / 2);
    case "capsule": return new THREE.CapsuleGeometry(a, 2 * b, 8, 20).rotateX(Math.PI / 2);
    default: return null;
  }
}
const robot = new THREE.Group();
scene.add(robot);
const bodyGroups = META.bodies.map((name) => {
  const g = new THREE.Group();
  g.name = name;
  robot.add(g);
  return g;
});
for (const g of META.geoms) {
  const geo = geometryOf(g);
  if (!geo) continue;
  const color = new THREE.Color().setRGB(g.rgba[0], g.rgba[1], g.rgba[2], THREE.SRGBColorSpace);
  const mat = new THREE.MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.15,
    transparent: g.rgba[3] < 1, opacity: g.rgba[3] });
  const mesh = new THREE.Mesh(geo, mat);
  mesh.name = g.name;
  mesh.position.set(g.pos_b[0], g.pos_b[1], g.pos_b[2]);
  mesh.quaternion.set(g.quat_b[1], g.quat_b[2], g.quat_b[3], g.quat_b[0]);
  mesh.castShadow = true;
  bodyGroups[g.body].add(mesh);
}
const bodyCols = META.bodies.map((n) => ["x_w", "y_w", "z_w", "qw", "qx", "qy", "qz"].map((s) => col(`${n}_${s}`)));
const qa = new THREE.Quaternion();
const qb = new THREE.Quaternion();
function poseBodies(i, a) {
  bodyCols.forEach((c, b) => {
    const g = bodyGroups[b];
    g.position.set(lerp(c[0], i, a), lerp(c[1], i, a), lerp(c[2], i, a));
    qa.set(c[4][i], c[5][i], c[6][i], c[3][i]);
    if (a > 0) {
      qb.set(c[4][i + 1], c[5][i + 1], c[6][i + 1], c[3][i + 1]);
      g.quaternion.slerpQuaternions(qa, qb, a);
    } else {
      g.quaternion.copy(qa);
    }
  });
}

// overlays
const LEGS = META.legs;
const legCols = LEGS.map((leg) => ({
  foot: ["x", "y", "z"].map((k) => col(`foot_${leg}_${k}_w`)),
  foothold: ["x", "y", "z"].map((k) => col(`foothold_${leg}_${k}_w`)),
  swing: ["x", "y", "z"].map((k) => col(`swing_ref_${leg}_${k}_w`)),
  force: ["x", "y", "z"].map((k) => col(`force_${leg}_${k}_w`)),
  sched: col(`contact_scheduled_${leg}`),
  fn: col(`contact_force_${leg}`),
}));
const footholdMarks = LEGS.map((_, l) => {
  const m = new THREE.Mesh(new THREE.CylinderGeometry(0.028, 0.028, 0.004, 24).rotateX(Math.PI / 2),
    new THREE.MeshBasicMaterial({ color: LEG_COLORS[l], transparent: true, opacity: 0.85 }));
  scene.add(m);
  return m;
});
const swingMarks = LEGS.map((_, l) => {
  const m = new THREE.Mesh(new THREE.SphereGeometry(0.014, 12, 8),
    new THREE.MeshBasicMaterial({ color: LEG_COLORS[l], transparent: true, opacity: 0.6 }));
  scene.add(m);
  return m;
});
/// An arrow of meshes (shaft and cone, unit length along +y), posed by setArrow.
function makeArrow(color, radius) {
  const mat = new THREE.MeshStandardMaterial({ color, roughness: 0.5 });
  const shaft = new THREE.Mesh(new THREE.CylinderGeometry(radius, radius, 1, 12).translate(0, 0.5, 0), mat);
  const head = new THREE.Mesh(new THREE.ConeGeometry(2.2 * radius, 1, 16).translate(0, 0.5, 0), mat);
  const g = new THREE.Group();
  g.add(shaft, head);
  g.userData = { shaft, head, radius };
  scene.add(g);
  return g;
}
const Y_AXIS = new THREE.Vector3(0, 1, 0);
/// Places arrow `g` from `origin` along the unit vector `dir` with total length `len` (m).
function setArrow(g, origin, dir, len) {
  const headLen = Math.min(0.6 * len, 6 * g.userData.radius);
  g.position.copy(origin);
  g.quaternion.setFromUnitVectors(Y_AXIS, dir);
  g.userData.shaft.scale.set(1, Math.max(1e-4, len - headLen), 1);
  g.userData.head.scale.set(1, headLen, 1);
  g.userData.head.position.set(0, len - headLen, 0);
}
const forceArrows = LEGS.map(() => makeArrow(0x16a34a, 0.006));
const push = META.push;
let pushArrow = null;
if (push) {
  const dv = new THREE.Vector3(...push.dv_w);
  pushArrow = makeArrow(0xe67800, 0.014);
  pushArrow.userData.len = Math.max(0.08, PUSH_SCALE * dv.length());
  pushArrow.userData.dir = dv.clone().normalize();
}
const tmp = new THREE.Vector3();
const tmp2 = new THREE.Vector3();
const show = () => ({
  push: $("ov-push").checked,
  footholds: $("ov-footholds").checked,
  swing: $("ov-swing").checked,
  forces: $("ov-forces").checked,
});
function poseOverlays(t, i, a) {
  const s = show();
  legCols.forEach((c, l) => {
    const swing = c.sched[a > 0.5 ? i + 1 : i] < 0.5;
    footholdMarks[l].visible = s.footholds && swing;
    if (footholdMarks[l].visible) {
      // the foothold is the foot centre at touchdown: its ground point is one radius below
      footholdMarks[l].position.set(lerp(c.foothold[0], i, a), lerp(c.foothold[1], i, a),
        Math.max(0.002, lerp(c.foothold[2], i, a) - META.foot_radius + 0.002));
    }
    swingMarks[l].visible = s.swing && swing;
    if (swingMarks[l].visible) {
      swingMarks[l].position.set(lerp(c.swing[0], i, a), lerp(c.swing[1], i, a), lerp(c.swing[2], i, a));
    }
    tmp.set(lerp(c.force[0], i, a), lerp(c.force[1], i, a), lerp(c.force[2], i, a));
    const f = tmp.length();
    forceArrows[l].visible = s.forces && f > 1;
    if (forceArrows[l].visible) {
      tmp2.set(lerp(c.foot[0], i, a), lerp(c.foot[1], i, a), lerp(c.foot[2], i, a));
      setArrow(forceArrows[l], tmp2, tmp.divideScalar(f), Math.max(0.03, f * FORCE_SCALE));
    }
  });
  if (pushArrow) {
    pushArrow.visible = s.push && t >= push.time - 1e-9 && t <= push.time + PUSH_SHOWN;
    if (pushArrow.visible) {
      // the arrow points at the base along Δv_w, its tail on the side the push came from
      const { dir, len } = pushArrow.userData;
      tmp2.copy(bodyGroups[0].position).addScaledVector(dir, -(len + 0.2));
      setArrow(pushArrow, tmp2, dir, len);
    }
  }
}

// camera: orbits the base, which it follows
// the initial view is from behind and to the right of the robot's starting heading
const orbit = { az: col("yaw")[0] + Math.PI + 0.9, el: 0.32, dist: 2.3 };
const target = new THREE.Vector3();
function placeCamera() {
  const b = bodyGroups[0].position;
  target.set(b.x, b.y, Math.max(0.12, Math.min(0.6, b.z)));
  const ce = Math.cos(orbit.el);
  camera.position.set(target.x + orbit.dist * ce * Math.cos(orbit.az),
    target.y + orbit.dist * ce * Math.sin(orbit.az), target.z + orbit.dist * Math.sin(orbit.el));
  camera.lookAt(target);
  sun.position.set(target.x + 1.5, target.y - 1.0, target.z + 4);
  sun.target.position.copy(target);
}
{
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    orbit.az -= (e.clientX - drag[0]) * 0.008;
    orbit.el = Math.min(1.45, Math.max(-0.05, orbit.el + (e.clientY - drag[1]) * 0.006));
    drag = [e.clientX, e.clientY];
    dirty = true;
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    orbit.dist = Math.min(12, Math.max(0.5, orbit.dist * Math.exp(e.deltaY * 0.001)));
    dirty = true;
  }, { passive: false });
}

// ---- plots ------------------------------------------------------------------------------
function fitCanvas(c) {
  const r = Math.min(window.devicePixelRatio || 1, 2);
  const w = Math.max(1, Math.round(c.clientWidth * r));
  const h = Math.max(1, Math.round(c.clientHeight * r));
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  const g = c.getContext("2d");
  g.setTransform(r, 0, 0, r, 0, 0);
  return [g, c.clientWidth, c.clientHeight];
}
const PAD_L = 34;
const xOf = (t, w) => PAD_L + (w - PAD_L - 4) * (t / (END || 1));
function eventLines(g, w, h, t0, t1, x) {
  if (push) { g.fillStyle = "#e67800"; g.fillRect(x(push.time) - 0.5, 0, 1.5, h); }
  if (META.fall) { g.fillStyle = "#c81e1e"; g.fillRect(x(META.fall.tick_time) - 0.5, 0, 1.5, h); }
}
/// A time-series plot over the whole episode with the cursor at the current time.
function linePlot(id, series, refs) {
  const c = $(id);
  let lo = Infinity, hi = -Infinity;
  for (const s of series) for (const v of s.data) if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  for (const r of refs) { lo = Math.min(lo, r.y); hi = Math.max(hi, r.y); }
  if (!(hi > lo)) { hi = lo + 1; lo -= 1; }
  const pad = 0.08 * (hi - lo);
  lo -= pad; hi += pad;
  return (t) => {
    const [g, w, h] = fitCanvas(c);
    const y = (v) => 4 + (h - 8) * (1 - (v - lo) / (hi - lo));
    const x = (tt) => xOf(tt, w);
    g.clearRect(0, 0, w, h);
    g.fillStyle = "#46505c"; g.font = "10px system-ui, sans-serif";
    g.fillText(hi.toFixed(2), 2, 12); g.fillText(lo.toFixed(2), 2, h - 4);
    eventLines(g, w, h, 0, END, x);
    for (const r of refs) {
      g.strokeStyle = r.color; g.setLineDash([4, 3]); g.lineWidth = 1;
      g.beginPath(); g.moveTo(PAD_L, y(r.y)); g.lineTo(w - 4, y(r.y)); g.stroke();
    }
    g.setLineDash([]);
    for (const s of series) {
      g.strokeStyle = s.color; g.lineWidth = 1.3; g.beginPath();
      let pen = false;
      for (let i = 0; i < N; i++) {
        const v = s.data[i];
        if (!Number.isFinite(v)) { pen = false; continue; }
        if (pen) g.lineTo(x(T[i]), y(v)); else { g.moveTo(x(T[i]), y(v)); pen = true; }
      }
      g.stroke();
    }
    g.fillStyle = "#1f6feb"; g.fillRect(x(t) - 0.75, 0, 1.5, h);
    const [i] = locate(t);
    g.fillStyle = "#1d232b";
    g.fillText(series.map((s) => `${s.label} ${s.data[i].toFixed(3)}`).join("   "), PAD_L + 4, 12);
  };
}
const plots = [
  linePlot("plot-z", [{ data: col("base_z_w"), color: "#1d232b", label: "z" }],
    [{ y: META.nominal_height, color: "#7b8794" }]),
  linePlot("plot-roll", [{ data: col("roll"), color: "#8e24aa", label: "roll" }],
    [{ y: META.max_roll_pitch[0], color: "#c81e1e" }, { y: -META.max_roll_pitch[0], color: "#c81e1e" }]),
  linePlot("plot-pitch", [{ data: col("pitch"), color: "#00838f", label: "pitch" }],
    [{ y: META.max_roll_pitch[1], color: "#c81e1e" }, { y: -META.max_roll_pitch[1], color: "#c81e1e" }]),
  linePlot("plot-vx", [{ data: col("vx_h"), color: "#1d232b", label: "v_x" }],
    [{ y: META.command[0], color: "#1f6feb" }]),
];

// gait diagram: a 3 s window around the current time
const GAIT_BEFORE = 2.0, GAIT_AFTER = 1.0;
function drawGait(t) {
  const [g, w, h] = fitCanvas($("gait"));
  g.clearRect(0, 0, w, h);
  const t0 = t - GAIT_BEFORE, t1 = t + GAIT_AFTER;
  const x = (tt) => PAD_L + (w - PAD_L - 4) * ((tt - t0) / (t1 - t0));
  const rowH = (h - 4) / 4;
  const i0 = nearest(Math.max(0, t0)), i1 = nearest(Math.min(END, t1));
  g.font = "10px system-ui, sans-serif";
  legCols.forEach((c, l) => {
    const top = 2 + l * rowH;
    g.fillStyle = "#1d232b"; g.fillText(LEGS[l], 4, top + rowH * 0.7);
    for (let i = i0; i < i1; i++) {
      const xa = x(T[i]), xb = x(T[i + 1]);
      if (c.sched[i] > 0.5) { g.fillStyle = "#b9d2f5"; g.fillRect(xa, top + 1, xb - xa + 0.5, rowH * 0.45); }
      if (c.fn[i] > META.contact_force_threshold) { g.fillStyle = "#24476f"; g.fillRect(xa, top + rowH * 0.5, xb - xa + 0.5, rowH * 0.42); }
    }
  });
  eventLines(g, w, h, t0, t1, x);
  g.fillStyle = "#1f6feb"; g.fillRect(x(t) - 0.75, 0, 1.5, h);
}

// policy action heat map over the whole episode
const ACTION = META.policy ? META.action_names.map((_, k) => col(`action_${String(k).padStart(2, "0")}`)) : null;
let actionImage = null;
function drawAction(t) {
  const c = $("action");
  const [g, w, h] = fitCanvas(c);
  const pw = Math.max(1, Math.round(w - PAD_L - 4));
  if (!actionImage || actionImage.width !== pw) {
    actionImage = document.createElement("canvas");
    actionImage.width = pw; actionImage.height = ACTION.length;
    const ig = actionImage.getContext("2d");
    const img = ig.createImageData(pw, ACTION.length);
    for (let k = 0; k < ACTION.length; k++) {
      for (let px = 0; px < pw; px++) {
        const v = ACTION[k][nearest((px + 0.5) / pw * END)];
        const u = Math.max(-1, Math.min(1, Number.isFinite(v) ? v : 0));
        const o = 4 * (k * pw + px);
        img.data[o] = u > 0 ? 255 : Math.round(255 * (1 + u));
        img.data[o + 1] = Math.round(255 * (1 - Math.abs(u)));
        img.data[o + 2] = u < 0 ? 255 : Math.round(255 * (1 - u));
        img.data[o + 3] = 255;
      }
    }
    ig.putImageData(img, 0, 0);
  }
  g.clearRect(0, 0, w, h);
  g.imageSmoothingEnabled = false;
  g.drawImage(actionImage, PAD_L, 0, pw, h);
  g.fillStyle = "#46505c"; g.font = "9px system-ui, sans-serif";
  [[0, "v,ω"], [3, "forces"], [15, "footholds"], [23, "h"], [24, "θ̇"]].forEach(([k, s]) => g.fillText(s, 1, (k + 0.9) * h / ACTION.length));
  eventLines(g, w, h, 0, END, (tt) => xOf(tt, w));
  g.fillStyle = "#1d232b"; g.fillRect(xOf(t, w) - 0.75, 0, 1.5, h);
  const i = nearest(t);
  const top = ACTION.map((c, k) => [Math.abs(c[i]), k]).sort((p, q) => q[0] - p[0]).slice(0, 3);
  $("action-now").textContent = "largest now: " + top.map(([, k]) => `${META.action_names[k]} ${ACTION[k][i].toFixed(2)}`).join(" · ");
}
if (!ACTION) { $("action-panel").hidden = true; $("ov-action-label").hidden = true; }

// ---- header, timeline -------------------------------------------------------------------
{
  // Every name here comes from the data (a controller path, an instance, a cell, a fall
  // criterion): it reaches the page as text nodes only, never as markup.
  const m = META;
  const el = (tag, text, cls) => {
    const e = document.createElement(tag);
    e.textContent = String(text);
    if (cls) e.className = cls;
    return e;
  };
  const parts = [
    ["controller ", el("b", m.controller)],
    ["command v", el("sub", "x"), ` ${m.command[0].toFixed(2)} m/s, v`, el("sub", "y"),
      ` ${m.command[1].toFixed(2)} m/s, ω ${m.command[2].toFixed(2)} rad/s`],
    [`seed ${m.seed}`],
  ];
  if (m.push) parts.push(["push Δv", el("sub", "b"), ` (${m.push.dv_b.map((v) => v.toFixed(2)).join(", ")}) m/s at ${m.push.time.toFixed(3)} s (${String(m.push.mode).replace("_", " ")})`]);
  parts.push([m.fall ? el("span", `fell at ${m.fall.tick_time.toFixed(3)} s: ${m.fall.criterion}`, "fell") : el("span", `survived ${m.end_time.toFixed(2)} s`, "survived")]);
  if (m.eval) parts.push([`evaluation ${m.eval.instance}, ${m.eval.cell}, episode ${m.eval.episode}`]);
  const facts = $("facts");
  facts.replaceChildren();
  parts.forEach((nodes, k) => {
    if (k > 0) facts.append(" · ");
    facts.append(...nodes);
  });
  const mk = $("markers");
  const marker = (cls, tt, text) => {
    const d = document.createElement("div");
    d.className = `marker ${cls}`;
    const f = Math.min(1, Math.max(0, tt / (END || 1)));
    d.style.left = `${100 * f}%`;
    d.style.setProperty("--f", String(f));
    d.textContent = text;
    d.title = text;
    mk.appendChild(d);
  };
  if (m.push) marker("push", m.push.time, `push ${Math.hypot(...m.push.dv_b).toFixed(2)} m/s`);
  if (m.fall) marker("fall", m.fall.tick_time, `fall: ${m.fall.reason}`);
}
const scrub = $("scrub");
scrub.max = String(END);
const state = { t: 0, playing: false, speed: 1, last: null };
let dirty = true;
function setTime(t) {
  state.t = Math.min(END, Math.max(0, t));
  scrub.value = String(state.t);
  dirty = true;
}
function setPlaying(on) {
  if (on && state.t >= END - 1e-9) setTime(0);
  state.playing = on;
  state.last = null;
  $("play").textContent = on ? "❚❚" : "▶";
}
function stepFrame(dir) {
  setPlaying(false);
  const [i] = locate(state.t);
  const onFrame = state.t - T[i] < 1e-7;
  const j = dir > 0 ? i + 1 : (onFrame ? i - 1 : i);
  setTime(T[Math.min(N - 1, Math.max(0, j))]);
}
$("play").addEventListener("click", () => setPlaying(!state.playing));
$("prev").addEventListener("click", () => stepFrame(-1));
$("next").addEventListener("click", () => stepFrame(1));
$("speed").addEventListener("change", (e) => { state.speed = Number(e.target.value); });
scrub.addEventListener("input", () => { setPlaying(false); setTime(Number(scrub.value)); });
for (const id of ["ov-push", "ov-footholds", "ov-swing", "ov-forces", "ov-gait", "ov-action"]) {
  $(id).addEventListener("change", () => { dirty = true; });
}
window.addEventListener("keydown", (e) => {
  if (e.target.tagName === "SELECT") return;
  if (e.key === " ") { e.preventDefault(); setPlaying(!state.playing); }
  else if (e.key === "ArrowRight") { e.preventDefault(); stepFrame(1); }
  else if (e.key === "ArrowLeft") { e.preventDefault(); stepFrame(-1); }
  else if (e.key === "Home") setTime(0);
  else if (e.key === "End") setTime(END);
});
window.addEventListener("resize", () => { dirty = true; });

// ---- drawing ----------------------------------------------------------------------------
function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const size = renderer.getSize(new THREE.Vector2());
  if (size.x !== w || size.y !== h) {
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(1, h);
    camera.updateProjectionMatrix();
  }
}
/// Poses the scene, HUD and plots for time t and renders the 3-D view.
function draw(t) {
  const [i, a] = locate(t);
  poseBodies(i, a);
  poseOverlays(t, i, a);
  placeCamera();
  resize();
  renderer.render(scene, camera);
  const k = nearest(t);
  const b = bodyGroups[0].position;
  $("hud").textContent = `z ${b.z.toFixed(3)} m   roll ${lerp(col("roll"), i, a).toFixed(3)}   pitch ${lerp(col("pitch"), i, a).toFixed(3)} rad\n` +
    `v_x ${lerp(col("vx_h"), i, a).toFixed(2)} (cmd ${META.command[0].toFixed(2)})   v_y ${lerp(col("vy_h"), i, a).toFixed(2)} m/s`;
  $("clock").textContent = `t = ${t.toFixed(3)} s / ${END.toFixed(3)} s · frame ${k + 1}/${N}`;
  const banner = $("banner");
  if (META.fall && t >= META.fall.tick_time - 1e-9) {
    banner.hidden = false; banner.className = "fall";
    banner.textContent = `FELL at ${META.fall.tick_time.toFixed(3)} s: ${META.fall.criterion}`;
  } else if (push && t >= push.time - 1e-9 && t <= push.time + PUSH_SHOWN) {
    banner.hidden = false; banner.className = "push";
    banner.textContent = `push Δv = ${Math.hypot(...push.dv_b).toFixed(2)} m/s (body (${push.dv_b.map((v) => v.toFixed(2)).join(", ")}))`;
  } else {
    banner.hidden = true;
  }
  for (const p of plots) p(t);
  $("gait-panel").hidden = !$("ov-gait").checked;
  if ($("ov-gait").checked) drawGait(t);
  if (ACTION) {
    $("action-panel").hidden = !$("ov-action").checked;
    if ($("ov-action").checked) drawAction(t);
  }
}
function frameLoop(now) {
  if (state.playing) {
    if (state.last !== null) setTime(state.t + ((now - state.last) / 1000) * state.speed);
    state.last = now;
    if (state.t >= END) setPlaying(false);
  }
  if (dirty) { dirty = false; draw(state.t); }
  requestAnimationFrame(frameLoop);
}

// ---- self-test (?selftest): checks what a person would see, results into #selftest-result --
function readPixels() {
  draw(state.t);
  const gl = renderer.getContext();
  const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
  const px = new Uint8Array(w * h * 4);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
  return px;
}
function changed(p, q) {
  let n = 0;
  for (let k = 0; k < p.length; k += 4) {
    if (Math.abs(p[k] - q[k]) + Math.abs(p[k + 1] - q[k + 1]) + Math.abs(p[k + 2] - q[k + 2]) > 30) n++;
  }
  return n;
}
function colours(p) {
  const seen = new Set();
  for (let k = 0; k < p.length; k += 4 * 7) seen.add((p[k] >> 4) << 8 | (p[k + 1] >> 4) << 4 | (p[k + 2] >> 4));
  return seen.size;
}
/// Pixels the robot (or another object) contributes: the view with it minus the view without.
function contribution(obj) {
  const withIt = readPixels();
  const was = obj.visible;
  obj.visible = false;
  renderer.render(scene, camera);
  const gl = renderer.getContext();
  const without = new Uint8Array(withIt.length);
  gl.readPixels(0, 0, gl.drawingBufferWidth, gl.drawingBufferHeight, gl.RGBA, gl.UNSIGNED_BYTE, without);
  obj.visible = was;
  return [changed(withIt, without), colours(withIt)];
}
function selftest() {
  const r = { frames: N, end_time: END, columns: COLS.columns.length + 1 };
  const gl = renderer.getContext();
  setTime(0);
  [r.robot_pixels_t0, r.colours_t0] = contribution(robot);
  r.canvas = [gl.drawingBufferWidth, gl.drawingBufferHeight];
  r.base_z_t0 = bodyGroups[0].position.z;
  if (push) {
    setTime(push.time + 0.05);
    draw(state.t);
    r.onset_t = state.t;
    [r.robot_pixels_onset, r.colours_onset] = contribution(robot);
    r.push_arrow_visible = pushArrow.visible;
    r.push_arrow_pixels = pushArrow.visible ? contribution(pushArrow)[0] : 0;
  }
  // seek with the timeline as a person would: move the slider to a frame's time
  const k = Math.floor(N / 2);
  scrub.value = String(T[k]);
  scrub.dispatchEvent(new Event("input", { bubbles: true }));
  draw(state.t);
  r.seek = { requested: T[k], time: state.t, frame: nearest(state.t),
    base_x_expected: col("base_x_w")[k], base_x_shown: bodyGroups[0].position.x,
    clock: $("clock").textContent };
  $("next").click();
  r.step_next = { from: T[k], to: state.t, expected: T[k + 1] };
  $("prev").click();
  $("prev").click();
  r.step_prev = { to: state.t, expected: T[k - 1] };
  // playback: two simulated animation frames 0.25 s apart at 2×
  setTime(0);
  $("speed").value = "2";
  $("speed").dispatchEvent(new Event("change"));
  setPlaying(true);
  frameLoopStep(1000);
  frameLoopStep(1250);
  r.play = { time: state.t, expected: Math.min(END, 0.5), playing: state.playing };
  setPlaying(false);
  setTime(END);
  draw(state.t);
  r.banner_at_end = $("banner").hidden ? "" : $("banner").textContent;
  r.overlays = { footholds: footholdMarks.length, forces: forceArrows.length, action: !!ACTION };
  // what the header shows, and whether anything from the data became an element
  const facts = $("facts");
  r.header = { text: facts.textContent, tags: [...facts.querySelectorAll("*")].map((e) => e.tagName.toLowerCase()) };
  r.injected = {
    elements: document.querySelectorAll("img, u, iframe, object, embed, svg, [onerror], [onload]").length,
    scripts: document.scripts.length,
  };
  r.errors = window.__replayErrors.slice();
  const out = $("selftest-result");
  out.textContent = JSON.stringify(r);
  out.hidden = false;
  document.title = "selftest done";
}
function frameLoopStep(now) {
  if (state.playing) {
    if (state.last !== null) setTime(state.t + ((now - state.last) / 1000) * state.speed);
    state.last = now;
  }
  draw(state.t);
}

const t0 = Number(PARAMS.get("t"));
setTime(Number.isFinite(t0) ? t0 : 0);
if (SELFTEST) {
  selftest();
} else {
  setPlaying(!PARAMS.has("paused"));
  requestAnimationFrame(frameLoop);
}
