// The page graspmap view and graspmap compare --html write: it reads the data embedded in
// the file (script#graspmap-data), needs no network, and exposes its state as
// window.graspmap for tests and scripts (tests/viewer/test_viewer.mjs).
import { colormapNames, drawLegend, formatValue, metrics } from './colors.js';
import { decodeTree } from './data.js';
import { MapView, metricRanges, voxelsAbove } from './mapview.js';
import css from './style.css';

const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
};

function select(id, values, current, onChange) {
  const s = el('select', { id });
  for (const v of values) {
    const o = el('option', { value: v }, v);
    if (v === current) o.selected = true;
    s.append(o);
  }
  s.addEventListener('change', () => onChange(s.value));
  return s;
}

// Metric, colour map and threshold controls driving one or more views.
function controls(views, options, onUpdate) {
  const share = el('input', { id: 'share', type: 'range', min: '0', max: '1', step: '0.01', value: String(options.min_share || 0) });
  const shareText = el('span', { id: 'share-value' }, `${Math.round((options.min_share || 0) * 100)} %`);
  share.addEventListener('input', () => {
    for (const v of views) v.setShare(Number(share.value));
    shareText.textContent = `${Math.round(Number(share.value) * 100)} %`;
    onUpdate();
  });
  const metric = select('metric', Object.keys(metrics), options.color || 'count', (m) => {
    for (const v of views) v.setMetric(m);
    onUpdate();
  });
  const cmap = select('colormap', colormapNames, options.colormap || 'jet', (c) => {
    for (const v of views) v.setColormap(c);
    onUpdate();
  });
  return el('div', { class: 'controls' },
    el('label', {}, 'colour by ', metric), ' ', el('label', {}, 'colours ', cmap), el('br'),
    el('label', {}, 'show voxels at or above ', share, ' ', shareText, ' of the maximum'));
}

function poseTable(view, onPick) {
  const map = view.map;
  const rows = view.posesOf(view.selectedVoxel);
  const F = map.finger_names.length;
  const table = el('table', { id: 'pose-table' },
    el('tr', {}, el('th', {}, 'pose'), el('th', {}, 'approach (az, el)'), el('th', {}, 'roll'), el('th', {}, 'epsilon'),
      el('th', {}, `rICR sizes (${map.finger_names.join(', ')})`), el('th', {}, 'max weight [N]')));
  const kxy = map.k_xy;
  for (const r of rows) {
    const d = view.approachDirection(r);
    const o = map.poses.orientation[r];
    const az = (Math.atan2(d.y, d.x) * 180) / Math.PI, elv = (Math.asin(Math.max(-1, Math.min(1, d.z))) * 180) / Math.PI;
    const sizes = Array.from(map.poses.region_size.subarray(r * F, (r + 1) * F)).join(' / ');
    const tr = el('tr', { class: r === view.selectedPose ? 'picked' : '', 'data-row': String(r), onclick: () => onPick(r) },
      el('td', {}, String(r)), el('td', {}, `${az.toFixed(0)}°, ${elv.toFixed(0)}°`),
      el('td', {}, `${((360 * (o % kxy)) / kxy).toFixed(0)}°`), el('td', {}, map.poses.epsilon[r].toFixed(5)), el('td', {}, sizes),
      el('td', {}, map.poses.max_weight[r].toFixed(2)));
    table.append(tr);
  }
  return table;
}

function detailsPanel(view, box) {
  box.replaceChildren();
  const map = view.map;
  const i = view.selectedVoxel;
  if (i < 0) {
    box.style.display = 'none';
    return;
  }
  box.style.display = '';
  const c = view.voxelCenter(i);
  box.append(el('h3', {}, `voxel ${map.voxels.index[i]}`),
    el('div', {}, `centre (${c.x.toFixed(3)}, ${c.y.toFixed(3)}, ${c.z.toFixed(3)}) m; ${map.voxels.count[i]} valid orientations; mean epsilon ${formatValue('epsilon', map.voxels.epsilon[i])}, rICR ${formatValue('icr', map.voxels.icr[i])}, weight ${formatValue('weight', map.voxels.weight[i])} N`));
  if (!map.poses) {
    box.append(el('p', {}, 'This page was written without per-pose data (--no-poses).'));
    return;
  }
  box.append(el('p', { class: 'hint' }, 'Arrows: approach directions, coloured by epsilon. Click an arrow or a row to show the hand at its goal joints.'));
  box.append(poseTable(view, (r) => view.selectPose(r)));
  if (view.selectedPose >= 0) {
    const r = view.selectedPose;
    const used = map.finger_names.filter((_, f) => (map.poses.finger_mask[r] >> f) & 1);
    const F = map.finger_names.length;
    const sizes = Array.from(map.poses.region_size.subarray(r * F, (r + 1) * F)).join(' / ');
    box.append(el('p', { id: 'pose-info' }, `pose ${r}: epsilon ${map.poses.epsilon[r].toFixed(5)}, rICR sizes ${sizes}, ` +
      `max weight ${map.poses.max_weight[r].toFixed(2)} N; fingers ${used.join(', ')}; contacts in red` +
      (view.hand ? '; hand at q_goal (fingertip spheres as wireframes)' : '')));
    if (map.hand_note || !view.hand) box.append(el('p', { class: 'note' }, map.hand_note || 'hand geometry not embedded'));
  }
}

function legendBox(view) {
  const canvas = el('canvas', { width: '280', height: '58', class: 'legend-canvas' });
  const drawn = el('div', { class: 'drawn' });
  const box = el('div', { class: 'legend' }, canvas, drawn);
  const refresh = () => {
    const { min, max } = view.range();
    drawLegend(canvas, view.colormap, min, max, view.metric);
    drawn.textContent = `${view.drawnVoxels} of ${view.map.voxels.index.length} valid voxels shown`;
  };
  view.onChange(refresh);
  refresh();
  return box;
}

function mapPage(data) {
  const map = data.maps[0];
  const o = data.options;
  document.body.classList.add('map-page');
  if (o.capture) document.body.classList.add('capture');
  const viewBox = el('div', { id: 'view' });
  document.body.append(viewBox);
  const view = new MapView(viewBox, map, o);
  const panel = el('div', { id: 'panel' },
    el('h2', {}, `${map.hand} on ${map.object}`),
    el('div', { class: 'sub' }, `${map.stats.valid} valid poses in ${map.voxels.index.length} voxels; r = ${map.resolution} m, ${map.k_z} x ${map.k_xy} orientations, mu ${map.mu}`),
    controls([view], o, () => {}),
    el('div', { class: 'hint' }, 'Drag to rotate, scroll to zoom; click a voxel for its valid orientations.'));
  const details = el('div', { id: 'details', style: 'display:none' });
  document.body.append(panel, legendBox(view), details);
  view.onChange(() => {
    detailsPanel(view, details);
    document.body.dataset.drawnVoxels = String(view.drawnVoxels);
  });
  window.addEventListener('resize', () => view.resize());
  if (o.voxel >= 0) view.selectVoxel(o.voxel);
  if (o.pose >= 0) {
    // Look between the object and the picked hand, which is then in the middle.
    view.selectPose(o.pose);
    const v = view.voxelCenter(view.selectedVoxel);
    view.setCamera(o.camera || {}, view.center.clone().add(v).multiplyScalar(0.5));
  }
  document.body.dataset.drawnVoxels = String(view.drawnVoxels);
  detailsPanel(view, details);
  return [view];
}

// Histograms of one per-pose quantity for two maps over shared bins, as shares of each
// map's valid poses (the hands' pose counts differ by orders of magnitude, Fig. 4.5/4.6).
function histogram(title, a, b, labels, digits) {
  const bins = 20;
  let lo = Infinity, hi = -Infinity;
  for (const x of [a, b]) for (const v of x) {
    lo = Math.min(lo, v);
    hi = Math.max(hi, v);
  }
  if (!Number.isFinite(lo)) lo = hi = 0;
  const width = hi > lo ? (hi - lo) / bins : 1;
  const share = (x) => {
    const h = new Array(bins).fill(0);
    for (const v of x) h[Math.min(bins - 1, Math.floor((v - lo) / width))] += 1;
    return h.map((c) => (x.length ? c / x.length : 0));
  };
  const ha = share(a), hb = share(b);
  const top = Math.max(1e-9, ...ha, ...hb);
  const W = 420, H = 200, L = 44, B = 34, T = 24;
  const ns = 'http://www.w3.org/2000/svg';
  const svg = document.createElementNS(ns, 'svg');
  svg.setAttribute('width', W);
  svg.setAttribute('height', H);
  svg.setAttribute('class', 'histogram');
  const add = (tag, attrs, text) => {
    const e = document.createElementNS(ns, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    svg.append(e);
    return e;
  };
  add('text', { x: L, y: 15, 'font-size': 13 }, title);
  const bw = (W - L - 10) / bins;
  const colors = ['#3b6fb6', '#e08a2c'];
  [ha, hb].forEach((h, s) => h.forEach((v, k) => {
    const y = T + (H - T - B) * (1 - v / top);
    add('rect', { x: L + k * bw + (s * bw) / 2, y, width: bw / 2 - 0.5, height: H - B - y, fill: colors[s] });
  }));
  add('line', { x1: L, y1: H - B, x2: W - 10, y2: H - B, stroke: '#333' });
  add('text', { x: L, y: H - B + 14, 'font-size': 11 }, lo.toFixed(digits));
  add('text', { x: W - 10, y: H - B + 14, 'font-size': 11, 'text-anchor': 'end' }, hi.toFixed(digits));
  add('text', { x: 4, y: T + 8, 'font-size': 11 }, `${(top * 100).toFixed(0)} %`);
  add('text', { x: 4, y: H - B, 'font-size': 11 }, '0');
  labels.forEach((l, s) => {
    add('rect', { x: L + s * 160, y: H - 14, width: 10, height: 10, fill: colors[s] });
    add('text', { x: L + s * 160 + 14, y: H - 5, 'font-size': 11 }, l);
  });
  return svg;
}

function perPose(map, what) {
  const p = map.poses;
  if (!p) return [];
  if (what === 'epsilon') return Array.from(p.epsilon);
  if (what === 'weight') return Array.from(p.max_weight);
  const F = map.finger_names.length, out = new Array(p.epsilon.length).fill(0);
  for (let r = 0; r < out.length; ++r) for (let f = 0; f < F; ++f) out[r] += p.region_size[r * F + f];
  return out;
}

function comparePage(data) {
  const o = data.options;
  const cmp = data.compare;
  document.body.classList.add('compare-page');
  const views = [];
  const cols = el('div', { class: 'columns' });
  document.body.append(el('h1', {}, cmp.title), el('p', { class: 'sub' }, cmp.subtitle));
  const ctrlSlot = el('div');
  document.body.append(ctrlSlot, cols);
  for (const [k, map] of data.maps.entries()) {
    const box = el('div', { class: 'compare-view', id: `view-${k}` });
    const col = el('div', { class: 'column' }, el('h2', {}, cmp.labels[k]), el('div', { class: 'sub' }, `${map.stats.valid} valid poses in ${map.voxels.index.length} voxels`), box);
    cols.append(col);
    const view = new MapView(box, map, o);
    views.push(view);
    col.append(legendBox(view));
  }
  // One colour range for both maps, so that equal colours mean equal values.
  const ranges = data.maps.map(metricRanges);
  const shared = {};
  for (const m of Object.keys(metrics)) shared[m] = { min: Math.min(...ranges.map((r) => r[m].min)), max: Math.max(...ranges.map((r) => r[m].max)) };
  // One camera distance for both, so that the maps' sizes compare (thesis Fig. 4.5/4.6).
  const extent = Math.max(...views.map((v) => v.extent));
  for (const v of views) {
    v.sharedRanges = shared;
    v.extent = extent;
    v.setCamera(o.camera || {});
    v.update();
  }
  const setCount = () => {
    document.body.dataset.drawnVoxels = views.map((v) => v.drawnVoxels).join(',');
  };
  for (const v of views) v.onChange(setCount);
  ctrlSlot.append(controls(views, o, setCount));
  const table = el('table', { class: 'stats' }, el('tr', {}, el('th', {}, ''), ...cmp.labels.map((l) => el('th', {}, l))));
  for (const row of cmp.rows) table.append(el('tr', {}, el('td', {}, row[0]), el('td', {}, row[1]), el('td', {}, row[2])));
  document.body.append(el('h2', {}, 'Statistics (thesis Table 4.1)'), table);
  const hist = el('div', { class: 'histograms' });
  hist.append(histogram('epsilon of the initial grasp', perPose(data.maps[0], 'epsilon'), perPose(data.maps[1], 'epsilon'), cmp.labels, 4));
  hist.append(histogram('rICR size (points, all fingers)', perPose(data.maps[0], 'icr'), perPose(data.maps[1], 'icr'), cmp.labels, 0));
  hist.append(histogram('max liftable weight [N]', perPose(data.maps[0], 'weight'), perPose(data.maps[1], 'weight'), cmp.labels, 1));
  document.body.append(el('h2', {}, 'Distributions over valid poses (share of each map\'s poses)'), hist);
  if (cmp.directions && cmp.directions.some((g) => g.rows.length)) {
    const dt = el('table', { class: 'stats', id: 'directions' }, el('tr', {}, el('th', {}, 'approach direction (object frame)'), ...cmp.labels.map((l) => el('th', {}, `valid poses, ${l}`))));
    for (const g of cmp.directions) {
      dt.append(el('tr', {}, el('td', { class: 'group', colspan: '3' }, g.title)));
      for (const d of g.rows) dt.append(el('tr', {}, el('td', {}, d[0]), el('td', {}, d[1]), el('td', {}, d[2])));
    }
    document.body.append(el('h2', {}, 'Approach directions where the hands differ most'), dt);
  }
  for (const n of cmp.notes || []) document.body.append(el('p', { class: 'note' }, n));
  window.addEventListener('resize', () => views.forEach((v) => v.resize()));
  setCount();
  return views;
}

function main() {
  document.head.append(el('style', {}, css));
  const node = document.getElementById('graspmap-data');
  const data = decodeTree(JSON.parse(node.textContent));
  const views = data.mode === 'compare' ? comparePage(data) : mapPage(data);
  window.graspmap = {
    data,
    views,
    get drawnVoxels() {
      return views[0].drawnVoxels;
    },
    // The map's count of voxels over the threshold, computed from the data alone.
    voxelsAbove: (k, metric, share) => voxelsAbove(data.maps[k], metric, share).length,
    state: () => views.map((v) => ({ drawnVoxels: v.drawnVoxels, metric: v.metric, colormap: v.colormap, share: v.share,
      selectedVoxel: v.selectedVoxel, selectedPose: v.selectedPose, arrows: v.arrows.children.length, handMeshes: v.handGroup.children.length })),
    ready: true,
  };
  document.body.dataset.ready = '1';
}

try {
  main();
} catch (e) {
  document.body.dataset.error = String(e && e.message ? e.message : e);
  document.body.append(el('pre', { class: 'error' }, `graspmap viewer: ${document.body.dataset.error}`));
  throw e;
}
