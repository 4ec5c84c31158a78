// graspmap view / compare --html in a real browser: headless Chromium (Debian's package)
// driven by playwright-core, offline, with a fresh profile.
//   node tests/viewer/test_viewer.mjs GRASPMAP SOURCE_DIR WORK_DIR
// Evidence: the drawn-voxel count equals the map's count above the threshold, computed
// here from the map file itself (h5dump, and the per-pose CSV); a click on a voxel shows
// one arrow per valid orientation; the hand's fingertip centres, from the page's own
// kinematics, lie on p - r n of every stored contact; pictures are not blank.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';

const [exe, src, workArg] = process.argv.slice(2);
if (!exe || !src || !workArg) {
  console.error('usage: node test_viewer.mjs GRASPMAP SOURCE_DIR WORK_DIR');
  process.exit(2);
}
const require = createRequire(path.join(src, 'viewer', 'package.json'));
const { chromium } = require('playwright-core');
const { PNG } = require('pngjs');

const work = path.resolve(workArg);
fs.rmSync(work, { recursive: true, force: true });
fs.mkdirSync(work, { recursive: true });

// Named tolerances.
const kFkTolerance = 1e-5;      // m: the page's kinematics against graspmap hand fk (float32 data)
const kIkTolerance = 2.5e-4;    // m: the planner's ik_tolerance 0.2 mm + q rounding (SCHEMA.md) + float32
// m: when no goal candidate reaches ik_tolerance the planner keeps the closest; it still
// lies within one workspace voxel (1 mm) diagonal of p - r n (issue 4's evidence).
const kContactTolerance = Math.sqrt(3) * 1e-3;
const kShareSlack = 1e-5;       // relative: float32 means against the CSV's printed values
const kMinInkShare = 0.01;      // a picture has at least 1 % pixels that are not background
const kMinColours = 64;         // ... and many distinct colours (shaded spheres, the object)

let passed = 0;
const failures = [];
function check(name, cond, detail = '') {
  if (cond) passed += 1;
  else failures.push(`${name}: ${detail}`);
}

function run(args, env = {}) {
  const r = spawnSync(exe, args, { encoding: 'utf8', env: { ...process.env, ...env } });
  return { code: r.status, out: r.stdout, err: r.stderr };
}

function mustRun(args) {
  const r = run(args);
  if (r.code !== 0) throw new Error(`graspmap ${args.join(' ')} failed (${r.code}): ${r.err}`);
  return r;
}

// Reference data read from the map by other tools: valid_count with h5dump, the poses
// as CSV, the fingertip radii from `graspmap hand info`.
function validCount(map) {
  const r = spawnSync('h5dump', ['-y', '-w', '0', '-d', '/voxels/valid_count', map], { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`h5dump ${map}: ${r.stderr}`);
  const data = r.stdout.slice(r.stdout.indexOf('DATA {') + 6, r.stdout.lastIndexOf('}'));
  return data.split(/[\s,}]+/).filter((s) => s.length).map(Number);
}

function poseCsv(map) {
  const file = path.join(work, `${path.basename(map)}.csv`);
  mustRun(['export', map, '--csv', file]);
  const lines = fs.readFileSync(file, 'utf8').trim().split('\n');
  const head = lines[0].split(',');
  return lines.slice(1).map((l) => {
    const v = l.split(',').map(Number);
    return Object.fromEntries(head.map((h, i) => [h, v[i]]));
  });
}

// Per-voxel metrics from the CSV (the page gets them from the C++ store instead).
function voxelMetrics(rows, fingers) {
  const by = new Map();
  for (const r of rows) {
    const m = by.get(r.voxel) || { count: 0, icr: 0, epsilon: 0, weight: 0 };
    m.count += 1;
    m.icr += fingers.reduce((s, f) => s + r[`region_${f}`], 0);
    m.epsilon += r.epsilon;
    m.weight += r.max_weight_N;
    by.set(r.voxel, m);
  }
  for (const m of by.values()) {
    m.icr /= m.count;
    m.epsilon /= m.count;
    m.weight /= m.count;
  }
  return by;
}

// The voxels at or above share x max: [surely, possibly] counts, to allow for ties.
function expectedAbove(metrics, metric, share) {
  const values = [...metrics.values()].map((m) => m[metric]);
  const max = Math.max(...values);
  const t = share * max;
  return [values.filter((v) => v >= t * (1 + kShareSlack) || (share === 0 && v >= 0)).length,
    values.filter((v) => v >= t * (1 - kShareSlack)).length];
}

function pngStats(buffer) {
  const png = PNG.sync.read(buffer);
  const { data, width, height } = png;
  const bg = [data[0], data[1], data[2]];
  let ink = 0;
  const colours = new Set();
  for (let i = 0; i < data.length; i += 4) {
    const d = Math.abs(data[i] - bg[0]) + Math.abs(data[i + 1] - bg[1]) + Math.abs(data[i + 2] - bg[2]);
    if (d > 30) ink += 1;
    if (colours.size < 10000) colours.add((data[i] << 16) | (data[i + 1] << 8) | data[i + 2]);
  }
  let mean = 0, sq = 0;
  for (let i = 0; i < data.length; i += 4) {
    const y = 0.299 * data[i] + 0.587 * data[i + 1] + 0.114 * data[i + 2];
    mean += y;
    sq += y * y;
  }
  const n = width * height;
  mean /= n;
  return { width, height, ink: ink / n, colours: colours.size, variance: sq / n - mean * mean };
}

function notBlank(name, stats) {
  check(`${name} is not blank`, stats.ink >= kMinInkShare && stats.colours >= kMinColours && stats.variance > 10,
    JSON.stringify(stats));
}

// Headless Chromium as the issue asks: --headless --no-sandbox --disable-gpu
// --disable-background-networking, a fresh user-data dir, no network.
async function openBrowser() {
  const profile = fs.mkdtempSync(path.join(work, 'profile-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: process.env.GRASPMAP_CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--enable-unsafe-swiftshader',
      '--disable-component-update', '--disable-sync', '--no-first-run'],
    viewport: { width: 1200, height: 900 },
    offline: true,
  });
  const requests = [];
  await context.route('**/*', (route) => {
    const url = route.request().url();
    if (url.startsWith('file:') || url.startsWith('data:') || url.startsWith('blob:')) return route.continue();
    requests.push(url);
    return route.abort();
  });
  return { context, requests };
}

async function load(context, file) {
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(`file://${file}`);
  await page.waitForFunction(() => document.body.dataset.ready === '1' || document.body.dataset.error, null, { timeout: 30000 });
  return { page, errors };
}

async function setControls(page, metric, share) {
  await page.selectOption('#metric', metric);
  await page.$eval('#share', (e, v) => {
    e.value = String(v);
    e.dispatchEvent(new Event('input'));
  }, share);
}

async function main() {
  // Two small maps: the bundled five- and four-finger hands on the thesis cylinder.
  const mapA = path.join(work, 'a.h5'), mapB = path.join(work, 'b.h5');
  mustRun(['build', '--hand', 'dlr_hit2_like', '--object', 'cylinder', '--resolution', '0.03', '--k-z', '26', '--k-xy', '12', '-o', mapA]);
  mustRun(['build', '--hand', 'dlr2_like', '--object', 'cylinder', '--resolution', '0.04', '--k-z', '26', '--k-xy', '6', '-o', mapB]);
  const handA = JSON.parse(mustRun(['hand', 'info', 'dlr_hit2_like', '--json']).out);
  const fingersA = handA.fingers.map((f) => f.name);
  const countA = validCount(mapA), countB = validCount(mapB);
  const rowsA = poseCsv(mapA);
  const metricsA = voxelMetrics(rowsA, fingersA);
  const maxA = Math.max(...countA);
  const aboveA = (share) => countA.filter((c) => c > 0 && c >= share * maxA).length;
  const aboveB = (share) => countB.filter((c) => c > 0 && c >= share * Math.max(...countB)).length;
  check('CSV and h5dump agree on the valid voxels', metricsA.size === countA.filter((c) => c > 0).length, `${metricsA.size}`);

  const page1 = path.join(work, 'a.html');
  let r = run(['view', mapA, '-o', page1, '--min-share', '0.3']);
  check('view writes the page', r.code === 0 && fs.existsSync(page1), r.err);
  const html = fs.readFileSync(page1, 'utf8');
  check('the page loads nothing from the network', !/(src|href)\s*=\s*["']?(https?:)?\/\//i.test(html) && !/<script[^>]+src=/i.test(html),
    'found an external src/href');

  const { context, requests } = await openBrowser();
  try {
    // The threshold: drawn voxels against the map's count above it.
    let { page, errors } = await load(context, page1);
    let state = await page.evaluate(() => window.graspmap.state()[0]);
    check('page starts without errors', errors.length === 0 && !(await page.evaluate(() => document.body.dataset.error)), errors.join('; '));
    check('drawn voxels at 30 % = the map\'s count above 30 % (h5dump)', state.drawnVoxels === aboveA(0.3) && aboveA(0.3) > 0,
      `${state.drawnVoxels} vs ${aboveA(0.3)}`);
    const dataset = await page.evaluate(() => document.body.dataset.drawnVoxels);
    check('body exposes the drawn count', Number(dataset) === state.drawnVoxels, dataset);
    for (const metric of ['count', 'icr', 'epsilon', 'weight'])
      for (const share of [0, 0.3, 0.7]) {
        await setControls(page, metric, share);
        state = await page.evaluate(() => window.graspmap.state()[0]);
        const [lo, hi] = expectedAbove(metricsA, metric, share);
        check(`slider: ${metric} at ${share}`, state.metric === metric && state.drawnVoxels >= lo && state.drawnVoxels <= hi && lo > 0,
          `drawn ${state.drawnVoxels}, expected ${lo}..${hi}`);
      }
    const legend = await page.textContent('.legend .drawn');
    check('legend says how many are shown', legend.startsWith(`${state.drawnVoxels} of ${metricsA.size} valid voxels shown`), legend);
    await page.selectOption('#colormap', 'viridis');
    check('colour map switch', (await page.evaluate(() => window.graspmap.state()[0].colormap)) === 'viridis');
    await setControls(page, 'count', 0);
    notBlank('the page screenshot', pngStats(await page.screenshot()));

    // A click on a voxel: one approach arrow per valid orientation, and the table.
    const target = await page.evaluate(() => {
      const v = window.graspmap.views[0];
      const cam = v.camera.position;
      const order = [...Array(v.drawnVoxels).keys()].map((k) => v.instanceVoxel[k])
        .sort((a, b) => v.voxelCenter(a).distanceTo(cam) - v.voxelCenter(b).distanceTo(cam));
      for (const i of order) {
        const s = v.voxelScreen(i);
        if (document.elementFromPoint(s.x, s.y) === v.renderer.domElement) return { i, ...s, index: v.map.voxels.index[i] };
      }
      return null;
    });
    check('a voxel is clickable', target !== null);
    await page.mouse.click(target.x, target.y);
    state = await page.evaluate(() => window.graspmap.state()[0]);
    check('click picks the voxel under the pointer', state.selectedVoxel === target.i, `${state.selectedVoxel} vs ${target.i}`);
    check('one arrow per valid orientation', state.arrows === countA[target.index] && state.arrows > 0, `${state.arrows} vs ${countA[target.index]}`);
    const tableRows = await page.$$('#pose-table tr[data-row]');
    check('the table lists the orientations', tableRows.length === countA[target.index], `${tableRows.length}`);
    const row = Number(await tableRows[0].getAttribute('data-row'));
    await tableRows[0].click();
    state = await page.evaluate(() => window.graspmap.state()[0]);
    check('a row picks its pose and draws the hand', state.selectedPose === row && state.handMeshes > 5, JSON.stringify(state));
    const info = await page.textContent('#pose-info');
    check('the pose line shows its epsilon', info.includes(rowsA[row].epsilon.toFixed(5)), `${info} vs ${rowsA[row].epsilon}`);
    // An arrow picks its pose too (the tip of a lone arrow).
    const arrowPick = await page.evaluate(() => {
      const v = window.graspmap.views[0];
      const rows = v.posesOf(v.selectedVoxel);
      const tips = rows.map((r) => ({ r, ...v.arrowScreen(r) }));
      tips.sort((a, b) => Math.min(...tips.filter((t) => t !== b).map((t) => Math.hypot(t.x - b.x, t.y - b.y)), 1e9) -
        Math.min(...tips.filter((t) => t !== a).map((t) => Math.hypot(t.x - a.x, t.y - a.y)), 1e9));
      return tips[0];
    });
    await page.mouse.click(arrowPick.x, arrowPick.y);
    state = await page.evaluate(() => window.graspmap.state()[0]);
    check('an arrow click picks its pose', state.selectedPose === arrowPick.r, `${state.selectedPose} vs ${arrowPick.r}`);
    notBlank('the screenshot with the hand', pngStats(await page.screenshot()));

    // The page's kinematics against the planner's contacts: tip centre = p - r n.
    const tips = await page.evaluate(() => {
      const v = window.graspmap.views[0];
      return [...Array(v.map.poses.count).keys()].map((r) => v.tipCenters(r));
    });
    const errors_ = [];
    rowsA.forEach((p, i) => {
      handA.fingers.forEach((f, k) => {
        if (!((p.finger_mask >> k) & 1)) return;
        const c = ['x', 'y', 'z'].map((a) => p[`p_${f.name}_${a}`] - f.tip_radius * p[`n_${f.name}_${a}`]);
        errors_.push(Math.hypot(...c.map((x, a) => x - tips[i][k][a])));
      });
    });
    errors_.sort((a, b) => a - b);
    const median = errors_[errors_.length >> 1], worst = errors_[errors_.length - 1];
    console.log(`fingertip centres against p - r n: ${errors_.length} contacts, median ${(median * 1e6).toFixed(1)} um, ` +
      `worst ${(worst * 1e6).toFixed(1)} um`);
    check('fingertip centres at p - r n: median within the planner\'s IK tolerance', errors_.length > rowsA.length && median < kIkTolerance, `${median}`);
    check('fingertip centres at p - r n: all within one workspace voxel', worst < kContactTolerance, `${worst}`);
    // ... and against the C++ kinematics (graspmap hand fk) for a spread of poses.
    const qColumns = Object.keys(rowsA[0]).filter((k) => k.startsWith('q_'));
    let fkWorst = 0;
    for (let i = 0; i < rowsA.length; i += Math.max(1, Math.floor(rowsA.length / 12))) {
      const p = rowsA[i];
      const fk = JSON.parse(mustRun(['hand', 'fk', 'dlr_hit2_like', '--q', qColumns.map((k) => p[k]).join(','), '--json']).out);
      const [w, x, y, z] = [p.qw, p.qx, p.qy, p.qz];
      const rot = ([a, b, c]) => {  // R(q) v + t
        const tx = 2 * (y * c - z * b), ty = 2 * (z * a - x * c), tz = 2 * (x * b - y * a);
        return [a + w * tx + (y * tz - z * ty) + p.x, b + w * ty + (z * tx - x * tz) + p.y, c + w * tz + (x * ty - y * tx) + p.z];
      };
      handA.fingers.forEach((f, k) => {
        const c = rot(fk.fingers[f.name].tip_center);
        fkWorst = Math.max(fkWorst, Math.hypot(...c.map((v, a) => v - tips[i][k][a])));
      });
    }
    check(`the page's kinematics = graspmap hand fk (worst ${(fkWorst * 1e6).toFixed(2)} um)`, fkWorst < kFkTolerance, `${fkWorst}`);
    await page.close();

    // --voxel / --pose start picked; --no-poses; a hand that is not found.
    const page2 = path.join(work, 'picked.html');
    r = run(['view', mapA, '-o', page2, '--pose', String(row)]);
    ({ page } = await load(context, page2));
    state = await page.evaluate(() => window.graspmap.state()[0]);
    check('--pose starts with the hand drawn', r.code === 0 && state.selectedPose === row && state.handMeshes > 5, JSON.stringify(state));
    await page.close();
    const page3 = path.join(work, 'noposes.html');
    r = run(['view', mapA, '-o', page3, '--no-poses', '--min-share', '0.3']);
    ({ page, errors } = await load(context, page3));
    state = await page.evaluate(() => window.graspmap.state()[0]);
    check('--no-poses still draws the voxels', r.code === 0 && state.drawnVoxels === aboveA(0.3) && errors.length === 0, JSON.stringify(state));
    check('--no-poses is smaller', fs.statSync(page3).size < fs.statSync(page1).size);
    await page.close();
    const page4 = path.join(work, 'nohand.html');
    r = run(['view', mapA, '-o', page4, '--hand', path.join(work, 'missing.toml')]);
    check('a missing hand is a note, not a failure', r.code === 0 && r.err.includes('hand not shown') && r.err.includes('missing.toml'), r.err);
    ({ page, errors } = await load(context, page4));
    await page.evaluate((row) => window.graspmap.views[0].selectPose(row), row);
    state = await page.evaluate(() => window.graspmap.state()[0]);
    const note = await page.textContent('#details');
    check('without the hand the page shows contacts and says why', errors.length === 0 && state.handMeshes > 0 && note.includes('hand not shown'), note);
    await page.close();

    // compare --html: both maps, the tables and the histograms.
    const report = path.join(work, 'report.html');
    r = run(['compare', mapA, mapB, '--html', report, '--min-share', '0.3']);
    check('compare --html writes the report', r.code === 0 && r.out.includes(`wrote ${report}`), r.err);
    ({ page, errors } = await load(context, report));
    const drawn = await page.evaluate(() => document.body.dataset.drawnVoxels);
    check('report draws each map\'s voxels above 30 %', drawn === `${aboveA(0.3)},${aboveB(0.3)}`, `${drawn} vs ${aboveA(0.3)},${aboveB(0.3)}`);
    check('report has three histograms', (await page.$$('svg.histogram')).length === 3);
    const statsA = JSON.parse(mustRun(['stats', mapA, '--json']).out), statsB = JSON.parse(mustRun(['stats', mapB, '--json']).out);
    const table = await page.textContent('table.stats');
    check('report table has both valid counts', table.includes(`valid FC poses${statsA.table_4_1.valid_fc_poses}${statsB.table_4_1.valid_fc_poses}`), table);
    await setControls(page, 'epsilon', 0.5);
    const both = await page.evaluate(() => window.graspmap.state().map((s) => s.drawnVoxels));
    check('one slider drives both maps', both[0] === (await page.evaluate(() => window.graspmap.voxelsAbove(0, 'epsilon', 0.5))) &&
      both[1] === (await page.evaluate(() => window.graspmap.voxelsAbove(1, 'epsilon', 0.5))), JSON.stringify(both));
    notBlank('the report screenshot', pngStats(await page.screenshot({ fullPage: true })));
    check('report page has no errors', errors.length === 0, errors.join('; '));
    await page.close();

    // report --html: hands x objects, the matrix against stats --json, 3-D maps on demand.
    const mapC = path.join(work, 'c.h5'), mapD = path.join(work, 'd.h5');
    mustRun(['build', '--hand', 'dlr_hit2_like', '--object', 'sphere', '--resolution', '0.04', '--k-z', '26', '--k-xy', '6', '-o', mapC]);
    mustRun(['build', '--hand', 'dlr2_like', '--object', 'sphere', '--resolution', '0.04', '--k-z', '26', '--k-xy', '6', '-o', mapD]);
    const grid = path.join(work, 'grid.html');
    r = run(['report', mapA, mapB, mapC, mapD, '--html', grid, '--min-share', '0.3']);
    check('report --html writes the page', r.code === 0 && r.out.includes(`wrote ${grid}`), r.err);
    check('report notes maps built with other parameters', r.err.includes('built with different parameters'), r.err);
    ({ page, errors } = await load(context, grid));
    const valid = (m) => JSON.parse(mustRun(['stats', m, '--json']).out).table_4_1.valid_fc_poses;
    const cells = await page.$$eval('#matrix table tr', (rows) => rows.map((tr) => Array.from(tr.children).map((td) => td.textContent)));
    check('the matrix is hands x objects with the maps\' valid poses',
      JSON.stringify(cells) === JSON.stringify([['hand / object', 'cylinder', 'sphere'], ['dlr_hit2_like', String(valid(mapA)), String(valid(mapC))],
        ['dlr2_like', String(valid(mapB)), String(valid(mapD))]]), JSON.stringify(cells));
    await page.selectOption('#measure', 'median_epsilon');
    check('the measure select redraws the matrix', (await page.$eval('#matrix table', (t) => t.dataset.measure)) === 'median_epsilon');
    check('report has three histograms of the object', (await page.$$('#report-histograms svg.histogram')).length === 3);
    check('no 3-D map before it is asked for', (await page.evaluate(() => window.graspmap.views.length)) === 0);
    await page.selectOption('#object', 'sphere');
    await page.click('#show-3d');
    const drawn3d = await page.evaluate(() => document.body.dataset.drawnVoxels);
    const above = (k) => page.evaluate((i) => window.graspmap.voxelsAbove(i, 'count', 0.3), k);
    check('show the 3-D maps draws both sphere maps above 30 %', drawn3d === `${await above(2)},${await above(3)}`, drawn3d);
    await page.selectOption('#object', 'cylinder');
    check('another object drops the 3-D maps', (await page.$$('#report-views canvas')).length === 0);
    notBlank('the hands x objects report', pngStats(await page.screenshot({ fullPage: true })));
    check('hands x objects page has no errors', errors.length === 0, errors.join('; '));
    await page.close();
    check('no network requests from any page', requests.length === 0, requests.join(' '));
  } finally {
    await context.close();
  }

  // --png through the CLI's own Chromium run.
  const png = path.join(work, 'a.png');
  r = run(['view', mapA, '--png', png, '--size', '800x600', '--min-share', '0.3', '--pose', '0', '--camera', '60,20']);
  check('view --png writes a picture', r.code === 0 && fs.existsSync(png), r.err);
  if (fs.existsSync(png)) {
    const s = pngStats(fs.readFileSync(png));
    check('--size sets the picture size', s.width === 800 && s.height === 600, `${s.width}x${s.height}`);
    notBlank('view --png', s);
  }

  // Errors name the flag and value; nothing is written, an existing page is kept.
  const before = fs.readFileSync(page1);
  const cases = [
    [['view', mapA, '-o', page1, '--color', 'beauty'], '--color = beauty; need count, icr, epsilon or weight'],
    [['view', mapA, '-o', page1, '--min-share', '1.5'], '--min-share = 1.5; need 0..1'],
    [['view', mapA, '-o', page1, '--pose', '999999'], `--pose = 999999; ${mapA} has ${rowsA.length} valid poses`],
    [['view', mapA, '-o', page1, '--voxel', '0'], '--voxel = 0: that voxel of'],
    [['view', mapA, '-o', page1, '--pose', '-3'], '--pose = -3; need a pose row, 0..'],
    [['view', mapA, '-o', page1, '--camera', '10'], '--camera = 10; need AZIMUTH,ELEVATION[,DISTANCE]'],
    [['view', mapA, '-o', page1, '--camera', '10,95'], 'elevation 95 deg; need -90..90'],
    [['view', mapA, '--png', png, '--size', '10x10'], '--size = 10x10; need WIDTHxHEIGHT'],
    [['view', mapA, '-o', page1, '--max-poses', '10'], `has ${rowsA.length} valid poses, more than --max-poses 10`],
    [['view', mapA], 'nothing to write; give -o PAGE.html and/or --png PICTURE.png'],
    [['compare', mapA, mapB, '--html', page1, '--color', 'x'], '--color = x; need count'],
  ];
  for (const [args, message] of cases) {
    r = run(args);
    check(`error: ${message}`, r.code === 1 && r.err.includes(message), `${r.code} ${r.err}`);
  }
  const broken = path.join(work, 'broken.h5');
  fs.writeFileSync(broken, 'not an HDF5 file\n');
  r = run(['view', broken, '-o', path.join(work, 'broken.html')]);
  check('a broken map file is named', r.code === 1 && r.err.includes(broken) && !fs.existsSync(path.join(work, 'broken.html')), r.err);
  check('failed runs leave the existing page untouched', Buffer.compare(before, fs.readFileSync(page1)) === 0);
  const noChromium = path.join(work, 'none.png');
  r = run(['view', mapA, '--png', noChromium], { PATH: '/nonexistent', GRASPMAP_CHROMIUM: '' });
  check('without Chromium, --png says how to install it', r.code === 1 && r.err.includes('apt-get install chromium') && !fs.existsSync(noChromium), r.err);
  r = run(['view', mapA, '--png', noChromium], { GRASPMAP_CHROMIUM: '/nonexistent/chromium' });
  check('GRASPMAP_CHROMIUM is checked', r.code === 1 && r.err.includes('GRASPMAP_CHROMIUM = /nonexistent/chromium is not an executable file'), r.err);
  const fake = path.join(work, 'fake-chromium.sh');
  fs.writeFileSync(fake, '#!/bin/sh\necho "fake chromium: cannot open display" >&2\nexit 3\n', { mode: 0o755 });
  r = run(['view', mapA, '--png', noChromium], { GRASPMAP_CHROMIUM: fake });
  check('a failing Chromium is reported with its output', r.code === 1 && r.err.includes('failed (exit 3)') &&
    r.err.includes('fake chromium: cannot open display') && !fs.existsSync(noChromium), r.err);
  check('no temporary files are left beside outputs', fs.readdirSync(work).every((f) => !f.includes('.tmp-')), fs.readdirSync(work).join(' '));
}

try {
  await main();
} catch (e) {
  failures.push(`exception: ${e.stack || e}`);
}
for (const f of failures) console.log('FAIL', f);
console.log(`${passed} passed, ${failures.length} failed`);
process.exit(failures.length ? 1 : 0);
