// The page graspmap view, graspmap compare --html and graspmap report --html write: it reads the data embedded in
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

// Histograms of one per-pose quantity for several maps over shared bins, as shares of each
// map's valid poses (the hands' pose counts differ by orders of magnitude, Fig. 4.5/4.6).
const kBins = 20;
function histogram(title, series, labels, digits) {
  let lo = Infinity, hi = -Infinity;
  for (const x of series) for (const v of x) {
    lo = Math.min(lo, v);
    hi = Math.max(hi, v);
  }
  if (!Number.isFinite(lo)) lo = hi = 0;
  const width = hi > lo ? (hi - lo) / kBins : 1;
  const share = (x) => {
    const h = new Array(kBins).fill(0);
    for (const v of x) h[Math.min(kBins - 1, Math.floor((v - lo) / width))] += 1;
    return h.map((c) => (x.length ? c / x.length : 0));
  };
  return drawHistogram(title, lo, hi, series.map(share), labels, digits);
}

const kSeriesColors = ['#3b6fb6', '#e08a2c', '#3a9b4a', '#c43c3c', '#8a5cb8', '#7a6a55', '#d06bb0', '#666666'];

// Bars of shares[s][k] (series s, bin k of [lo, hi]), the series side by side in each bin.
function drawHistogram(title, lo, hi, shares, labels, digits) {
  const bins = shares.length ? shares[0].length : kBins;
  const top = Math.max(1e-9, ...shares.flat());
  const legendRows = Math.ceil(labels.length / 3);
  const W = 420, B = 28 + 14 * legendRows, H = 166 + B, L = 44, T = 24;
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
  const bw = (W - L - 10) / bins, n = Math.max(1, shares.length);
  shares.forEach((h, s) => h.forEach((v, k) => {
    const y = T + (H - T - B) * (1 - v / top);
    add('rect', { x: L + k * bw + (s * bw) / n, y, width: bw / n - 0.5, height: H - B - y, fill: kSeriesColors[s % kSeriesColors.length] });
  }));
  add('line', { x1: L, y1: H - B, x2: W - 10, y2: H - B, stroke: '#333' });
  add('text', { x: L, y: H - B + 14, 'font-size': 11 }, lo.toFixed(digits));
  add('text', { x: W - 10, y: H - B + 14, 'font-size': 11, 'text-anchor': 'end' }, hi.toFixed(digits));
  add('text', { x: 4, y: T + 8, 'font-size': 11 }, `${(top * 100).toFixed(0)} %`);
  add('text', { x: 4, y: H - B, 'font-size': 11 }, '0');
  labels.forEach((l, s) => {
    const x = L + (s % 3) * 125, y = H - B + 30 + 14 * Math.floor(s / 3);
    add('rect', { x, y: y - 9, width: 10, height: 10, fill: kSeriesColors[s % kSeriesColors.length] });
    add('text', { x: x + 14, y, 'font-size': 11 }, l);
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

const kHistograms = [['epsilon', 'epsilon of the initial grasp', 4], ['icr', 'rICR size (points, all fingers)', 0],
  ['weight', 'max liftable weight [N]', 1]];

// Maps side by side in `cols`, one column each, with one colour range and one camera
// distance for all, so that equal colours mean equal values and sizes compare (Fig. 4.5/4.6).
function sideBySide(cols, maps, labels, o) {
  const views = [];
  for (const [k, map] of maps.entries()) {
    const box = el('div', { class: 'compare-view', id: `view-${k}` });
    const col = el('div', { class: 'column' }, el('h2', {}, labels[k]), el('div', { class: 'sub' }, `${map.stats.valid} valid poses in ${map.voxels.index.length} voxels`), box);
    cols.append(col);
    const view = new MapView(box, map, o);
    views.push(view);
    col.append(legendBox(view));
  }
  const ranges = maps.map(metricRanges);
  const shared = {};
  for (const m of Object.keys(metrics)) shared[m] = { min: Math.min(...ranges.map((r) => r[m].min)), max: Math.max(...ranges.map((r) => r[m].max)) };
  const extent = Math.max(...views.map((v) => v.extent));
  for (const v of views) {
    v.sharedRanges = shared;
    v.extent = extent;
    v.setCamera(o.camera || {});
    v.update();
  }
  return views;
}

function comparePage(data) {
  const o = data.options;
  const cmp = data.compare;
  document.body.classList.add('compare-page');
  const cols = el('div', { class: 'columns' });
  document.body.append(el('h1', {}, cmp.title), el('p', { class: 'sub' }, cmp.subtitle));
  const ctrlSlot = el('div');
  document.body.append(ctrlSlot, cols);
  const views = sideBySide(cols, data.maps, cmp.labels, o);
  const setCount = () => {
    document.body.dataset.drawnVoxels = views.map((v) => v.drawnVoxels).join(',');
  };
  for (const v of views) v.onChange(setCount);
  ctrlSlot.append(controls(views, o, setCount));
  const table = el('table', { class: 'stats' }, el('tr', {}, el('th', {}, ''), ...cmp.labels.map((l) => el('th', {}, l))));
  for (const row of cmp.rows) table.append(el('tr', {}, el('td', {}, row[0]), el('td', {}, row[1]), el('td', {}, row[2])));
  document.body.append(el('h2', {}, 'Statistics (thesis Table 4.1)'), table);
  const hist = el('div', { class: 'histograms' });
  for (const [what, title, digits] of kHistograms)
    hist.append(histogram(title, data.maps.map((m) => perPose(m, what)), cmp.labels, digits));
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

// graspmap report --html: hands x objects. The matrix of one measure at a time (cells
// shaded by their share of the object's best), per-object rankings, per-hand totals, the
// histograms of one object's maps, and its 3-D maps side by side when asked for.
function reportPage(data) {
  const o = data.options;
  const r = data.report;
  document.body.classList.add('compare-page', 'report-page');
  document.body.append(el('h1', {}, `graspmap report: ${r.title}`));
  for (const n of r.notes || []) document.body.append(el('p', { class: 'note' }, n));
  const fmt = (v, digits) => (v === null || v === undefined ? '-' : Number(v).toFixed(digits));

  const matrixSlot = el('div', { id: 'matrix' });
  const drawMatrix = (key) => {
    const m = r.matrix[key];
    const digits = r.measures.find((x) => x.key === key).digits;
    const table = el('table', { class: 'stats matrix', 'data-measure': key },
      el('tr', {}, el('th', {}, 'hand / object'), ...r.objects.map((ob) => el('th', {}, ob))));
    const best = r.objects.map((_, j) => Math.max(0, ...m.values.map((row) => row[j] ?? 0)));
    r.hands.forEach((h, i) => {
      const tr = el('tr', {}, el('td', {}, h));
      r.objects.forEach((_, j) => {
        const v = m.values[i][j];
        const share = v !== null && best[j] > 0 ? v / best[j] : 0;
        tr.append(el('td', { style: `background: rgba(59, 111, 182, ${(0.45 * share).toFixed(3)})` }, fmt(v, digits)));
      });
      table.append(tr);
    });
    matrixSlot.replaceChildren(el('p', { class: 'sub' }, m.label), table);
  };
  const measure = el('select', { id: 'measure' });
  for (const m of r.measures) measure.append(el('option', { value: m.key }, m.label));
  measure.addEventListener('change', () => drawMatrix(measure.value));
  document.body.append(el('h2', {}, 'Hands x objects'), el('label', {}, 'measure ', measure), matrixSlot);
  drawMatrix(r.measures[0].key);

  const cellOf = (h, ob) => r.cells.find((c) => c.hand === h && c.object === ob);
  const rank = el('table', { class: 'stats', id: 'rankings' },
    el('tr', {}, el('th', {}, 'object'), el('th', {}, 'hands by valid poses that hold the object\'s weight (valid poses)')));
  for (const ob of r.objects) {
    const items = r.rankings[ob].map((h, k) => `${k + 1}. ${h} ${cellOf(h, ob).holding} (${cellOf(h, ob).valid})`);
    rank.append(el('tr', {}, el('td', {}, ob), el('td', { style: 'text-align: left' }, items.join('   '))));
  }
  document.body.append(el('h2', {}, 'Per object'), rank);

  const totals = el('table', { class: 'stats', id: 'totals' }, el('tr', {}, ...['hand', 'objects', 'valid poses', 'poses that hold the weight',
    'mean share of directions', 'mean share that holds', 'first places'].map((t) => el('th', {}, t))));
  for (const t of r.hand_totals)
    totals.append(el('tr', {}, el('td', {}, t.hand), el('td', {}, String(t.objects)), el('td', {}, String(t.valid)), el('td', {}, String(t.holding)),
      el('td', {}, fmt(t.mean_direction_share, 2)), el('td', {}, fmt(t.mean_hold_share, 2)), el('td', {}, String(t.first_places))));
  document.body.append(el('h2', {}, 'Per hand'), totals);

  // One object at a time: its histograms, and its 3-D maps on demand.
  const views = [];
  const objectSelect = el('select', { id: 'object' });
  for (const ob of r.objects) objectSelect.append(el('option', { value: ob }, ob));
  const histSlot = el('div', { class: 'histograms', id: 'report-histograms' });
  const viewSlot = el('div', { class: 'columns', id: 'report-views' });
  const show3d = el('button', { id: 'show-3d' }, 'show the 3-D maps');
  const drawObject = () => {
    const h = r.histograms[objectSelect.value];
    histSlot.replaceChildren(
      drawHistogram('epsilon of the initial grasp', h.epsilon.min, h.epsilon.max, h.epsilon.shares, h.hands, 4),
      drawHistogram('rICR size (points, all fingers)', h.icr.min, h.icr.max, h.icr.shares, h.hands, 0),
      drawHistogram('liftable weight [N]', h.liftable.min, h.liftable.max, h.liftable.shares, h.hands, 1));
    for (const v of views.splice(0)) v.dispose();
    viewSlot.replaceChildren();
    show3d.disabled = !data.maps.length;
  };
  show3d.addEventListener('click', () => {
    const maps = data.maps.filter((m) => m.object === objectSelect.value);
    viewSlot.replaceChildren();
    views.splice(0, views.length, ...sideBySide(viewSlot, maps, maps.map((m) => m.hand), o));
    document.body.dataset.drawnVoxels = views.map((v) => v.drawnVoxels).join(',');
    show3d.disabled = true;
  });
  objectSelect.addEventListener('change', drawObject);
  document.body.append(el('h2', {}, 'One object'), el('label', {}, 'object ', objectSelect), ' ',
    data.maps.length ? show3d : el('span', { class: 'sub' }, '(written with --no-3d: no 3-D maps)'),
    el('h3', {}, 'Distributions over valid poses (share of each map\'s poses)'), histSlot, viewSlot);
  drawObject();
  window.addEventListener('resize', () => views.forEach((v) => v.resize()));
  return views;
}

function main() {
  document.head.append(el('style', {}, css));
  const node = document.getElementById('graspmap-data');
  const data = decodeTree(JSON.parse(node.textContent));
  const pages = { compare: comparePage, report: reportPage, map: mapPage };
  const views = (pages[data.mode] || mapPage)(data);
  window.graspmap = {
    data,
    views,
    get drawnVoxels() {
      return views.length ? views[0].drawnVoxels : 0;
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
