// One graspability map in one canvas: the object, the valid voxels as spheres coloured by
// a metric (thesis Fig. 4.4-4.6), the approach arrows of a picked voxel and the hand at
// a picked pose's q_goal with its contacts. Everything is in the object frame O.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { colorAt } from './colors.js';
import { linkPosesInPalm, prepareHand } from './kinematics.js';

const kMetricKeys = ['count', 'icr', 'epsilon', 'weight'];
const kClickSlopPx = 5;

// The range of each metric over the valid voxels.
export function metricRanges(map) {
  const out = {};
  for (const k of kMetricKeys) {
    const a = map.voxels[k];
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < a.length; ++i) {
      lo = Math.min(lo, a[i]);
      hi = Math.max(hi, a[i]);
    }
    out[k] = a.length ? { min: lo, max: hi } : { min: 0, max: 0 };
  }
  return out;
}

// The voxels drawn for a threshold: the metric is at least min_share of its maximum over
// the valid voxels (the rule of `graspmap export --ply --min-share`; thesis Fig. 4.4 shows
// the voxels with at least 30 % or 70 % of the maximal count).
export function voxelsAbove(map, metric, share) {
  const a = map.voxels[metric];
  let hi = 0;
  for (let i = 0; i < a.length; ++i) hi = Math.max(hi, a[i]);
  const shown = [];
  for (let i = 0; i < a.length; ++i) if (a[i] >= share * hi) shown.push(i);
  return shown;
}

export class MapView {
  constructor(container, map, options) {
    this.container = container;
    this.map = map;
    this.metric = options.color || 'count';
    this.colormap = options.colormap || 'jet';
    this.share = options.min_share || 0;
    this.ranges = metricRanges(map);
    this.selectedVoxel = -1;
    this.selectedPose = -1;
    this.listeners = [];
    this.hand = map.hand_model ? prepareHand(map.hand_model) : null;

    const width = container.clientWidth || 800, height = container.clientHeight || 600;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setSize(width, height);
    this.renderer.setClearColor(0xffffff, 1);
    container.appendChild(this.renderer.domElement);

    this.scene = new THREE.Scene();
    const up = new THREE.Vector3(...map.up);
    this.camera = new THREE.PerspectiveCamera(35, width / height, 0.001, 100);
    this.camera.up.copy(up);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x707070, 0.9));
    const sun = new THREE.DirectionalLight(0xffffff, 1.3);
    this.scene.add(sun);
    this.sun = sun;

    this.buildObject();
    this.buildVoxels();
    this.arrows = new THREE.Group();
    this.handGroup = new THREE.Group();
    this.scene.add(this.arrows, this.handGroup);

    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.copy(this.center);
    this.setCamera(options.camera || {});
    this.controls.addEventListener('change', () => this.render());
    this.installPicking();
    this.update();
  }

  // Camera from azimuth and elevation (degrees, about the up axis -gravity) and a
  // distance (m); the default distance frames every valid voxel.
  setCamera({ azimuth = 35, elevation = 25, distance = null }, target = this.center) {
    const up = this.camera.up.clone().normalize();
    const ref = Math.abs(up.x) < 0.9 ? new THREE.Vector3(1, 0, 0) : new THREE.Vector3(0, 1, 0);
    const e1 = ref.sub(up.clone().multiplyScalar(ref.dot(up))).normalize();
    const e2 = up.clone().cross(e1);
    const az = (azimuth * Math.PI) / 180, el = (elevation * Math.PI) / 180;
    const dir = e1.multiplyScalar(Math.cos(el) * Math.cos(az)).add(e2.multiplyScalar(Math.cos(el) * Math.sin(az)))
      .add(up.clone().multiplyScalar(Math.sin(el)));
    // The sphere fits the narrower of the two fields of view.
    const half = Math.min(this.camera.fov / 2, (Math.atan(Math.tan((this.camera.fov * Math.PI) / 360) * this.camera.aspect) * 180) / Math.PI);
    const d = distance || (1.02 * this.extent) / Math.sin((half * Math.PI) / 180);
    this.controls.target.copy(target);
    this.camera.position.copy(target).add(dir.multiplyScalar(d));
    this.camera.near = d / 100;
    this.camera.far = d * 10;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  buildObject() {
    const m = this.map.object_mesh;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(m.vertices, 3));
    g.setIndex(new THREE.BufferAttribute(m.triangles, 1));
    g.computeVertexNormals();
    g.computeBoundingSphere();
    const mesh = new THREE.Mesh(g, new THREE.MeshStandardMaterial({ color: 0xb8b8b0, roughness: 0.7, metalness: 0.0, side: THREE.DoubleSide }));
    this.scene.add(mesh);
    this.objectMesh = mesh;
    // Frame the object and every valid voxel: the bounding sphere about the CM.
    this.center = new THREE.Vector3(...this.map.com_O);
    let r2 = 0;
    for (const a of [m.vertices, this.map.voxels.center])
      for (let i = 0; i < a.length; i += 3) {
        const dx = a[i] - this.center.x, dy = a[i + 1] - this.center.y, dz = a[i + 2] - this.center.z;
        r2 = Math.max(r2, dx * dx + dy * dy + dz * dz);
      }
    this.extent = Math.max(Math.sqrt(r2) + this.map.resolution * 0.3, 0.05);
  }

  buildVoxels() {
    const n = this.map.voxels.index.length;
    // Coarser spheres for big maps: 10,000 voxels at 14 x 10 segments are 2.8 M triangles
    // a frame, slow in software WebGL (headless Chromium for --png takes seconds).
    const [ws, hs] = n > 5000 ? [8, 6] : n > 1500 ? [10, 8] : [14, 10];
    const geom = new THREE.SphereGeometry(this.map.resolution * 0.3, ws, hs);
    const mat = new THREE.MeshLambertMaterial({ color: 0xffffff });
    this.voxelMesh = new THREE.InstancedMesh(geom, mat, Math.max(1, n));
    this.voxelMesh.count = 0;
    this.voxelMesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    this.scene.add(this.voxelMesh);
    this.instanceVoxel = new Int32Array(Math.max(1, n));
    this.marker = new THREE.Mesh(new THREE.SphereGeometry(this.map.resolution * 0.45, 16, 12),
      new THREE.MeshBasicMaterial({ color: 0x000000, wireframe: true }));
    this.marker.visible = false;
    this.scene.add(this.marker);
  }

  onChange(f) {
    this.listeners.push(f);
  }

  emit() {
    for (const f of this.listeners) f(this);
  }

  setMetric(m) {
    if (!kMetricKeys.includes(m)) throw new Error(`metric ${m}; expected one of ${kMetricKeys.join(', ')}`);
    this.metric = m;
    this.update();
  }

  setColormap(c) {
    this.colormap = c;
    this.update();
  }

  setShare(s) {
    this.share = Math.min(1, Math.max(0, Number(s)));
    this.update();
  }

  // Colour range: the map's own, or one shared by several views (compare).
  range() {
    return (this.sharedRanges || this.ranges)[this.metric];
  }

  update() {
    const v = this.map.voxels;
    const shown = voxelsAbove(this.map, this.metric, this.share);
    const { min, max } = this.range();
    const m = new THREE.Matrix4();
    const color = new THREE.Color();
    const values = v[this.metric];
    shown.forEach((i, k) => {
      m.makeTranslation(v.center[3 * i], v.center[3 * i + 1], v.center[3 * i + 2]);
      this.voxelMesh.setMatrixAt(k, m);
      const [r, g, b] = colorAt(this.colormap, max > min ? (values[i] - min) / (max - min) : 1);
      color.setRGB(r, g, b, THREE.SRGBColorSpace);
      this.voxelMesh.setColorAt(k, color);
      this.instanceVoxel[k] = i;
    });
    this.voxelMesh.count = shown.length;
    this.voxelMesh.instanceMatrix.needsUpdate = true;
    if (this.voxelMesh.instanceColor) this.voxelMesh.instanceColor.needsUpdate = true;
    this.voxelMesh.computeBoundingSphere();
    this.drawnVoxels = shown.length;
    this.render();
    this.emit();
  }

  // Poses (rows of the embedded pose arrays) of valid voxel i.
  posesOf(i) {
    const f = this.map.voxels.first_pose;
    const rows = [];
    for (let r = f[i]; r < f[i + 1]; ++r) rows.push(r);
    return rows;
  }

  approachDirection(row) {
    const o = this.map.poses.orientation[row];
    const q = this.map.orientations;
    const quat = new THREE.Quaternion(q[4 * o + 1], q[4 * o + 2], q[4 * o + 3], q[4 * o]);
    return new THREE.Vector3(...this.map.approach_axis_P).applyQuaternion(quat).normalize();
  }

  voxelCenter(i) {
    const c = this.map.voxels.center;
    return new THREE.Vector3(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
  }

  selectVoxel(i) {
    this.clearGroup(this.arrows);
    this.clearGroup(this.handGroup);
    this.selectedPose = -1;
    this.selectedVoxel = i;
    this.marker.visible = i >= 0;
    if (i >= 0 && this.map.poses) {
      const origin = this.voxelCenter(i);
      this.marker.position.copy(origin);
      const eps = this.map.poses.epsilon;
      const rows = this.posesOf(i);
      let lo = Infinity, hi = -Infinity;
      for (const r of rows) {
        lo = Math.min(lo, eps[r]);
        hi = Math.max(hi, eps[r]);
      }
      const len = this.map.resolution * 2.2;
      for (const r of rows) {
        const [cr, cg, cb] = colorAt(this.colormap, hi > lo ? (eps[r] - lo) / (hi - lo) : 1);
        const arrow = new THREE.ArrowHelper(this.approachDirection(r), origin, len, new THREE.Color(cr, cg, cb), len * 0.3, len * 0.14);
        arrow.userData.row = r;
        arrow.traverse((o) => {
          o.userData.row = r;
        });
        this.arrows.add(arrow);
      }
    } else if (i >= 0) {
      this.marker.position.copy(this.voxelCenter(i));
    }
    this.render();
    this.emit();
  }

  selectPose(row) {
    this.clearGroup(this.handGroup);
    this.selectedPose = row;
    if (row >= 0) {
      const v = this.voxelOfPose(row);
      if (v !== this.selectedVoxel) {
        this.selectVoxel(v);
        this.selectedPose = row;
      }
      this.arrows.children.forEach((a) => a.setLength(this.map.resolution * (a.userData.row === row ? 3.2 : 2.2), this.map.resolution * 0.66, this.map.resolution * 0.31));
      this.drawHand(row);
      this.drawContacts(row);
    }
    this.render();
    this.emit();
  }

  voxelOfPose(row) {
    const f = this.map.voxels.first_pose;
    let lo = 0, hi = f.length - 2;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (f[mid] <= row) lo = mid;
      else hi = mid - 1;
    }
    return lo;
  }

  // X_OP of a pose: the orientation's R_OP at the voxel centre (store/SCHEMA.md), the palm
  // moved by palm_offset where coupled jaws centre the object (q_goal is there).
  handPose(row) {
    const o = this.map.poses.orientation[row];
    const q = this.map.orientations;
    const quat = new THREE.Quaternion(q[4 * o + 1], q[4 * o + 2], q[4 * o + 3], q[4 * o]);
    const p = this.voxelCenter(this.voxelOfPose(row)).clone();
    const off = this.map.poses.palm_offset;
    if (off) p.add(new THREE.Vector3(off[3 * row], off[3 * row + 1], off[3 * row + 2]));
    return new THREE.Matrix4().compose(p, quat, new THREE.Vector3(1, 1, 1));
  }

  jointValues(row) {
    const Q = this.map.joint_names.length;
    return Array.from(this.map.poses.q_goal.subarray(row * Q, (row + 1) * Q));
  }

  // Fingertip sphere centres in O at the pose's q_goal, one per finger of the hand.
  tipCenters(row = this.selectedPose) {
    if (!this.hand || row < 0) return [];
    const X_OP = this.handPose(row);
    const X = linkPosesInPalm(this.hand, this.jointValues(row));
    return this.hand.fingers.map((f) => {
      const p = new THREE.Vector3(...f.p_LC).applyMatrix4(X[f.tip_link]).applyMatrix4(X_OP);
      return [p.x, p.y, p.z];
    });
  }

  shapeGeometry(s) {
    if (s.geometry) return s.geometry;
    let g;
    if (s.kind === 'box') g = new THREE.BoxGeometry(s.size[0], s.size[1], s.size[2]);
    else if (s.kind === 'sphere') g = new THREE.SphereGeometry(s.size[0], 16, 12);
    else if (s.kind === 'cylinder') g = new THREE.CylinderGeometry(s.size[0], s.size[0], s.size[1], 20).rotateX(Math.PI / 2);  // URDF: along z
    else {
      g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(s.vertices, 3));
      g.setIndex(new THREE.BufferAttribute(s.triangles, 1));
      g.computeVertexNormals();
    }
    s.geometry = g;
    return g;
  }

  drawHand(row) {
    if (!this.hand) return;
    const X_OP = this.handPose(row);
    const X = linkPosesInPalm(this.hand, this.jointValues(row));
    const mat = new THREE.MeshStandardMaterial({ color: 0x4a78c2, roughness: 0.5, transparent: true, opacity: 0.55, side: THREE.DoubleSide, depthWrite: false });
    this.hand.links.forEach((link, l) => {
      for (const s of link.shapes) {
        const mesh = new THREE.Mesh(this.shapeGeometry(s), mat);
        mesh.matrixAutoUpdate = false;
        mesh.matrix.copy(X_OP).multiply(X[l]).multiply(s.X);
        mesh.userData.noPick = true;
        this.handGroup.add(mesh);
      }
    });
    const tipMat = new THREE.MeshBasicMaterial({ color: 0x1b3f7a, wireframe: true });
    const centers = this.tipCenters(row);
    this.hand.fingers.forEach((f, k) => {
      const c = centers[k];
      const s = new THREE.Mesh(new THREE.SphereGeometry(f.radius, 12, 8), tipMat);
      s.position.set(...c);
      s.userData.noPick = true;
      this.handGroup.add(s);
    });
  }

  drawContacts(row) {
    const F = this.map.finger_names.length;
    const p = this.map.poses.contact_p;
    const mat = new THREE.MeshBasicMaterial({ color: 0xe0201b });
    for (let f = 0; f < F; ++f) {
      const k = 3 * (row * F + f);
      if (!Number.isFinite(p[k])) continue;
      const s = new THREE.Mesh(new THREE.SphereGeometry(this.map.resolution * 0.12, 12, 8), mat);
      s.position.set(p[k], p[k + 1], p[k + 2]);
      s.userData.noPick = true;
      this.handGroup.add(s);
    }
  }

  // Where voxel i's sphere is on screen, in client pixels (tests click there).
  voxelScreen(i) {
    const p = this.voxelCenter(i).project(this.camera);
    const rect = this.renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
  }

  arrowScreen(row) {
    const tip = this.voxelCenter(this.voxelOfPose(row)).add(this.approachDirection(row).multiplyScalar(this.map.resolution * 1.6));
    const p = tip.project(this.camera);
    const rect = this.renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
  }

  installPicking() {
    const el = this.renderer.domElement;
    let down = null;
    el.addEventListener('pointerdown', (e) => {
      down = { x: e.clientX, y: e.clientY };
    });
    el.addEventListener('pointerup', (e) => {
      if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > kClickSlopPx) return;
      down = null;
      this.pick(e.clientX, e.clientY);
    });
  }

  // A click picks an approach arrow (that pose) before a voxel sphere (that voxel).
  pick(clientX, clientY) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(((clientX - rect.left) / rect.width) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.params.Line.threshold = this.map.resolution * 0.15;
    ray.setFromCamera(ndc, this.camera);
    const arrowHit = ray.intersectObjects(this.arrows.children, true).find((h) => h.object.userData.row !== undefined);
    if (arrowHit) {
      this.selectPose(arrowHit.object.userData.row);
      return;
    }
    const hit = ray.intersectObject(this.voxelMesh, false)[0];
    if (hit && hit.instanceId !== undefined) this.selectVoxel(this.instanceVoxel[hit.instanceId]);
  }

  clearGroup(g) {
    for (const c of [...g.children]) {
      g.remove(c);
      c.traverse((o) => {
        if (o.geometry && !o.userData.keepGeometry && !this.isShapeGeometry(o.geometry)) o.geometry.dispose();
      });
    }
  }

  isShapeGeometry(g) {
    return this.hand && this.hand.links.some((l) => l.shapes.some((s) => s.geometry === g));
  }

  resize() {
    const w = this.container.clientWidth, h = this.container.clientHeight;
    if (!w || !h) return;
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.renderer.setSize(w, h);
    this.render();
  }

  // Frees the WebGL context (browsers keep only a few), for pages that replace their views.
  dispose() {
    this.controls.dispose();
    this.controls = null;
    this.renderer.dispose();
    this.renderer.forceContextLoss();
    this.renderer.domElement.remove();
  }

  render() {
    if (!this.controls) return;
    this.sun.position.copy(this.camera.position).add(this.camera.up.clone().multiplyScalar(this.extent));
    this.renderer.render(this.scene, this.camera);
  }
}
