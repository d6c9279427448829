// The cellseq 3-D view: draws the scene document of service/web/view3d/scene.py with three.js.
// Robot frame poses come precomputed per sample (pinocchio on the Python side); this file
// only interpolates them, so the view shows what the planner's kinematics say.
import * as THREE from "three";
import { OrbitControls } from "three/addons/OrbitControls.js";
import { CSS2DObject, CSS2DRenderer } from "three/addons/CSS2DRenderer.js";

const KIND_COLORS = {
  approach: "#2e9e4f",
  retreat: "#e07b24",
  transit: "#2f6fd0",
  tool_change: "#9b4dca",
  view: "#0f9b9b", // a stop where the cameras look (active views)
};
const OTHER_KIND = "#5a6270"; // a segment kind this view does not know
const VOXEL_COLORS = { occupied: "#e8772e", unknown: "#7a6fd6" };
const SPEEDS = [0.25, 0.5, 1, 2, 4];

async function unpack() {
  const text = document.getElementById("cellseq-scene").textContent.trim();
  const response = await fetch("data:application/octet-stream;base64," + text);
  const stream = response.body.pipeThrough(new DecompressionStream("gzip"));
  const buffer = await new Response(stream).arrayBuffer();
  const length = new DataView(buffer).getUint32(0, true);
  const doc = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, length)));
  const base = 4 + length;
  const types = { float32: Float32Array, uint16: Uint16Array, uint32: Uint32Array };
  const array = (ref) => new types[ref.dtype](buffer, base + ref.offset, ref.count);
  return { doc, array };
}

function matrix(values) {
  return new THREE.Matrix4().fromArray(values);
}

function material(color, options = {}) {
  return new THREE.MeshStandardMaterial({
    color,
    flatShading: true,
    roughness: 0.75,
    metalness: 0.05,
    side: THREE.DoubleSide,
    ...options,
  });
}

function label(text, className, title) {
  const div = document.createElement("div");
  div.className = className;
  div.textContent = text;
  if (title) div.title = title;
  return new CSS2DObject(div);
}

class View {
  constructor(doc, array) {
    this.doc = doc;
    this.array = array;
    this.time = 0;
    this.playing = false;
    this.speed = 1;
    this.layers = {};
    this.geometries = doc.meshes.map((m) => {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(array(m.positions), 3));
      g.setIndex(new THREE.BufferAttribute(array(m.indices), 1));
      g.computeBoundingSphere();
      return g;
    });
    this.setUpRenderer();
    this.addCell();
    this.addRobot();
    this.addTasks();
    this.addPath();
    this.addVoxels();
    this.addSensors();
    this.addMarks();
    this.buildPanel();
    this.buildTimeline();
    this.seek(0);
  }

  layer(name, visible = true) {
    const group = new THREE.Group();
    group.name = name;
    group.visible = visible;
    this.scene.add(group);
    this.layers[name] = group;
    return group;
  }

  setUpRenderer() {
    THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
    const host = document.getElementById("view");
    this.host = host;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    host.appendChild(this.renderer.domElement);
    this.labels = new CSS2DRenderer();
    this.labels.domElement.style.position = "absolute";
    this.labels.domElement.style.top = "0";
    this.labels.domElement.style.pointerEvents = "none";
    host.appendChild(this.labels.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color("#eef1f4");
    this.scene.add(new THREE.HemisphereLight("#ffffff", "#8a8f96", 2.2));
    const sun = new THREE.DirectionalLight("#ffffff", 1.6);
    sun.position.set(2, -3, 5);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(4, 40, "#b9c0c8", "#d5dadf");
    grid.rotation.x = Math.PI / 2;
    this.scene.add(grid);
    this.scene.add(new THREE.AxesHelper(0.3));
    const target = new THREE.Vector3(...this.doc.bounds.target);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
    this.camera.position.copy(target).add(new THREE.Vector3(1.1, -1.4, 0.9));
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.copy(target);
    this.controls.update();
    this.controls.addEventListener("change", () => (this.dirty = true));
    this.home = { position: this.camera.position.clone(), target: target.clone() };
    this.resize();
    window.addEventListener("resize", () => this.resize());
    this.tip = document.createElement("div");
    this.tip.id = "tip";
    host.appendChild(this.tip);
    const ray = new THREE.Raycaster();
    this.renderer.domElement.addEventListener("pointermove", (e) => {
      const r = this.renderer.domElement.getBoundingClientRect();
      const at = new THREE.Vector2(
        ((e.clientX - r.left) / r.width) * 2 - 1,
        -((e.clientY - r.top) / r.height) * 2 + 1,
      );
      ray.setFromCamera(at, this.camera);
      const hit = ray.intersectObjects(this.pickable(), false)[0];
      this.tip.textContent = hit ? this.nameOf(hit.object) : "";
      this.tip.style.left = `${e.clientX - r.left + 12}px`;
      this.tip.style.top = `${e.clientY - r.top + 12}px`;
    });
  }

  // Meshes the pointer can name: the robot, the tool and the cell's bodies, when shown.
  pickable() {
    const names = ["robot", "tool", "part", "obstacles", "hidden", "annotations"];
    const out = [];
    for (const n of names) {
      if (!this.layers[n] || !this.layers[n].visible) continue;
      this.layers[n].traverseVisible((o) => o.isMesh && out.push(o));
    }
    return out;
  }

  nameOf(object) {
    let o = object;
    while (o && !o.userData.label) o = o.parent;
    return o ? o.userData.label : "";
  }

  resetCamera() {
    this.camera.position.copy(this.home.position);
    this.controls.target.copy(this.home.target);
    this.controls.update();
    this.dirty = true;
  }

  resize() {
    const w = this.host.clientWidth;
    const h = this.host.clientHeight;
    this.renderer.setSize(w, h);
    this.labels.setSize(w, h);
    this.camera.aspect = w / Math.max(h, 1);
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  setLayer(name, visible) {
    this.layers[name].visible = visible; // CSS2DRenderer hides the labels of hidden groups
    this.dirty = true;
  }

  // The screen rectangle (CSS pixels in the view) that the named layers cover now.
  screenBox(names) {
    const box = new THREE.Box3();
    for (const name of names) box.expandByObject(this.layers[name], true);
    const r = this.renderer.domElement.getBoundingClientRect();
    const out = { left: Infinity, top: Infinity, right: -Infinity, bottom: -Infinity };
    for (let k = 0; k < 8; k++) {
      const v = new THREE.Vector3(
        k & 1 ? box.max.x : box.min.x,
        k & 2 ? box.max.y : box.min.y,
        k & 4 ? box.max.z : box.min.z,
      ).project(this.camera);
      const x = ((v.x + 1) / 2) * r.width;
      const y = ((1 - v.y) / 2) * r.height;
      out.left = Math.min(out.left, x);
      out.right = Math.max(out.right, x);
      out.top = Math.min(out.top, y);
      out.bottom = Math.max(out.bottom, y);
    }
    return out;
  }

  mesh(id, color, options) {
    return new THREE.Mesh(this.geometries[id], material(color, options));
  }

  addCell() {
    const groups = {
      part: this.layer("part"),
      obstacle: this.layer("obstacles"),
      hidden: this.layer("hidden"),
      annotations: this.layer("annotations"),
    };
    for (const body of this.doc.bodies) {
      const hidden = body.kind === "hidden";
      const annotation = !["part", "obstacle", "hidden"].includes(body.kind);
      const see = hidden || annotation;
      const m = this.mesh(body.mesh, body.color, see ? { transparent: true, opacity: 0.45 } : {});
      m.matrixAutoUpdate = false;
      m.matrix.copy(matrix(body.matrix));
      m.name = body.name;
      m.userData.label = `${body.name} (${body.kind.replace("_", " ")})`;
      const group = annotation ? groups.annotations : groups[body.kind];
      group.add(m);
      if (see) {
        const edges = new THREE.LineSegments(
          new THREE.EdgesGeometry(this.geometries[body.mesh], 30),
          new THREE.LineBasicMaterial({ color: body.color }),
        );
        edges.matrixAutoUpdate = false;
        edges.matrix.copy(m.matrix);
        group.add(edges);
      }
    }
  }

  addRobot() {
    const robot = this.layer("robot");
    this.frames = this.doc.frames.map((name) => {
      const g = new THREE.Group();
      g.name = name;
      g.userData.label = `${name} (robot)`;
      robot.add(g);
      return g;
    });
    for (const part of this.doc.robot_meshes) {
      this.frames[part.frame].add(this.mesh(part.mesh, part.color));
    }
    const tools = this.layer("tool");
    this.tools = {};
    for (const tool of this.doc.tools) {
      const g = new THREE.Group();
      g.name = tool.name;
      g.userData.label = `${tool.name} (tool)`;
      for (const shape of tool.shapes) {
        const m = this.mesh(shape.mesh, tool.color);
        m.matrixAutoUpdate = false;
        m.matrix.copy(matrix(shape.matrix));
        g.add(m);
      }
      const tcp = new THREE.AxesHelper(0.04);
      tcp.matrixAutoUpdate = false;
      tcp.matrix.copy(matrix(tool.tcp));
      g.add(tcp);
      this.tools[tool.name] = g;
      tools.add(g);
    }
    const plan = this.doc.plan;
    this.times = this.array(plan.times);
    this.positions = this.array(plan.positions);
    this.quaternions = this.array(plan.quaternions);
    this.segments = plan.segments;
    this.duration = plan.duration;
    this.q = this.array(plan.q);
  }

  addTasks() {
    const markers = this.layer("tasks");
    const labels = this.layer("labels");
    const ball = new THREE.SphereGeometry(0.006, 12, 8);
    this.done = {};
    for (const s of this.segments) if (s.kind === "approach") this.done[s.end] = s.t1;
    this.taskLabels = [];
    for (const task of this.doc.tasks) {
      const p = new THREE.Vector3(...task.position);
      const m = new THREE.Mesh(ball, new THREE.MeshBasicMaterial({ color: task.color }));
      m.position.copy(p);
      markers.add(m);
      const n = new THREE.Vector3(...task.normal).multiplyScalar(0.03).add(p);
      markers.add(
        new THREE.Line(
          new THREE.BufferGeometry().setFromPoints([p, n]),
          new THREE.LineBasicMaterial({ color: task.color }),
        ),
      );
      const text = task.number ? String(task.number) : task.id;
      const where = task.number ? `#${task.number}: ` : "";
      const l = label(text, "task-label", `${where}${task.id} (${task.kind}, ${task.tool})`);
      l.position.copy(n);
      labels.add(l);
      this.taskLabels.push({ task, element: l.element });
    }
  }

  addPath() {
    const path = this.layer("path");
    if (!this.doc.plan.tcp) return;
    const tcp = this.array(this.doc.plan.tcp);
    for (const s of this.segments) {
      const points = [];
      for (let i = s.first; i <= s.last; i++) {
        points.push(new THREE.Vector3(tcp[3 * i], tcp[3 * i + 1], tcp[3 * i + 2]));
      }
      if (points.length < 2) continue;
      const color = KIND_COLORS[s.kind] || OTHER_KIND;
      path.add(
        new THREE.Line(
          new THREE.BufferGeometry().setFromPoints(points),
          new THREE.LineBasicMaterial({ color }),
        ),
      );
    }
  }

  addVoxels() {
    const voxels = this.doc.voxels;
    if (!voxels) return;
    const size = voxels.size;
    const box = new THREE.BoxGeometry(size * 0.94, size * 0.94, size * 0.94);
    const origin = new THREE.Vector3(...voxels.origin);
    for (const layer of voxels.layers) {
      // Unknown space fills the cell: off at first, one click away.
      const group = this.layer(`voxels: ${layer.name}`, layer.name !== "unknown");
      const ijk = this.array(layer.ijk);
      const n = ijk.length / 3;
      if (n === 0) continue;
      const color = VOXEL_COLORS[layer.name] || "#777777";
      const opacity = layer.name === "unknown" ? 0.22 : 0.85;
      const m = new THREE.InstancedMesh(
        box,
        material(color, { transparent: true, opacity, depthWrite: layer.name !== "unknown" }),
        n,
      );
      const at = new THREE.Matrix4();
      for (let k = 0; k < n; k++) {
        at.makeTranslation(
          origin.x + (ijk[3 * k] + 0.5) * size,
          origin.y + (ijk[3 * k + 1] + 0.5) * size,
          origin.z + (ijk[3 * k + 2] + 0.5) * size,
        );
        m.setMatrixAt(k, at);
      }
      m.computeBoundingSphere();
      group.add(m);
    }
  }

  addSensors() {
    const group = this.layer("cameras", false);
    this.carried = [];
    for (const s of this.doc.sensors) {
      const depth = Math.min(0.25, s.range[1]);
      const x = Math.tan((s.fov_deg[0] * Math.PI) / 360) * depth;
      const y = Math.tan((s.fov_deg[1] * Math.PI) / 360) * depth;
      const o = new THREE.Vector3(0, 0, 0);
      const corners = [
        [x, y],
        [-x, y],
        [-x, -y],
        [x, -y],
      ].map(([a, b]) => new THREE.Vector3(a, b, depth));
      const pts = [];
      for (let k = 0; k < 4; k++) pts.push(o, corners[k], corners[k], corners[(k + 1) % 4]);
      const lines = new THREE.LineSegments(
        new THREE.BufferGeometry().setFromPoints(pts),
        new THREE.LineBasicMaterial({ color: "#3c4654" }),
      );
      lines.matrixAutoUpdate = false;
      lines.matrix.copy(matrix(s.matrix));
      lines.name = s.name;
      if (s.frame === null) {
        group.add(lines);
      } else {
        // Carried by a robot link: follows that frame (see seek).
        const carrier = new THREE.Group();
        carrier.add(lines);
        group.add(carrier);
        this.carried.push({ carrier, frame: this.frames[s.frame] });
      }
    }
  }

  addMarks() {
    const v = this.doc.validation;
    const group = this.layer("validation marks");
    if (!v) return;
    if (v.closest) {
      const [a, b] = v.closest.points.map((p) => new THREE.Vector3(...p));
      const dot = new THREE.SphereGeometry(0.007, 12, 8);
      const color = "#d89a00";
      for (const p of [a, b]) {
        const m = new THREE.Mesh(dot, new THREE.MeshBasicMaterial({ color }));
        m.position.copy(p);
        group.add(m);
      }
      group.add(
        new THREE.Line(
          new THREE.BufferGeometry().setFromPoints([a, b]),
          new THREE.LineBasicMaterial({ color }),
        ),
      );
      const mm = (v.closest.distance * 1000).toFixed(1);
      const l = label(`${mm} mm`, "mark-label closest", `${v.closest.a} ↔ ${v.closest.b}`);
      l.position.copy(a).lerp(b, 0.5);
      group.add(l);
    }
    const dot = new THREE.SphereGeometry(0.012, 14, 10);
    for (const c of v.collisions) {
      const m = new THREE.Mesh(dot, new THREE.MeshBasicMaterial({ color: "#d0021b" }));
      m.position.set(...c.point);
      group.add(m);
      const what = `${c.a} ↔ ${c.b}${c.hidden ? " (hidden)" : ""}`;
      const l = label("✕", "mark-label collision", `${what}, t = ${c.t_start.toFixed(2)} s`);
      l.position.set(...c.point);
      group.add(l);
    }
  }

  buildPanel() {
    const panel = document.getElementById("panel");
    const d = this.doc;
    const add = (tag, text, className) => {
      const e = document.createElement(tag);
      if (text !== undefined) e.textContent = text;
      if (className) e.className = className;
      panel.appendChild(e);
      return e;
    };
    add("h1", d.cell);
    add("div", `${d.robot} · part ${d.part}`, "muted");
    if (this.segments.length) {
      const tasks = this.segments.filter((s) => s.kind === "approach").length;
      add("div", `${tasks} tasks, ${this.segments.length} segments, ${this.duration.toFixed(1)} s`);
    } else {
      add("div", "no plan: the robot at home", "muted");
    }
    const v = d.validation;
    if (v) {
      add("h2", "Validation (ground truth)");
      add("div", v.valid ? "valid" : "invalid", `verdict ${v.valid ? "valid" : "invalid"}`);
      if (v.closest) {
        const row = add("div");
        row.append(`closest ${(v.closest.distance * 1000).toFixed(1)} mm: ${v.closest.a} ↔ ${v.closest.b} at `);
        row.appendChild(this.timeLink(v.closest.t));
      } else if (v.clearance_pair) {
        add("div", `closest: ${v.clearance_pair} (in contact)`);
      }
      if (v.collisions_total) {
        add("div", `${v.collisions_total} collisions`, "verdict invalid");
        const list = add("ul");
        for (const c of v.collisions) {
          const li = document.createElement("li");
          li.append(this.timeLink(c.t_start), ` ${c.a} ↔ ${c.b}${c.hidden ? " (hidden obstacle)" : ""}`);
          list.appendChild(li);
        }
      }
      if (v.limits.length) {
        const list = add("ul");
        for (const c of v.limits) {
          const li = document.createElement("li");
          // Position's ratio is 1 + the excursion past a limit over the joint's range.
          const text =
            c.quantity === "position"
              ? c.ratio <= 1
                ? "positions within the limits"
                : `position ${(100 * (c.ratio - 1)).toFixed(1)} % of the range past a limit on ${c.joint} at `
              : `${c.quantity} ${(100 * c.ratio).toFixed(0)} % of its limit on ${c.joint} at `;
          li.append(text);
          if (!(c.quantity === "position" && c.ratio <= 1)) li.append(this.timeLink(c.t));
          if (!c.holds) li.className = "verdict invalid";
          list.appendChild(li);
        }
      }
      if (v.problems.length) {
        const list = add("ul");
        for (const p of v.problems) {
          const li = document.createElement("li");
          li.textContent = p;
          list.appendChild(li);
        }
      }
    }
    const plan = d.plan;
    add("h2", "Joints (rad)");
    const table = add("div");
    table.className = "joints";
    this.jointCells = plan.joints.map((name, k) => {
      const row = document.createElement("div");
      const label = document.createElement("span");
      label.textContent = name;
      const value = document.createElement("span");
      value.className = "value";
      row.title = `limits [${plan.lower[k].toFixed(3)}, ${plan.upper[k].toFixed(3)}]`;
      row.append(label, value);
      table.appendChild(row);
      return value;
    });
    add("h2", "Show");
    const names = {
      robot: "robot",
      tool: "tool",
      part: "part",
      obstacles: "obstacles (CAD)",
      hidden: "hidden obstacles (ground truth; the planner never saw them)",
      annotations: "annotations",
      tasks: "tasks",
      labels: this.segments.length ? "task numbers (plan order)" : "task ids",
      path: "tool path",
      cameras: "cameras",
      "validation marks": "closest approach and collisions",
    };
    for (const [key, group] of Object.entries(this.layers)) {
      if (!group.children.length) continue;
      let text = names[key] || key;
      if (key.startsWith("voxels: ")) {
        const layer = d.voxels.layers.find((l) => `voxels: ${l.name}` === key);
        const how = layer.avoided ? "avoided" : "not avoided";
        text = `voxels ${layer.name} (${layer.count}, ${how})`;
      }
      const row = add("label");
      const box = document.createElement("input");
      box.type = "checkbox";
      box.checked = group.visible;
      box.dataset.layer = key;
      box.onchange = () => this.setLayer(key, box.checked);
      row.append(box, text);
    }
    if (d.voxels && d.voxels.note) add("div", d.voxels.note, "muted");
    add("h2", "Segments");
    const kinds = new Set([...Object.keys(KIND_COLORS), ...this.segments.map((s) => s.kind)]);
    for (const kind of kinds) {
      const color = KIND_COLORS[kind] || OTHER_KIND;
      const row = add("label");
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = color;
      row.append(sw, kind.replace("_", " "));
    }
    add("h2", "Tools");
    for (const tool of d.tools) {
      const row = add("label");
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = tool.color;
      row.append(sw, tool.name);
    }
    add("h2", "Keys");
    add("div", "drag: orbit · right-drag: pan · wheel: zoom · c: camera back · space: play/pause · ←/→: a segment · point at a body for its name", "muted");
    if (Object.keys(d.sources).length) {
      add("h2", "Files");
      for (const [k, f] of Object.entries(d.sources)) add("div", `${k}: ${f}`, "muted");
    }
  }

  buildTimeline() {
    const bar = document.getElementById("timeline");
    const controls = document.createElement("div");
    controls.className = "controls";
    this.button = document.createElement("button");
    this.button.textContent = "play";
    this.button.onclick = () => (this.playing ? this.pause() : this.play());
    const speed = document.createElement("select");
    for (const s of SPEEDS) {
      const o = document.createElement("option");
      o.value = String(s);
      o.textContent = `${s}×`;
      o.selected = s === 1;
      speed.appendChild(o);
    }
    speed.onchange = () => (this.speed = Number(speed.value));
    this.clock = document.createElement("span");
    this.clock.className = "clock";
    this.now = document.createElement("span");
    this.now.className = "now";
    controls.append(this.button, speed, this.clock, this.now);
    const track = document.createElement("div");
    track.className = "track";
    const total = Math.max(this.duration, 1e-9);
    for (const s of this.segments) {
      const div = document.createElement("div");
      div.style.left = `${(100 * s.t0) / total}%`;
      div.style.width = `${(100 * (s.t1 - s.t0)) / total}%`;
      div.style.background = KIND_COLORS[s.kind] || OTHER_KIND;
      div.title = `${s.kind} ${s.start} → ${s.end} (${s.tool})`;
      track.appendChild(div);
    }
    const v = this.doc.validation;
    const mark = (t, color, title) => {
      const div = document.createElement("div");
      div.className = "mark";
      div.style.left = `${(100 * t) / total}%`;
      div.style.background = color;
      div.title = title;
      track.appendChild(div);
    };
    if (v && v.closest) mark(v.closest.t, "#d89a00", "closest approach");
    if (v) for (const c of v.collisions) mark(c.t_start, "#d0021b", `collision ${c.a} ↔ ${c.b}`);
    this.slider = document.createElement("input");
    this.slider.type = "range";
    this.slider.min = "0";
    this.slider.max = String(this.duration);
    this.slider.step = "any";
    this.slider.oninput = () => {
      this.pause();
      this.seek(Number(this.slider.value));
    };
    bar.append(controls, track, this.slider);
    if (!this.segments.length) {
      this.button.disabled = true;
      this.slider.disabled = true;
    }
    window.addEventListener("keydown", (e) => {
      if (e.target.tagName === "INPUT" && e.target.type !== "checkbox") return;
      if (e.code === "KeyC") {
        this.resetCamera();
      } else if (e.code === "Space") {
        e.preventDefault();
        this.playing ? this.pause() : this.play();
      } else if (e.code === "ArrowRight" || e.code === "ArrowLeft") {
        const k = this.segmentAt(this.time);
        const next = e.code === "ArrowRight" ? k + 1 : this.time > this.segments[k].t0 + 1e-6 ? k : k - 1;
        const s = this.segments[Math.max(0, Math.min(this.segments.length - 1, next))];
        this.pause();
        this.seek(s.t0);
      }
    });
  }

  play() {
    if (!this.segments.length) return;
    if (this.time >= this.duration) this.seek(0);
    this.playing = true;
    this.last = performance.now();
    this.button.textContent = "pause";
  }

  pause() {
    this.playing = false;
    if (this.button) this.button.textContent = "play";
  }

  segmentAt(t) {
    let lo = 0;
    let hi = this.segments.length - 1;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (this.segments[mid].t0 <= t) lo = mid;
      else hi = mid - 1;
    }
    return lo;
  }

  /** A link that moves the robot to time t of the plan (validation marks). */
  timeLink(t) {
    const a = document.createElement("a");
    a.textContent = `t = ${t.toFixed(2)} s`;
    a.onclick = () => this.seek(t);
    return a;
  }

  seek(t) {
    this.time = Math.max(0, Math.min(this.duration, t));
    const times = this.times;
    let i = 0;
    let hi = times.length - 1;
    while (i < hi) {
      const mid = (i + hi + 1) >> 1;
      if (times[mid] <= this.time) i = mid;
      else hi = mid - 1;
    }
    const j = Math.min(i + 1, times.length - 1);
    const span = times[j] - times[i];
    const a = span > 0 ? (this.time - times[i]) / span : 0;
    const F = this.frames.length;
    const p0 = new THREE.Vector3();
    const p1 = new THREE.Vector3();
    const q0 = new THREE.Quaternion();
    const q1 = new THREE.Quaternion();
    for (let f = 0; f < F; f++) {
      const pi = 3 * (i * F + f);
      const pj = 3 * (j * F + f);
      p0.fromArray(this.positions, pi);
      p1.fromArray(this.positions, pj);
      q0.fromArray(this.quaternions, 4 * (i * F + f));
      q1.fromArray(this.quaternions, 4 * (j * F + f));
      this.frames[f].position.lerpVectors(p0, p1, a);
      this.frames[f].quaternion.slerpQuaternions(q0, q1, a);
    }
    const seg = this.segments.length ? this.segments[this.segmentAt(this.time)] : null;
    const tool = seg ? seg.tool : this.doc.plan.home_tool;
    const flange = this.frames[this.doc.flange];
    for (const [name, g] of Object.entries(this.tools)) {
      g.visible = name === tool;
      g.position.copy(flange.position);
      g.quaternion.copy(flange.quaternion);
    }
    for (const { carrier, frame } of this.carried) {
      carrier.position.copy(frame.position);
      carrier.quaternion.copy(frame.quaternion);
    }
    for (const { task, element } of this.taskLabels) {
      const done = task.id in this.done && this.done[task.id] <= this.time + 1e-9;
      const current = seg && seg.end === task.id && !done;
      element.classList.toggle("done", done);
      element.classList.toggle("current", !!current);
    }
    if (this.jointCells) {
      const n = this.jointCells.length;
      const { lower, upper } = this.doc.plan;
      this.jointCells.forEach((cell, k) => {
        const v = this.q[i * n + k] + a * (this.q[j * n + k] - this.q[i * n + k]);
        const near = Math.min(v - lower[k], upper[k] - v) < 0.05 * (upper[k] - lower[k]);
        cell.textContent = v.toFixed(3);
        cell.classList.toggle("near-limit", near);
      });
    }
    if (this.slider) this.slider.value = String(this.time);
    if (this.clock) this.clock.textContent = `${this.time.toFixed(2)} / ${this.duration.toFixed(2)} s`;
    if (this.now) {
      const k = seg ? this.segmentAt(this.time) : -1;
      this.now.textContent = seg
        ? `segment ${k + 1}/${this.segments.length}: ${seg.kind.replace("_", " ")} ${seg.start} → ${seg.end} (${seg.tool}${seg.planner ? ", " + seg.planner : ""})`
        : "";
    }
    this.dirty = true;
  }

  // Draws only when something changed: a software-rendered page stays idle when still.
  frame(now) {
    if (this.playing) {
      const dt = (now - this.last) / 1000;
      this.last = now;
      const t = this.time + dt * this.speed;
      this.seek(t);
      if (t >= this.duration) this.pause();
    }
    this.controls.update();
    if (!this.dirty) return;
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.labels.render(this.scene, this.camera);
    this.rendered = (this.rendered || 0) + 1;
  }
}

async function main() {
  const status = document.getElementById("status");
  try {
    const { doc, array } = await unpack();
    const view = new View(doc, array);
    view.dirty = true;
    const loop = (now) => {
      view.frame(now);
      requestAnimationFrame(loop);
    };
    view.frame(performance.now());
    status.remove();
    requestAnimationFrame(loop);
    // For scripts and tests: seek, play, pause; ``ready`` once the first frame is drawn.
    window.cellseqView = {
      ready: true,
      duration: view.duration,
      segments: view.segments.length,
      time: () => view.time,
      rendered: () => view.rendered,
      seek: (t) => {
        view.pause();
        view.seek(t);
        view.frame(performance.now());
      },
      play: () => view.play(),
      pause: () => view.pause(),
      layers: () => Object.keys(view.layers),
      show: (name, visible) => {
        view.setLayer(name, visible);
        const box = document.querySelector(`input[data-layer="${name}"]`);
        if (box) box.checked = visible;
        view.frame(performance.now());
      },
      screenBox: (names) => view.screenBox(names),
    };
    document.body.dataset.ready = "true";
  } catch (e) {
    status.textContent = `cannot show the scene: ${e.message}`;
    status.className = "error";
    throw e;
  }
}

main();
