// Colour maps for voxel metrics. "jet" is the blue-to-red ramp of thesis Fig. 4.4-4.6
// (red: well graspable); viridis and coolwarm are perceptually ordered alternatives.
const kAnchors = {
  viridis: ['#440154', '#472d7b', '#3b528b', '#2c728e', '#21918c', '#28ae80', '#5ec962', '#addc30', '#fde725'],
  coolwarm: ['#3b4cc0', '#7b9ff9', '#c0d4f5', '#f2cbb7', '#ee8468', '#b40426'],
};

function hexToRgb(h) {
  const v = parseInt(h.slice(1), 16);
  return [((v >> 16) & 255) / 255, ((v >> 8) & 255) / 255, (v & 255) / 255];
}
const kRgb = Object.fromEntries(Object.entries(kAnchors).map(([k, v]) => [k, v.map(hexToRgb)]));

export const colormapNames = ['jet', 'viridis', 'coolwarm'];

// t in [0, 1] -> [r, g, b] in [0, 1].
export function colorAt(name, t) {
  t = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  if (name === 'jet') {
    const c = (x) => Math.min(1, Math.max(0, 1.5 - Math.abs(4 * t - x)));
    return [c(3), c(2), c(1)];
  }
  const a = kRgb[name] || kRgb.viridis;
  const s = t * (a.length - 1);
  const i = Math.min(a.length - 2, Math.floor(s));
  const f = s - i;
  return [0, 1, 2].map((k) => a[i][k] + f * (a[i + 1][k] - a[i][k]));
}

export const metrics = {
  count: { label: 'valid orientations per voxel', short: 'count', digits: 0 },
  icr: { label: 'mean rICR size (points, all fingers)', short: 'rICR size', digits: 1 },
  epsilon: { label: 'mean epsilon', short: 'epsilon', digits: 4 },
  weight: { label: 'mean liftable weight [N]', short: 'weight', digits: 2 },
};

export function formatValue(metric, v) {
  return Number(v).toFixed(metrics[metric].digits);
}

// A horizontal legend: gradient, range and label.
export function drawLegend(canvas, colormap, lo, hi, metric) {
  const ctx = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const barTop = 22, barH = 16;
  for (let x = 0; x < w; ++x) {
    const [r, g, b] = colorAt(colormap, x / (w - 1));
    ctx.fillStyle = `rgb(${Math.round(r * 255)},${Math.round(g * 255)},${Math.round(b * 255)})`;
    ctx.fillRect(x, barTop, 1, barH);
  }
  ctx.fillStyle = '#222';
  ctx.font = '13px sans-serif';
  ctx.textBaseline = 'alphabetic';
  ctx.textAlign = 'left';
  ctx.fillText(metrics[metric].label, 0, 15);
  ctx.fillText(formatValue(metric, lo), 0, barTop + barH + 15);
  ctx.textAlign = 'right';
  ctx.fillText(formatValue(metric, hi), w, barTop + barH + 15);
}
