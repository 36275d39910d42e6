// selfplan view: draws a plan's traced poses in 3D with three.js (the global THREE, inlined
// before this script) and the panels beside them. Frames follow REP 103: x forward, y left,
// z up; metres. The page's data is the scene `selfplan view` wrote (#scene-data).
//
// For scripts and bookmarks: index.html#pose=N opens at trace line N (0-based); the body's
// data-pose, data-module and data-phase say what is drawn; window.selfplanView is the hook.
(function () {
  'use strict';

  const errors = [];
  function fatal(msg) {
    errors.push(String(msg));
    const el = document.getElementById('fatal');
    if (el) {
      el.hidden = false;
      el.textContent = errors.join('\n');
    }
  }
  window.addEventListener('error', (e) => fatal(e.message || e));

  const data = JSON.parse(document.getElementById('scene-data').textContent);
  const poses = data.poses;
  const N = poses.length;
  const body = document.body;
  const $ = (id) => document.getElementById(id);

  // ---- colours -------------------------------------------------------------------------------
  const COLOURS = {
    ground: 0xcdbb9a, groundEdge: 0x8a7a63, box: 0xb9a68b, body: 0x4a6fa5, limb: 0x34495e,
    stand: 0x1e8449, swing: 0xe67e22, manipulator: 0x8e44ad, support: 0x2e86de, com: 0xe74c3c,
    force: 0xc0392b, path: 0xf39c12, goal: 0x27ae60, trail: 0x7f8c8d,
  };
  // The stopping constraint's colour (the pose is drawn in it, the banner says it).
  const CONSTRAINT = {
    inapplicable: '#757575', kinematic_limit: '#8e44ad', terrain_interference: '#8d6e63',
    limb_interference: '#d81b60', static_stability: '#e53935', actuator_saturation: '#fb8c00',
    power: '#c9a100',
  };
  const stopColour = data.stop.kind === 'violated'
    ? (CONSTRAINT[data.stop.constraint] || '#e53935') : null;

  // ---- figures over the plan -----------------------------------------------------------------
  // Where each module (1-based index) starts and ends in the trace, for stepping by modules and
  // for finding a lift's or a place's swing.
  const moduleFirst = new Map();
  const moduleSwing = new Map();
  poses.forEach((p, i) => {
    const k = p.line.index;
    if (!moduleFirst.has(k)) moduleFirst.set(k, i);
    if (p.line.path && !moduleSwing.has(k)) moduleSwing.set(k, i);
  });
  let maxForce = 0;
  for (const p of poses) {
    for (const l of p.limbs) {
      if (l.force) maxForce = Math.max(maxForce, Math.hypot(l.force[0], l.force[1], l.force[2]));
    }
  }
  const forceScale = maxForce > 0 ? 0.2 / maxForce : 0;

  // ---- the 3D scene --------------------------------------------------------------------------
  const viewEl = $('view');
  // The 3D view's pixels per CSS pixel: the screen's (at most 2), lowered while playing when
  // frames come slower than 36 a second (a software renderer, a big window) and full again
  // when the plan is paused; the next play starts at the resolution the last one settled at.
  const FULL_RATIO = Math.min(window.devicePixelRatio || 1, 2);
  const RESOLUTIONS = [1, 0.8, 0.65, 0.5, 0.35];
  let resolution = 0;
  // The resolution the last play settled at: the next starts there (no slow first second).
  let playResolution = 0;
  let renderer = null;
  let gl = null;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true });
    renderer.setPixelRatio(FULL_RATIO);
    viewEl.insertBefore(renderer.domElement, viewEl.firstChild);
    gl = renderer.getContext();
  } catch (e) {
    renderer = null;
    const note = document.createElement('p');
    note.textContent = 'This browser cannot draw WebGL (' + e.message + '): the 3D view is off; the panels and the timeline work.';
    note.style.padding = '40px';
    viewEl.insertBefore(note, viewEl.firstChild);
  }
  const world = new THREE.Scene();
  world.background = new THREE.Color(0xeef2f6);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.005, 200);
  camera.up.set(0, 0, 1);
  const hemi = new THREE.HemisphereLight(0xffffff, 0x8d7b68, 2.2);
  hemi.position.set(0, 0, 1);
  world.add(hemi);
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(1.5, -2.5, 4);
  world.add(sun);

  const ext = data.terrain.extent; // x0, x1, y0, y1
  const ymid = 0.5 * (ext[2] + ext[3]);
  const yspan = ext[3] - ext[2];
  const standard = (colour, extra) => new THREE.MeshLambertMaterial(Object.assign({ color: colour }, extra || {}));
  const edgesOf = (geometry, colour) => new THREE.LineSegments(new THREE.EdgesGeometry(geometry), new THREE.LineBasicMaterial({ color: colour }));

  // The profile's steps: slabs across the drawn ground.
  const floor = data.terrain.floor;
  for (const [x0, x1, z] of data.terrain.steps) {
    const h = Math.max(z - floor, 1e-4);
    const g = new THREE.BoxGeometry(x1 - x0, yspan, h);
    const m = new THREE.Mesh(g, standard(COLOURS.ground));
    m.position.set(0.5 * (x0 + x1), ymid, floor + 0.5 * h);
    world.add(m);
    const e = edgesOf(g, COLOURS.groundEdge);
    e.position.copy(m.position);
    world.add(e);
  }
  // Boxes: blocks, walls, boulders, ramps.
  for (const b of data.terrain.boxes) {
    const g = new THREE.BoxGeometry(b.size[0], b.size[1], b.size[2]);
    const m = new THREE.Mesh(g, standard(COLOURS.box));
    const e = edgesOf(g, COLOURS.groundEdge);
    for (const o of [m, e]) {
      o.position.set(b.center[0], b.center[1], b.center[2]);
      o.quaternion.set(b.quat[1], b.quat[2], b.quat[3], b.quat[0]);
      world.add(o);
    }
  }
  // The elevation map: two triangles per cell of four samples, shaded by height.
  let mapRange = null;
  if (data.terrain.map) {
    const mp = data.terrain.map;
    const pos = new Float32Array(mp.cols * mp.rows * 3);
    const col = new Float32Array(mp.cols * mp.rows * 3);
    let lo = Infinity, hi = -Infinity;
    for (const h of mp.heights) if (h !== null) { lo = Math.min(lo, h); hi = Math.max(hi, h); }
    mapRange = [lo, hi];
    const low = new THREE.Color(0x4e4032), high = new THREE.Color(0xf2e6cf), c = new THREE.Color();
    for (let j = 0; j < mp.rows; j++) {
      for (let i = 0; i < mp.cols; i++) {
        const k = j * mp.cols + i;
        const h = mp.heights[k];
        pos[3 * k] = mp.origin[0] + (i + 0.5) * mp.cell;
        pos[3 * k + 1] = mp.origin[1] + (j + 0.5) * mp.cell;
        pos[3 * k + 2] = h === null ? lo : h;
        c.copy(low).lerp(high, h === null || hi <= lo ? 0.5 : (h - lo) / (hi - lo));
        col[3 * k] = c.r; col[3 * k + 1] = c.g; col[3 * k + 2] = c.b;
      }
    }
    const index = [];
    const ok = (i, j) => mp.heights[j * mp.cols + i] !== null;
    for (let j = 0; j + 1 < mp.rows; j++) {
      for (let i = 0; i + 1 < mp.cols; i++) {
        if (!(ok(i, j) && ok(i + 1, j) && ok(i, j + 1) && ok(i + 1, j + 1))) continue;
        const a = j * mp.cols + i, b = a + 1, d = a + mp.cols, e = d + 1;
        index.push(a, b, e, a, e, d);
      }
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    g.setAttribute('color', new THREE.BufferAttribute(col, 3));
    g.setIndex(index);
    g.computeVertexNormals();
    world.add(new THREE.Mesh(g, standard(0xffffff, { vertexColors: true, side: THREE.DoubleSide })));
  }
  // The goal: a line across the ground at goal x, or a ring on the terrain.
  const goalMat = new THREE.LineBasicMaterial({ color: COLOURS.goal });
  if (data.goal.disk) {
    const [gx, gy, r, gz] = data.goal.disk;
    const pts = [];
    for (let k = 0; k <= 64; k++) {
      const a = (2 * Math.PI * k) / 64;
      pts.push(new THREE.Vector3(gx + r * Math.cos(a), gy + r * Math.sin(a), gz + 0.003));
    }
    world.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts), goalMat));
  } else {
    const top = Math.max(0, ...data.terrain.steps.map((s) => s[2]), mapRange ? mapRange[1] : 0,
      ...data.terrain.boxes.map((b) => b.center[2] + 0.5 * b.size[2])) + 0.002;
    const g = new THREE.PlaneGeometry(yspan, 0.08);
    const plane = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ color: COLOURS.goal, transparent: true, opacity: 0.15, side: THREE.DoubleSide, depthWrite: false }));
    plane.rotation.set(Math.PI / 2, Math.PI / 2, 0);
    plane.position.set(data.goal.x, ymid, top + 0.04);
    world.add(plane);
    world.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints([
      new THREE.Vector3(data.goal.x, ext[2], top), new THREE.Vector3(data.goal.x, ext[3], top)]), goalMat));
  }
  // The body's path over the whole plan, faint.
  world.add(new THREE.Line(
    new THREE.BufferGeometry().setFromPoints(poses.map((p) => new THREE.Vector3(p.line.body.x, p.line.body.y, p.line.body.z))),
    new THREE.LineBasicMaterial({ color: COLOURS.trail, transparent: true, opacity: 0.6 })));

  // The robot.
  const R = data.robot;
  const r = R.radius;
  const bodyMat = standard(COLOURS.body);
  const limbMat = standard(COLOURS.limb);
  const standMat = standard(COLOURS.stand);
  const swingMat = standard(COLOURS.swing);
  const manipMat = standard(COLOURS.manipulator);
  const stopMat = stopColour ? standard(stopColour, { emissive: stopColour, emissiveIntensity: 0.25 }) : null;
  const bodyGeom = new THREE.BoxGeometry(R.body[0], R.body[1], R.body[2]);
  const bodyMesh = new THREE.Mesh(bodyGeom, bodyMat);
  const bodyEdges = edgesOf(bodyGeom, 0x1f2933);
  bodyMesh.add(bodyEdges);
  // The body's forward direction: a small nose on +x.
  const nose = new THREE.Mesh(new THREE.ConeGeometry(0.012, 0.03, 12), standard(0xf4f6f8));
  nose.rotation.set(0, 0, -Math.PI / 2);
  nose.position.set(0.5 * R.body[0] + 0.015, 0, 0);
  bodyMesh.add(nose);
  world.add(bodyMesh);
  const unitCylinder = new THREE.CylinderGeometry(1, 1, 1, 14);
  const ball = new THREE.SphereGeometry(1, 18, 12);
  const Y = new THREE.Vector3(0, 1, 0);
  const limbs = R.limbs.map((l) => {
    const manipulator = l.role === 'manipulator';
    const o = {
      manipulator,
      thigh: new THREE.Mesh(unitCylinder, manipulator ? manipMat : limbMat),
      shank: new THREE.Mesh(unitCylinder, manipulator ? manipMat : limbMat),
      knee: new THREE.Mesh(ball, manipulator ? manipMat : limbMat),
      foot: new THREE.Mesh(ball, manipulator ? manipMat : standMat),
      arrow: new THREE.ArrowHelper(new THREE.Vector3(0, 0, 1), new THREE.Vector3(), 0.1, COLOURS.force, 0.025, 0.014),
    };
    // Forces are drawn over the legs they run along (not hidden inside them).
    for (const m of [o.arrow.line.material, o.arrow.cone.material]) m.depthTest = false;
    o.arrow.renderOrder = 10;
    o.knee.scale.setScalar(r * 1.15);
    o.foot.scale.setScalar(manipulator ? r * 0.8 : r);
    for (const m of [o.thigh, o.shank, o.knee, o.foot, o.arrow]) world.add(m);
    return o;
  });
  const tmpA = new THREE.Vector3(), tmpB = new THREE.Vector3(), tmpD = new THREE.Vector3();
  function segment(mesh, a, b, radius) {
    tmpA.fromArray(a); tmpB.fromArray(b);
    tmpD.subVectors(tmpB, tmpA);
    const len = tmpD.length();
    mesh.position.addVectors(tmpA, tmpB).multiplyScalar(0.5);
    mesh.scale.set(radius, Math.max(len, 1e-6), radius);
    if (len > 0) mesh.quaternion.setFromUnitVectors(Y, tmpD.divideScalar(len));
  }

  // The support polygon (a fan over its corners), the centre of mass and its margin circle.
  const MAX_CORNERS = 8;
  const supportPos = new THREE.BufferAttribute(new Float32Array(MAX_CORNERS * 3 * 3), 3);
  const supportGeom = new THREE.BufferGeometry();
  supportGeom.setAttribute('position', supportPos);
  const supportMesh = new THREE.Mesh(supportGeom, new THREE.MeshBasicMaterial({ color: COLOURS.support, transparent: true, opacity: 0.28, side: THREE.DoubleSide, depthWrite: false }));
  const outlinePos = new THREE.BufferAttribute(new Float32Array(MAX_CORNERS * 3), 3);
  const outlineGeom = new THREE.BufferGeometry();
  outlineGeom.setAttribute('position', outlinePos);
  const outline = new THREE.LineLoop(outlineGeom, new THREE.LineBasicMaterial({ color: COLOURS.support }));
  world.add(supportMesh, outline);
  const comMesh = new THREE.Mesh(ball, standard(COLOURS.com));
  comMesh.scale.setScalar(0.009);
  const comDrop = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3(0, 0, -1)]), new THREE.LineBasicMaterial({ color: COLOURS.com }));
  const ring = [];
  for (let k = 0; k <= 64; k++) ring.push(new THREE.Vector3(Math.cos((2 * Math.PI * k) / 64), Math.sin((2 * Math.PI * k) / 64), 0));
  const marginMat = new THREE.LineBasicMaterial({ color: COLOURS.com });
  const marginRing = new THREE.Line(new THREE.BufferGeometry().setFromPoints(ring), marginMat);
  const comDot = new THREE.Mesh(new THREE.CircleGeometry(0.006, 20), new THREE.MeshBasicMaterial({ color: COLOURS.com }));
  world.add(comMesh, comDrop, marginRing, comDot);

  // The swinging foot's path.
  let pathCapacity = 64;
  let pathGeom = new THREE.BufferGeometry();
  pathGeom.setAttribute('position', new THREE.BufferAttribute(new Float32Array(pathCapacity * 3), 3));
  const pathMat = new THREE.LineBasicMaterial({ color: COLOURS.path });
  const pathFaint = new THREE.LineBasicMaterial({ color: COLOURS.path, transparent: true, opacity: 0.45 });
  const pathLine = new THREE.Line(pathGeom, pathMat);
  world.add(pathLine);
  // Its waypoints as beads (a line is one pixel wide).
  const beadMat = new THREE.MeshBasicMaterial({ color: COLOURS.path });
  const beads = Array.from({ length: 24 }, () => {
    const b = new THREE.Mesh(ball, beadMat);
    b.scale.setScalar(0.004);
    b.visible = false;
    world.add(b);
    return b;
  });

  // ---- camera --------------------------------------------------------------------------------
  const controls = renderer ? new THREE.OrbitControls(camera, renderer.domElement) : null;
  const bounds = new THREE.Box3();
  for (const p of poses) {
    bounds.expandByPoint(tmpA.set(p.line.body.x, p.line.body.y, p.line.body.z));
    for (const l of p.limbs) bounds.expandByPoint(tmpA.fromArray(l.tip));
  }
  bounds.expandByPoint(tmpA.set(data.goal.x, ymid, bounds.min.z));
  const centre = bounds.getCenter(new THREE.Vector3());
  const size = Math.max(bounds.getSize(new THREE.Vector3()).length(), 0.6);
  let camMode = 'perspective';
  const followed = new THREE.Vector3();
  function setCamera(mode) {
    camMode = mode;
    for (const b of document.querySelectorAll('#cameras button')) b.setAttribute('aria-pressed', String(b.dataset.cam === mode));
    const p = poses[current].line.body;
    const target = mode === 'follow' ? new THREE.Vector3(p.x, p.y, p.z) : centre.clone();
    // Side and top: from afar through a narrow lens, nearly without perspective, as a drawing.
    const flat = mode === 'side' || mode === 'top';
    camera.fov = flat ? 10 : 40;
    camera.updateProjectionMatrix();
    const d = mode === 'follow' ? 1.1 : flat ? size * 4.6 : size * 1.25;
    const dir = {
      perspective: [-0.45, -1, 0.7], side: [0, -1, 0.02], top: [0, -0.002, 1], follow: [-0.7, -1, 0.6],
    }[mode];
    const v = new THREE.Vector3(dir[0], dir[1], dir[2]).normalize().multiplyScalar(d);
    camera.position.copy(target).add(v);
    followed.set(p.x, p.y, p.z);
    if (controls) {
      controls.target.copy(target);
      controls.update();
    } else {
      camera.lookAt(target);
    }
    requestRender();
  }

  // ---- panels --------------------------------------------------------------------------------
  $('summary').textContent = data.summary;
  const slider = $('slider');
  slider.max = String(Math.max(N - 1, 0));
  // Table 2: one row per gene.
  const table = document.createElement('table');
  table.innerHTML = '<colgroup><col class="n"><col class="n"><col></colgroup><thead><tr><th>script #</th><th>action #</th><th>module</th></tr></thead>';
  const tbody = document.createElement('tbody');
  const rows = data.plan.map((g) => {
    const tr = document.createElement('tr');
    if (!g.executed) tr.className = 'unrun';
    if (data.stop.module === g.script) tr.classList.add('stopped');
    for (const t of [g.script, String(g.action).padStart(3, '0'), g.name]) {
      const td = document.createElement('td');
      td.textContent = t;
      tr.appendChild(td);
    }
    tr.addEventListener('click', () => { const i = moduleFirst.get(g.script); if (i !== undefined) setPose(i); });
    tbody.appendChild(tr);
    return tr;
  });
  table.appendChild(tbody);
  $('table').appendChild(table);
  // Torque bars: a row per limb, a bar per joint.
  const torques = $('torques');
  torques.className = 'bars';
  const names = { hip_yaw: 'hip yaw', hip_pitch: 'hip pitch', knee: 'knee' };
  torques.appendChild(Object.assign(document.createElement('span'), { className: 'head', textContent: 'limb' }));
  R.joint_names.forEach((j, k) => torques.appendChild(Object.assign(document.createElement('span'), { className: 'head', textContent: `${names[j] || j} (${R.torque_limits[k]} N m)` })));
  const bars = R.limbs.map((l) => {
    torques.appendChild(Object.assign(document.createElement('span'), { textContent: `${l.id} ${l.role === 'leg' ? 'leg' : 'arm'}` }));
    return [0, 1, 2].map(() => {
      const bar = document.createElement('div');
      bar.className = 'bar';
      const fill = document.createElement('b');
      const label = document.createElement('span');
      bar.append(fill, label);
      torques.appendChild(bar);
      return { fill, label };
    });
  });
  function setBar(b, ratio) {
    b.fill.style.width = `${Math.min(Math.max(ratio, 0), 1) * 100}%`;
    b.fill.className = ratio > 1 ? 'hot' : ratio > 0.75 ? 'warm' : '';
    b.label.textContent = ratio.toFixed(2);
  }
  const energyBar = document.createElement('div');
  energyBar.className = 'bar';
  const energyFill = document.createElement('b');
  const energyLabel = document.createElement('span');
  energyBar.append(energyFill, energyLabel);
  $('energy').appendChild(energyBar);
  // The stability margin over the plan: drawn once, the current pose marked over it.
  const chart = $('margin-chart');
  const ctx = chart.getContext('2d');
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  chart.width = 340 * dpr; chart.height = 110 * dpr;
  ctx.scale(dpr, dpr);
  const margins = poses.map((p) => (typeof p.line.com_margin_m === 'number' && isFinite(p.line.com_margin_m) ? p.line.com_margin_m * 1000 : null));
  const finite = margins.filter((m) => m !== null);
  const mlo = Math.min(0, ...finite), mhi = Math.max(data.stability_margin * 1000 * 2, ...finite);
  const cw = 340, ch = 110, pad = 20;
  const cx = (i) => pad + (N > 1 ? (i / (N - 1)) * (cw - pad - 4) : 0);
  const cy = (m) => ch - 14 - ((m - mlo) / (mhi - mlo || 1)) * (ch - 22);
  const backdrop = document.createElement('canvas');
  backdrop.width = chart.width; backdrop.height = chart.height;
  {
    const b = backdrop.getContext('2d');
    b.scale(dpr, dpr);
    b.fillStyle = '#fff'; b.fillRect(0, 0, cw, ch);
    b.strokeStyle = '#9aa5b1'; b.lineWidth = 1;
    b.beginPath(); b.moveTo(pad, cy(0)); b.lineTo(cw - 4, cy(0)); b.stroke();
    b.setLineDash([4, 3]); b.strokeStyle = '#c62828';
    b.beginPath(); b.moveTo(pad, cy(data.stability_margin * 1000)); b.lineTo(cw - 4, cy(data.stability_margin * 1000)); b.stroke();
    b.setLineDash([]);
    b.strokeStyle = '#2e86de'; b.lineWidth = 1.3;
    b.beginPath();
    let pen = false;
    margins.forEach((m, i) => { if (m === null) { pen = false; return; } if (pen) b.lineTo(cx(i), cy(m)); else b.moveTo(cx(i), cy(m)); pen = true; });
    b.stroke();
    b.fillStyle = '#52606d'; b.font = '10px sans-serif';
    b.fillText(mhi.toFixed(0), 1, cy(mhi) + 8);
    b.fillText('0', 1, cy(0) + 3);
    b.fillText('pose', cw - 28, ch - 2);
    if (stopColour) { b.fillStyle = stopColour; b.beginPath(); b.arc(cx(N - 1), cy(margins[N - 1] ?? 0), 3.5, 0, 2 * Math.PI); b.fill(); }
  }
  function drawChart(i) {
    ctx.clearRect(0, 0, cw, ch);
    ctx.drawImage(backdrop, 0, 0, cw, ch);
    ctx.strokeStyle = '#1f2933'; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(cx(i), 2); ctx.lineTo(cx(i), ch - 12); ctx.stroke();
    if (margins[i] !== null) { ctx.fillStyle = '#1f2933'; ctx.beginPath(); ctx.arc(cx(i), cy(margins[i]), 3, 0, 2 * Math.PI); ctx.fill(); }
  }
  chart.addEventListener('click', (e) => {
    const rect = chart.getBoundingClientRect();
    const f = (e.clientX - rect.left - pad) / (cw - pad - 4);
    setPose(Math.round(Math.min(Math.max(f, 0), 1) * (N - 1)));
  });
  // The figures of the pose, its stop on the last one.
  const figures = $('figures');
  const figure = (label) => {
    const dt = document.createElement('dt'); dt.textContent = label;
    const dd = document.createElement('dd');
    figures.append(dt, dd);
    return dd;
  };
  const fig = {
    margin: figure('com margin'), force: figure('least contact force'), torque: figure('largest torque ratio'),
    clearance: figure('body clearance'), body: figure('body x, y, z'), rpy: figure('roll, pitch, yaw'), stop: figure('stop'),
  };
  const mm = (v) => (typeof v === 'number' && isFinite(v) ? `${(v * 1000).toFixed(1)} mm` : '-');
  const banner = $('banner');

  // ---- drawing a pose ------------------------------------------------------------------------
  let current = 0;
  let lastRow = null;
  let lastLine = null;
  const moduleLine = $('module-line');
  const tableBox = $('table');
  const rowHeight = rows.length ? Math.max(rows[0].getBoundingClientRect().height, 1) : 18;
  const tableHeight = tableBox.clientHeight;
  function draw(i, now) {
    const p = poses[i];
    const L = p.line;
    const atStop = i === N - 1 && stopColour !== null;
    bodyMesh.position.set(L.body.x, L.body.y, L.body.z);
    bodyMesh.quaternion.set(p.quat[1], p.quat[2], p.quat[3], p.quat[0]);
    bodyMesh.material = atStop ? stopMat : bodyMat;
    p.limbs.forEach((d, k) => {
      const o = limbs[k];
      const standing = L.feet[k].contact;
      segment(o.thigh, d.hip, d.knee, r);
      segment(o.shank, d.knee, d.tip, r);
      o.knee.position.fromArray(d.knee);
      o.foot.position.fromArray(d.tip);
      const mat = atStop ? stopMat : o.manipulator ? manipMat : standing ? standMat : swingMat;
      o.foot.material = mat;
      o.thigh.material = o.shank.material = o.knee.material = atStop ? stopMat : o.manipulator ? manipMat : limbMat;
      if (d.force && forceScale > 0) {
        tmpD.fromArray(d.force);
        const len = tmpD.length() * forceScale;
        o.arrow.visible = len > 1e-4;
        if (o.arrow.visible) {
          // From the contact point (the foot's bottom), pointing where the terrain pushes.
          o.arrow.position.set(L.feet[k].x, L.feet[k].y, L.feet[k].z);
          o.arrow.setDirection(tmpD.normalize());
          o.arrow.setLength(len, Math.min(0.025, 0.4 * len), Math.min(0.014, 0.25 * len));
        }
      } else {
        o.arrow.visible = false;
      }
    });
    // Support polygon and centre of mass.
    const s = p.support;
    let zs = 0;
    for (const c of s) zs += c[2];
    zs = s.length ? zs / s.length : Math.min(...L.feet.map((f) => f.z));
    const lift = 0.002;
    const sp = supportPos.array, op = outlinePos.array;
    let n = 0;
    for (let k = 1; k + 1 < s.length && k + 1 < MAX_CORNERS; k++) {
      for (const c of [s[0], s[k], s[k + 1]]) { sp[n++] = c[0]; sp[n++] = c[1]; sp[n++] = c[2] + lift; }
    }
    supportGeom.setDrawRange(0, n / 3);
    supportPos.needsUpdate = true;
    const corners = Math.min(s.length, MAX_CORNERS);
    for (let k = 0; k < corners; k++) { op[3 * k] = s[k][0]; op[3 * k + 1] = s[k][1]; op[3 * k + 2] = s[k][2] + lift; }
    outlineGeom.setDrawRange(0, corners);
    outlinePos.needsUpdate = true;
    supportMesh.visible = outline.visible = corners >= 3;
    comMesh.position.fromArray(p.com);
    comDrop.position.fromArray(p.com);
    comDrop.scale.set(1, 1, Math.max(p.com[2] - zs, 1e-3));
    const margin = L.com_margin_m;
    const ok = typeof margin === 'number' && isFinite(margin);
    marginRing.visible = ok && Math.abs(margin) > 1e-5;
    marginRing.position.set(p.com[0], p.com[1], zs + lift);
    if (ok) marginRing.scale.setScalar(Math.max(Math.abs(margin), 1e-5));
    marginMat.color.set(!ok || margin < 0 ? 0xc62828 : margin < data.stability_margin ? 0xf39c12 : 0x27ae60);
    comDot.position.set(p.com[0], p.com[1], zs + lift);
    // The swing's path: this line's, or faint, the swing of this line's module.
    const si = L.path ? i : moduleSwing.get(L.index);
    const path = si !== undefined ? poses[si].line.path : null;
    pathLine.visible = !!path;
    if (path) {
      const w = path.waypoints;
      const first = poses[si - 1] ? poses[si - 1].line.feet.find((f) => f.limb === path.limb) : null;
      const pts = first ? [[first.x, first.y, first.z]].concat(w) : w;
      if (pts.length > pathCapacity) {
        pathCapacity = 2 * pts.length;
        pathGeom.setAttribute('position', new THREE.BufferAttribute(new Float32Array(pathCapacity * 3), 3));
      }
      const a = pathGeom.getAttribute('position');
      pts.forEach((q, k) => { a.array[3 * k] = q[0]; a.array[3 * k + 1] = q[1]; a.array[3 * k + 2] = q[2]; });
      a.needsUpdate = true;
      pathGeom.setDrawRange(0, pts.length);
      pathLine.material = si === i ? pathMat : pathFaint;
    }
    beads.forEach((b, k) => {
      b.visible = !!path && k < path.waypoints.length;
      if (b.visible) b.position.fromArray(path.waypoints[k]);
    });
    drawPanels(i, now);
    // What is drawn, for scripts and bookmarks.
    body.dataset.pose = String(i);
    body.dataset.module = String(L.module);
    body.dataset.phase = L.phase;
  }
  // The panels of pose i: while playing at most every PANEL_EVERY ms (text and bars need not
  // change faster than one reads them; the 3D view does), else at once.
  const PANEL_EVERY = 100;
  let panelsAt = -Infinity;
  let panelsOf = -1;
  function drawPanels(i, now) {
    if (playing && now !== undefined && now - panelsAt < PANEL_EVERY) return;
    panelsAt = now === undefined ? performance.now() : now;
    panelsOf = i;
    const p = poses[i];
    const L = p.line;
    const margin = L.com_margin_m;
    const ok = typeof margin === 'number' && isFinite(margin);
    p.limbs.forEach((d, k) => d.ratio.forEach((q, j) => setBar(bars[k][j], q)));
    const line = `${L.index}/${L.module}/${L.phase}`;
    if (line !== lastLine) {
      const macro = L.within_macro ? ` <small>in macro ${L.within_macro}</small>` : '';
      moduleLine.innerHTML = L.index === 0
        ? 'start pose'
        : `script # ${L.index} of ${data.plan.length} &middot; action # ${String(L.module).padStart(3, '0')} ${escapeHtml(p.name)}${macro} <span class="phase">${L.phase}</span>`;
      lastLine = line;
    }
    fig.margin.textContent = mm(margin);
    fig.margin.className = ok && margin >= data.stability_margin ? '' : 'bad';
    fig.force.textContent = typeof L.min_contact_force_n === 'number' ? `${L.min_contact_force_n.toFixed(2)} N` : '-';
    fig.torque.textContent = typeof L.max_torque_ratio === 'number' ? L.max_torque_ratio.toFixed(3) : '-';
    fig.torque.className = L.max_torque_ratio > 1 ? 'bad' : '';
    fig.clearance.textContent = mm(L.body_clearance_m);
    fig.body.textContent = `${L.body.x.toFixed(4)}, ${L.body.y.toFixed(4)}, ${L.body.z.toFixed(4)} m`;
    const deg = (a) => ((a * 180) / Math.PI).toFixed(1);
    fig.rpy.textContent = `${deg(L.body.roll)}, ${deg(L.body.pitch)}, ${deg(L.body.yaw)} deg`;
    fig.stop.textContent = L.stop ? (typeof L.stop === 'string' ? L.stop : `${L.stop.constraint}: ${L.stop.detail}`) : '-';
    fig.stop.className = L.stop && typeof L.stop !== 'string' ? 'bad' : '';
    const budget = data.energy_budget;
    energyFill.style.width = `${budget > 0 ? Math.min(p.energy / budget, 1) * 100 : 0}%`;
    energyFill.className = p.energy > budget ? 'hot' : '';
    energyLabel.textContent = `${p.energy.toFixed(2)} J of ${budget} J`;
    drawChart(i);
    const row = L.index > 0 ? rows[L.index - 1] : null;
    if (row !== lastRow) {
      if (lastRow) lastRow.classList.remove('current');
      if (row) {
        row.classList.add('current');
        // Rows are of one height: the row's place is known without asking for a layout (which
        // would lay the page out again every frame).
        const top = rowHeight * (L.index - 1);
        if (top < tableBox.scrollTop + rowHeight || top > tableBox.scrollTop + tableHeight - 2 * rowHeight) tableBox.scrollTop = top - tableHeight / 2;
      }
      lastRow = row;
    }
    // The banner: how the plan ends, on its last pose.
    if (i === N - 1) {
      banner.hidden = false;
      if (data.stop.kind === 'violated') {
        banner.className = '';
        banner.style.background = stopColour;
        banner.textContent = `Stopped at module #${data.stop.module}: ${data.stop.constraint.replace(/_/g, ' ')}: ${data.stop.detail}`;
      } else {
        banner.style.background = '';
        banner.className = data.stop.kind;
        banner.textContent = data.stop.kind === 'reached' ? 'Goal reached' : 'The plan ran out before the goal';
      }
    } else {
      banner.hidden = true;
    }
    $('counter').textContent = `pose ${i} of ${N - 1}`;
    if (Number(slider.value) !== i) slider.value = String(i);
  }
  function escapeHtml(s) {
    return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
  }

  // ---- rendering -----------------------------------------------------------------------------
  let renderQueued = false;
  let frames = 0;
  // Milliseconds spent drawing poses (the scene's objects and the panels) and rendering.
  const spent = { draw: 0, render: 0, draws: 0 };
  function render() {
    renderQueued = false;
    if (!renderer) return;
    const t0 = performance.now();
    if (camMode === 'follow') {
      const b = poses[current].line.body;
      tmpA.set(b.x, b.y, b.z).sub(followed);
      if (tmpA.lengthSq() > 0) {
        camera.position.add(tmpA);
        if (controls) { controls.target.add(tmpA); controls.update(); }
        followed.set(b.x, b.y, b.z);
      }
    }
    renderer.render(world, camera);
    frames++;
    spent.render += performance.now() - t0;
  }
  function requestRender() {
    if (!renderQueued && !playing) {
      renderQueued = true;
      requestAnimationFrame(render);
    }
  }
  function resize() {
    const w = Math.max(viewEl.clientWidth, 1), h = Math.max(viewEl.clientHeight, 1);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    if (renderer) renderer.setSize(w, h, true);
    requestRender();
  }
  if (typeof ResizeObserver === 'function') new ResizeObserver(resize).observe(viewEl);
  window.addEventListener('resize', resize);
  if (controls) controls.addEventListener('change', requestRender);

  function setPose(i, keepHash, now) {
    const n = Math.min(Math.max(Math.round(Number(i)) || 0, 0), N - 1);
    current = n;
    const t0 = performance.now();
    draw(n, now);
    spent.draw += performance.now() - t0;
    spent.draws++;
    if (!keepHash && !playing) writeHash();
    requestRender();
    return n;
  }
  function writeHash() {
    const h = `#pose=${current}`;
    if (location.hash !== h) {
      try { history.replaceState(null, '', h); } catch (e) { /* a page that cannot keep its hash still draws */ }
    }
  }

  // ---- playing -------------------------------------------------------------------------------
  const BASE_RATE = 20; // poses a second at 1x
  let playing = false;
  let speed = 1;
  let carry = 0;
  let lastTime = null;
  const frameTimes = [];
  let interval = 1000 / 60;
  let resolvedAt = 0;
  function setResolution(level) {
    if (!renderer || level === resolution) return;
    resolution = level;
    renderer.setPixelRatio(FULL_RATIO * RESOLUTIONS[level]);
  }
  // Lowers the resolution a step when frames have come slower than 36 a second for a while (a
  // margin over 30), raises it when they come faster than 55 (each change waits half a second).
  let adapting = true;
  function adapt(t, dt) {
    interval = 0.85 * interval + 0.15 * dt;
    if (!adapting) return;
    if (t - resolvedAt < 500) return;
    if (interval > 1000 / 36 && resolution < RESOLUTIONS.length - 1) {
      setResolution(resolution + 1);
      resolvedAt = t;
    } else if (interval < 1000 / 55 && resolution > 0) {
      setResolution(resolution - 1);
      resolvedAt = t;
    }
  }
  function tick(t) {
    if (!playing) return;
    if (lastTime !== null) {
      adapt(t, t - lastTime);
      carry += ((t - lastTime) / 1000) * BASE_RATE * speed;
      const step = Math.floor(carry);
      if (step > 0) {
        carry -= step;
        if (current + step >= N - 1) {
          setPose(N - 1, true);
          pause();
          render();
          return;
        }
        setPose(current + step, true, t);
      }
    }
    lastTime = t;
    render();
    frameTimes.push(t);
    while (frameTimes.length > 0 && t - frameTimes[0] > 1000) frameTimes.shift();
    if (panelsAt === t) $('hud').textContent = `${frameTimes.length} fps \u00b7 ${speed}\u00d7${resolution ? ` \u00b7 ${Math.round(RESOLUTIONS[resolution] * 100)}% resolution` : ''}`;
    requestAnimationFrame(tick);
  }
  function play() {
    if (playing) return;
    if (current >= N - 1) setPose(0, true);
    playing = true;
    lastTime = null;
    interval = 1000 / 60;
    resolvedAt = performance.now();
    setResolution(adapting ? playResolution : 0);
    carry = 0;
    frameTimes.length = 0;
    $('play').textContent = 'Pause';
    requestAnimationFrame(tick);
  }
  function pause() {
    if (!playing) return;
    playing = false;
    playResolution = resolution;
    setResolution(0);
    if (panelsOf !== current) drawPanels(current);
    $('play').textContent = 'Play';
    $('hud').textContent = '';
    writeHash();
    requestRender();
  }
  // The next (previous) module's end: the pose after (before) this one that ends a module.
  function stepModule(dir) {
    let i = current + dir;
    while (i > 0 && i < N - 1 && poses[i].line.phase !== 'end') i += dir;
    setPose(i);
  }
  // Frames a second while playing from pose 0 for `seconds` (at most the whole plan), measured
  // from requestAnimationFrame's timestamps: what a user sees.
  // `full`: at full resolution throughout (no adapting), for comparison.
  function measure(seconds, atSpeed, full) {
    const wanted = (seconds || 3) * 1000;
    return new Promise((resolve) => {
      pause();
      adapting = !full;
      if (atSpeed) { speed = Number(atSpeed); $('speed').value = String(speed); }
      setPose(0, true);
      const start = frames;
      let t0 = null, tn = null;
      play();
      const watch = (t) => {
        if (t0 === null) t0 = t;
        tn = t;
        if (playing && t - t0 < wanted) { requestAnimationFrame(watch); return; }
        const drawn = frames - start;
        const settled = RESOLUTIONS[resolution];
        pause();
        adapting = true;
        resolve({ fps: (drawn - 1) / Math.max((tn - t0) / 1000, 1e-3), frames: drawn, seconds: (tn - t0) / 1000, poses: current, resolution: settled });
      };
      requestAnimationFrame(watch);
    });
  }

  // ---- controls ------------------------------------------------------------------------------
  $('play').addEventListener('click', () => (playing ? pause() : play()));
  $('prev').addEventListener('click', () => { pause(); setPose(current - 1); });
  $('next').addEventListener('click', () => { pause(); setPose(current + 1); });
  slider.addEventListener('input', () => { pause(); setPose(Number(slider.value)); });
  $('speed').addEventListener('change', (e) => { speed = Number(e.target.value) || 1; });
  for (const b of document.querySelectorAll('#cameras button')) b.addEventListener('click', () => setCamera(b.dataset.cam));
  document.addEventListener('keydown', (e) => {
    if (e.target && e.target.tagName === 'SELECT') return;
    const keys = {
      ArrowRight: () => (e.shiftKey ? stepModule(1) : setPose(current + 1)),
      ArrowLeft: () => (e.shiftKey ? stepModule(-1) : setPose(current - 1)),
      Home: () => setPose(0),
      End: () => setPose(N - 1),
      ' ': () => (playing ? pause() : play()),
      1: () => setCamera('perspective'), 2: () => setCamera('side'), 3: () => setCamera('top'), 4: () => setCamera('follow'),
    };
    const f = keys[e.key];
    if (!f) return;
    e.preventDefault();
    if (e.key !== ' ') pause();
    f();
  });
  function poseOfHash() {
    const m = /(?:^#|&)pose=(\d+)/.exec(location.hash);
    return m ? Number(m[1]) : 0;
  }
  window.addEventListener('hashchange', () => { if (poseOfHash() !== current) setPose(poseOfHash(), true); });

  // ---- the hook ------------------------------------------------------------------------------
  window.selfplanView = {
    /** Trace lines (poses) in the plan. */
    count: N,
    /** The pose drawn now. */
    pose: () => current,
    /** Draws trace line `n` (clamped); returns the pose drawn. */
    setPose: (n) => { pause(); return setPose(n); },
    /** Trace line `n` as `verify --trace` wrote it. */
    line: (n) => poses[n].line,
    /** What is drawn: the pose, its module and phase, the body's pose and the feet. */
    drawn: () => {
      const L = poses[current].line;
      return { pose: current, index: L.index, module: L.module, phase: L.phase, body: L.body, feet: L.feet, webgl: !!gl };
    },
    play, pause,
    playing: () => playing,
    /** Frames drawn so far. */
    frames: () => frames,
    measure,
    /** Milliseconds spent so far drawing poses and rendering frames, and poses drawn. */
    spent: () => Object.assign({ frames }, spent),
    camera: setCamera,
    errors,
  };

  resize();
  current = Math.min(poseOfHash(), N - 1);
  setCamera(camMode);
  setPose(current, true);
  render();
})();
