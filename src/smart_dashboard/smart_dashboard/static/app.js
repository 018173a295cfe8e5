// SMART dashboard page: live state over a WebSocket, commands over POST /api/command.
// Plain browser JavaScript, no build step, no network resources besides this server.
'use strict';

(function () {
  const SVG_NS = 'http://www.w3.org/2000/svg';
  const $ = (id) => document.getElementById(id);
  const canvas = $('arena');
  const ctx = canvas.getContext('2d');

  const app = {
    view: null, // {width, height, H}
    Hinv: null,
    state: null, // last 'state' message
    frame: null, // ImageBitmap of the last camera frame
    costmap: null, // ImageBitmap of the costmap overlay
    nets: {}, // net name -> layout
    selected: null,
    pickGoal: false,
    ws: null,
    retryMs: 500,
    stats: { states: 0, frames: 0, connects: 0, lastStateAt: 0, lastFrameAt: 0, draws: 0 },
    watchers: [], // {id, x, y, tol, resolve}
  };

  // ------------------------------------------------------------------ geometry
  function invert3(m) {
    const [a, b, c] = m[0], [d, e, f] = m[1], [g, h, i] = m[2];
    const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    const det = a * A + b * B + c * C;
    return [
      [A / det, -(b * i - c * h) / det, (b * f - c * e) / det],
      [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
      [C / det, -(a * h - b * g) / det, (a * e - b * d) / det],
    ];
  }
  function apply(m, x, y) {
    const w = m[2][0] * x + m[2][1] * y + m[2][2];
    return [(m[0][0] * x + m[0][1] * y + m[0][2]) / w, (m[1][0] * x + m[1][1] * y + m[1][2]) / w];
  }
  const toView = (x, y) => apply(app.view.H, x, y);
  const toArena = (u, v) => apply(app.Hinv, u, v);

  function setView(view) {
    app.view = view;
    app.Hinv = invert3(view.H);
    $('view-source').textContent = view.source ? `view: ${view.source}` : '';
    if (canvas.width !== view.width || canvas.height !== view.height) {
      canvas.width = view.width;
      canvas.height = view.height;
    }
    scheduleDraw();
  }

  // ------------------------------------------------------------------ connection
  function setConn(text, cls) {
    const el = $('conn');
    el.textContent = text;
    el.className = 'badge ' + cls;
  }

  function connect() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const ws = new WebSocket(`${proto}//${location.host}/ws`);
    ws.binaryType = 'blob';
    app.ws = ws;
    ws.onopen = () => {
      app.retryMs = 500;
      app.stats.connects += 1;
      setConn('connected', 'ok');
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data === 'string') {
        handle(JSON.parse(ev.data));
      } else {
        createImageBitmap(ev.data).then((bmp) => {
          if (app.frame) app.frame.close();
          app.frame = bmp;
          app.stats.frames += 1;
          app.stats.lastFrameAt = Date.now();
          scheduleDraw();
        }, () => { /* a broken frame: keep the last one */ });
      }
    };
    ws.onclose = () => {
      app.ws = null;
      setConn(`disconnected, retrying in ${(app.retryMs / 1000).toFixed(1)} s`, 'bad');
      setTimeout(connect, app.retryMs);
      app.retryMs = Math.min(app.retryMs * 2, 4000);
    };
    ws.onerror = () => { /* onclose follows and retries */ };
  }

  function handle(msg) {
    switch (msg.type) {
      case 'hello':
        setView(msg.view);
        break;
      case 'view':
        setView(msg.view);
        break;
      case 'state':
        app.state = msg;
        app.stats.states += 1;
        app.stats.lastStateAt = Date.now();
        if (app.watchers.length) noteArrivals(msg, app.stats.lastStateAt);
        if (app.selected === null && msg.robots.length) app.selected = msg.robots[0].id;
        renderSide();
        scheduleDraw();
        break;
      case 'costmap':
        if (!msg.png) {
          app.costmap = null;
          scheduleDraw();
        } else {
          const bytes = Uint8Array.from(atob(msg.png), (c) => c.charCodeAt(0));
          createImageBitmap(new Blob([bytes], { type: 'image/png' })).then((bmp) => {
            app.costmap = bmp;
            scheduleDraw();
          }, () => {});
        }
        break;
      case 'net':
        app.nets[msg.name] = msg.layout;
        for (const el of document.querySelectorAll(`.task[data-net="${CSS.escape(msg.name)}"]`)) {
          el.querySelector('svg').replaceWith(netSvg(msg.layout));
        }
        renderTasks();
        break;
      default:
        break;
    }
  }

  // ------------------------------------------------------------------ drawing
  let drawPending = false;
  function scheduleDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      draw();
    });
  }

  function pxPerMetre(x, y) {
    const [u0, v0] = toView(x, y);
    const [u1, v1] = toView(x + 0.1, y);
    return Math.hypot(u1 - u0, v1 - v0) * 10;
  }

  function polygon(points) {
    ctx.beginPath();
    points.forEach(([x, y], i) => {
      const [u, v] = toView(x, y);
      if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
    });
    ctx.closePath();
  }

  function obstacleOutline(o) {
    if (o.outline && o.outline.length >= 3) return o.outline;
    const c = Math.cos(o.theta || 0), s = Math.sin(o.theta || 0);
    const hx = o.size_x / 2, hy = o.size_y / 2;
    return [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]].map(([a, b]) => [o.x + a * c - b * s, o.y + a * s + b * c]);
  }

  function draw() {
    app.stats.draws += 1;
    const W = canvas.width, H = canvas.height;
    ctx.clearRect(0, 0, W, H);
    if (!app.view) return;
    const st = app.state;
    const L = st ? st.arena.length : 2.0, Wd = st ? st.arena.width : 1.5;
    if (app.frame) {
      ctx.drawImage(app.frame, 0, 0, W, H);
    } else {
      ctx.fillStyle = '#2a2e33';
      ctx.fillRect(0, 0, W, H);
      polygon([[0, 0], [L, 0], [L, Wd], [0, Wd]]);
      ctx.fillStyle = '#d9d4c7';
      ctx.fill();
    }
    if (app.costmap) ctx.drawImage(app.costmap, 0, 0, W, H);
    const k = pxPerMetre(L / 2, Wd / 2);
    // arena outline
    polygon([[0, 0], [L, 0], [L, Wd], [0, Wd]]);
    ctx.strokeStyle = 'rgba(88,166,255,0.8)';
    ctx.lineWidth = Math.max(1, k * 0.004);
    ctx.stroke();
    if (!st) return;
    // obstacles
    for (const o of st.obstacles) {
      polygon(obstacleOutline(o));
      ctx.fillStyle = 'rgba(40,40,40,0.45)';
      ctx.fill();
      ctx.strokeStyle = '#ff7b72';
      ctx.lineWidth = Math.max(1, k * 0.004);
      ctx.stroke();
    }
    // paths
    for (const r of st.robots) {
      if (!r.path || r.path.length < 2) continue;
      ctx.beginPath();
      r.path.forEach(([x, y], i) => {
        const [u, v] = toView(x, y);
        if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
      });
      ctx.strokeStyle = r.id === app.selected ? '#58a6ff' : '#a5d6ff';
      ctx.lineWidth = Math.max(1.5, k * 0.006);
      ctx.setLineDash([k * 0.02, k * 0.012]);
      ctx.stroke();
      ctx.setLineDash([]);
      for (const [x, y] of r.path) {
        const [u, v] = toView(x, y);
        ctx.beginPath();
        ctx.arc(u, v, Math.max(2, k * 0.008), 0, 2 * Math.PI);
        ctx.fillStyle = '#58a6ff';
        ctx.fill();
      }
    }
    // robots
    const now = Date.now();
    for (const r of st.robots) {
      if (r.x === null || r.y === null) continue;
      const [u, v] = toView(r.x, r.y);
      const rad = (r.footprint || 0.1) * k;
      ctx.beginPath();
      ctx.arc(u, v, rad, 0, 2 * Math.PI);
      ctx.setLineDash(r.visible ? [] : [6, 6]);
      ctx.lineWidth = r.id === app.selected ? Math.max(3, k * 0.01) : Math.max(2, k * 0.005);
      ctx.strokeStyle = !r.visible ? '#8b949e' : (r.link && !r.link.connected ? '#f85149' : '#3fb950');
      ctx.stroke();
      ctx.setLineDash([]);
      if (r.theta !== null) {
        const reach = (r.footprint || 0.1) * 1.3;
        const [hu, hv] = toView(r.x + Math.cos(r.theta) * reach, r.y + Math.sin(r.theta) * reach);
        ctx.beginPath();
        ctx.moveTo(u, v);
        ctx.lineTo(hu, hv);
        ctx.stroke();
      }
      ctx.font = `bold ${Math.max(12, Math.round(k * 0.05))}px system-ui, sans-serif`;
      ctx.fillStyle = '#fff';
      ctx.strokeStyle = '#000';
      ctx.lineWidth = 3;
      ctx.textAlign = 'center';
      ctx.textBaseline = 'middle';
      ctx.strokeText(String(r.id), u, v);
      ctx.fillText(String(r.id), u, v);
      notifyWatchers(r, now);
    }
  }

  function near(w, r) {
    return w.id === r.id && r.x !== null && Math.hypot(r.x - w.x, r.y - w.y) <= w.tol;
  }
  function noteArrivals(st, now) {
    for (const w of app.watchers) {
      if (w.received === undefined && st.robots.some((r) => near(w, r))) w.received = now;
    }
  }
  function notifyWatchers(r, now) {
    if (!app.watchers.length) return;
    app.watchers = app.watchers.filter((w) => {
      if (near(w, r)) {
        w.resolve({ received: w.received === undefined ? now : w.received, drawn: now });
        return false;
      }
      return true;
    });
  }

  // ------------------------------------------------------------------ side panels
  const rows = new Map(); // robot id -> {tr, cells}
  function cell(tr, cls) {
    const td = document.createElement('td');
    if (cls) td.className = cls;
    tr.appendChild(td);
    return td;
  }
  function fmt(v, digits) { return v === null || v === undefined ? '–' : v.toFixed(digits); }
  function setText(el, text, cls) {
    if (el.textContent !== text) el.textContent = text;
    if (cls !== undefined && el.className !== cls) el.className = cls;
  }

  function robotRow(r) {
    let row = rows.get(r.id);
    if (row) return row;
    const tr = document.createElement('tr');
    tr.dataset.robot = r.id;
    const selTd = cell(tr);
    const radio = document.createElement('input');
    radio.type = 'radio';
    radio.name = 'robot';
    radio.value = r.id;
    radio.title = `select robot ${r.id}`;
    radio.addEventListener('change', () => select(r.id));
    selTd.appendChild(radio);
    row = {
      tr, radio,
      id: cell(tr), pose: cell(tr, 'num pose'), vis: cell(tr), link: cell(tr, 'wrap'), task: cell(tr, 'wrap'), net: cell(tr, 'wrap'),
    };
    const stopTd = cell(tr);
    const stop = document.createElement('button');
    stop.className = 'stop';
    stop.textContent = 'stop';
    stop.title = `stop robot ${r.id}`;
    stop.dataset.stop = r.id;
    stop.addEventListener('click', () => send({ command: 'stop', robot_id: r.id }));
    stopTd.appendChild(stop);
    tr.addEventListener('click', (ev) => { if (ev.target.tagName !== 'BUTTON') select(r.id); });
    rows.set(r.id, row);
    const body = document.querySelector('#robots tbody');
    const after = [...rows.keys()].filter((k) => k > r.id).sort((a, b) => a - b)[0];
    body.insertBefore(tr, after === undefined ? null : rows.get(after).tr);
    refreshRobotSelects();
    return row;
  }

  function linkText(r) {
    if (r.link) {
      if (!r.link.connected) return ['down' + (r.link.last_error ? ': ' + r.link.last_error : ''), 'bad'];
      if (r.link.busy) return [`${r.link.primitive.toLowerCase()} ${r.link.steps_done}/${r.link.steps_total}`, 'ok'];
      return ['up', 'ok'];
    }
    if (r.diagnostic) {
      const cls = r.diagnostic.level === 'OK' ? 'ok' : (r.diagnostic.level === 'WARN' ? 'warn' : 'bad');
      return [r.diagnostic.message || r.diagnostic.level, cls];
    }
    return ['?', 'muted'];
  }

  function renderSide() {
    const st = app.state;
    for (const r of st.robots) {
      const row = robotRow(r);
      setText(row.id, `${r.id} ${r.kind || ''}`.trim());
      setText(row.pose, r.x === null ? '–'
        : `${fmt(r.x, 3)}, ${fmt(r.y, 3)}, ${r.theta === null ? '–' : (r.theta * 180 / Math.PI).toFixed(0)}°`);
      setText(row.vis, r.visible ? 'yes' : 'no', r.visible ? 'ok' : 'bad');
      const [lt, lc] = linkText(r);
      setText(row.link, lt, lc);
      setText(row.task, r.task ? `${r.task.task_id} (${r.task.state.toLowerCase()})` : '–');
      setText(row.net, r.task ? Object.keys(r.task.marking).join(', ') || '–' : '–');
      row.tr.classList.toggle('selected', r.id === app.selected);
      row.tr.classList.toggle('invisible', !r.visible);
      row.radio.checked = r.id === app.selected;
    }
    const hint = app.selected === null ? '–' : String(app.selected);
    setText($('hint-robot'), hint);
    setText($('fr-robot'), hint);

    const cam = st.camera;
    const camText = {
      live: `camera live ${cam.fps ? cam.fps.toFixed(0) + ' fps' : ''}`,
      stale: 'camera stale',
      waiting: 'camera: waiting for images',
      off: 'camera off',
    }[cam.status] || `camera ${cam.status}`;
    setText($('camera-status'), camText.trim(), 'badge ' + ({ live: 'ok', stale: 'bad', waiting: 'warn' }[cam.status] || ''));
    const w = st.world;
    // The frame number is that of the newest world that changed something: a still arena sends no state.
    const wBad = !w.received || w.stale || w.timed_out;
    const wText = w.timed_out ? 'world: none lately' : !w.received ? 'world: none yet'
      : (w.stale ? 'world stale' : `world #${w.frame_number}`);
    setText($('world-status'), wText, 'badge ' + (wBad ? 'bad' : 'ok'));

    const alerts = $('alerts');
    const want = st.alerts.join('\n');
    if (alerts.dataset.text !== want) {
      alerts.dataset.text = want;
      alerts.replaceChildren(...st.alerts.map((a) => Object.assign(document.createElement('li'), { textContent: a })));
    }
    const diags = $('diagnostics');
    const dText = JSON.stringify(st.diagnostics.map((d) => [d.name, d.level, d.message]));
    if (diags.dataset.text !== dText) {
      diags.dataset.text = dText;
      diags.replaceChildren(...st.diagnostics.map((d) => {
        const li = document.createElement('li');
        li.className = d.level === 'OK' ? 'ok' : (d.level === 'WARN' ? 'warn' : 'bad');
        li.textContent = `${d.name}: ${d.level}${d.message ? ' — ' + d.message : ''}`;
        return li;
      }));
    }
    renderTasks();
    renderNets();
  }

  // The nets the supervisor has loaded (built-in, examples, task folders, loaded at run time);
  // a click draws one (GET /api/nets/<name>, from the PNML the supervisor listed).
  function renderNets() {
    const list = $('nets');
    const nets = app.state.nets || [];
    const text = nets.map((n) => `${n.name}|${n.origin}|${n.summary}`).join('\n');
    $('no-nets').style.display = nets.length ? 'none' : '';
    if (list.dataset.text === text) return;
    list.dataset.text = text;
    list.replaceChildren(...nets.map((n) => {
      const li = document.createElement('li');
      li.dataset.net = n.name;
      li.title = n.summary;
      const b = Object.assign(document.createElement('button'), { textContent: n.name, className: 'net-name' });
      b.addEventListener('click', () => showNet(n.name));
      li.append(b, Object.assign(document.createElement('span'), { className: 'muted', textContent: ` ${n.origin}` }));
      return li;
    }));
    const shown = $('net-preview').dataset.net;
    if (shown && nets.some((n) => n.name === shown)) showNet(shown);  // a replaced net is drawn anew
  }

  function showNet(name) {
    fetch(`/api/nets/${encodeURIComponent(name)}`, { cache: 'no-store' })
      .then((r) => (r.ok ? r.json() : Promise.reject(new Error(r.statusText))))
      .then((layout) => {
        const box = $('net-preview');
        box.dataset.net = name;
        box.replaceChildren(Object.assign(document.createElement('b'), { textContent: name }), netSvg(layout));
      }, () => {});
  }

  function refreshRobotSelects() {
    const ids = [...rows.keys()].sort((a, b) => a - b);
    for (const [sel, pick] of [[$('cp-blocked'), 0], [$('cp-helper'), 1]]) {
      const keep = sel.value;
      sel.replaceChildren(...ids.map((id) => Object.assign(document.createElement('option'), { value: id, textContent: `robot ${id}` })));
      if (ids.map(String).includes(keep) && sel.dataset.chosen) sel.value = keep;
      else if (ids.length > pick) sel.value = String(ids[pick]);
    }
  }

  function select(id) {
    app.selected = id;
    if (app.state) renderSide();
    scheduleDraw();
  }

  // ------------------------------------------------------------------ tasks and nets
  const taskCards = new Map();
  function renderTasks() {
    const st = app.state;
    if (!st) return;
    const container = $('tasks');
    const present = new Set();
    for (const t of st.tasks) {
      present.add(t.task_id);
      let card = taskCards.get(t.task_id);
      if (!card) {
        const div = document.createElement('div');
        div.className = 'task';
        div.dataset.net = t.net;
        div.dataset.task = t.task_id;
        const head = document.createElement('div');
        head.className = 'task-head';
        div.appendChild(head);
        div.appendChild(app.nets[t.net] ? netSvg(app.nets[t.net]) : document.createElementNS(SVG_NS, 'svg'));
        container.appendChild(div);
        card = { div, head };
        taskCards.set(t.task_id, card);
      }
      const cls = { RUNNING: 'ok', PAUSED: 'warn', DONE: 'muted', FAILED: 'bad', CANCELLED: 'muted' }[t.state] || '';
      const headText = `${t.task_id}|${t.net}|${t.robot_ids}|${t.state}|${t.last_transition}|${t.message}`;
      if (card.head.dataset.text !== headText) {
        card.head.dataset.text = headText;
        card.head.replaceChildren(
          Object.assign(document.createElement('b'), { textContent: t.task_id }),
          Object.assign(document.createElement('span'), { textContent: `${t.net}, robots ${t.robot_ids.join(', ')}` }),
          Object.assign(document.createElement('span'), { className: cls, textContent: t.state }),
          Object.assign(document.createElement('span'), { className: 'muted', textContent: t.last_transition ? `last: ${t.last_transition}` : '' }),
          Object.assign(document.createElement('span'), { className: 'muted', textContent: t.message }),
        );
      }
      markSvg(card.div.querySelector('svg'), t);
    }
    for (const [id, card] of taskCards) {
      if (!present.has(id)) {
        card.div.remove();
        taskCards.delete(id);
      }
    }
    $('no-tasks').style.display = st.tasks.length ? 'none' : '';
  }

  function svgEl(tag, attrs) {
    const el = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, v);
    return el;
  }

  function netSvg(layout) {
    const w = Math.max(layout.width, 100), h = Math.max(layout.height, 60);
    const svg = svgEl('svg', { viewBox: `0 0 ${w} ${h}`, width: w, height: h });
    const defs = svgEl('defs');
    const marker = svgEl('marker', { id: 'arrow', viewBox: '0 0 10 10', refX: 10, refY: 5, markerWidth: 6, markerHeight: 6, orient: 'auto-start-reverse' });
    marker.appendChild(svgEl('path', { d: 'M0,0 L10,5 L0,10 z', fill: '#6e7681' }));
    defs.appendChild(marker);
    svg.appendChild(defs);
    const pos = {};
    for (const p of layout.places) pos[p.id] = { x: p.x, y: p.y, r: 14 };
    for (const t of layout.transitions) pos[t.id] = { x: t.x, y: t.y, r: 10 };
    for (const a of layout.arcs) {
      const s = pos[a.source], e = pos[a.target];
      if (!s || !e) continue;
      const dx = e.x - s.x, dy = e.y - s.y, len = Math.hypot(dx, dy) || 1;
      const sx = s.x + dx / len * s.r, sy = s.y + dy / len * s.r;
      const ex = e.x - dx / len * e.r, ey = e.y - dy / len * e.r;
      let d = `M${sx},${sy} L${ex},${ey}`;
      if (a.back) {
        const mx = (sx + ex) / 2, my = Math.max(sy, ey) + 40;
        d = `M${sx},${sy} Q${mx},${my} ${ex},${ey}`;
      }
      svg.appendChild(svgEl('path', { d, class: 'arc', 'marker-end': 'url(#arrow)' }));
      if (a.weight > 1) {
        const t = svgEl('text', { x: (sx + ex) / 2, y: (sy + ey) / 2 - 3, fill: '#c9d1d9', 'font-size': 10 });
        t.textContent = a.weight;
        svg.appendChild(t);
      }
    }
    for (const p of layout.places) {
      const g = svgEl('g', { class: 'place', 'data-place': p.id, 'data-name': p.name });
      g.appendChild(svgEl('circle', { cx: p.x, cy: p.y, r: 14 }));
      const tok = svgEl('text', { x: p.x, y: p.y + 4, class: 'tokens' });
      g.appendChild(tok);
      const label = svgEl('text', { x: p.x, y: p.y + 28 });
      label.textContent = p.name;
      g.appendChild(label);
      svg.appendChild(g);
    }
    for (const t of layout.transitions) {
      const g = svgEl('g', { class: 'transition', 'data-transition': t.id, 'data-name': t.name });
      g.appendChild(svgEl('rect', { x: t.x - 5, y: t.y - 14, width: 10, height: 28 }));
      const label = svgEl('text', { x: t.x, y: t.y - 18 });
      label.textContent = t.name;
      g.appendChild(label);
      svg.appendChild(g);
    }
    return svg;
  }

  function markSvg(svg, task) {
    if (!svg) return;
    for (const g of svg.querySelectorAll('.place')) {
      const n = task.marking[g.dataset.place] ?? task.marking[g.dataset.name] ?? 0;
      g.classList.toggle('marked', n > 0);
      const tok = g.querySelector('.tokens');
      const text = n > 0 ? String(n) : '';
      if (tok.textContent !== text) tok.textContent = text;
    }
    for (const g of svg.querySelectorAll('.transition')) {
      g.classList.toggle('fired', !!task.last_transition &&
        (g.dataset.transition === task.last_transition || g.dataset.name === task.last_transition));
    }
  }

  // ------------------------------------------------------------------ commands
  function logResult(text, cls) {
    const li = document.createElement('li');
    li.className = cls;
    li.textContent = `${new Date().toLocaleTimeString()} ${text}`;
    const list = $('results');
    list.insertBefore(li, list.firstChild);
    while (list.children.length > 30) list.lastChild.remove();
  }

  async function send(command) {
    let reply;
    try {
      const resp = await fetch('/api/command', {
        method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify(command),
      });
      reply = await resp.json();
    } catch (err) {
      reply = { accepted: false, message: `dashboard not reachable (${err.message})`, command: command.command };
    }
    const what = reply.command || command.command;
    const accepted = reply.accepted === true;
    // The verdict comes from the reason constant; the message is only shown.
    const verdict = accepted ? 'accepted' : (reply.reason ? `refused (${reply.reason_name})` : 'refused');
    logResult(`${what}: ${verdict}${reply.message ? ' — ' + reply.message : ''}`,
      accepted ? 'ok' : 'bad');
    return reply;
  }

  function steps() {
    const n = parseInt($('steps').value, 10);
    return Number.isFinite(n) ? Math.min(255, Math.max(1, n)) : 1;
  }

  function freeRide(primitive) {
    if (app.selected === null) {
      logResult('select a robot first', 'bad');
      return;
    }
    send({ command: 'free_ride', robot_id: app.selected, primitive, steps: steps() });
  }

  function canvasPoint(ev) {
    const rect = canvas.getBoundingClientRect();
    const u = (ev.clientX - rect.left) * canvas.width / rect.width;
    const v = (ev.clientY - rect.top) * canvas.height / rect.height;
    return toArena(u, v);
  }

  canvas.addEventListener('click', (ev) => {
    if (!app.view) return;
    const [x, y] = canvasPoint(ev);
    if (app.pickGoal) {
      $('cp-x').value = x.toFixed(3);
      $('cp-y').value = y.toFixed(3);
      app.pickGoal = false;
      $('cp-pick').classList.remove('armed');
      logResult(`clear_path goal set to (${x.toFixed(2)}, ${y.toFixed(2)})`, 'muted');
      return;
    }
    if (app.selected === null) {
      logResult('select a robot first', 'bad');
      return;
    }
    send({ command: 'move_to', robot_id: app.selected, x: Number(x.toFixed(4)), y: Number(y.toFixed(4)) });
  });
  canvas.addEventListener('mousemove', (ev) => {
    if (!app.view) return;
    const [x, y] = canvasPoint(ev);
    setText($('cursor'), `x ${x.toFixed(3)} m, y ${y.toFixed(3)} m`);
  });

  $('stop-all').addEventListener('click', () => send({ command: 'stop', robot_id: 0 }));
  $('stop-one').addEventListener('click', () => {
    if (app.selected !== null) send({ command: 'stop', robot_id: app.selected });
  });
  for (const b of document.querySelectorAll('.pad button')) {
    b.addEventListener('click', () => freeRide(b.dataset.primitive));
  }
  for (const sel of [$('cp-blocked'), $('cp-helper')]) {
    sel.addEventListener('change', () => { sel.dataset.chosen = '1'; });
  }
  $('cp-pick').addEventListener('click', () => {
    app.pickGoal = !app.pickGoal;
    $('cp-pick').classList.toggle('armed', app.pickGoal);
  });
  $('cp-start').addEventListener('click', () => {
    const blocked = parseInt($('cp-blocked').value, 10), helper = parseInt($('cp-helper').value, 10);
    if (!Number.isFinite(blocked) || !Number.isFinite(helper) || blocked === helper) {
      logResult('clear_path needs two different robots', 'bad');
      return;
    }
    send({ command: 'run_task', name: 'clear_path', robot_ids: [blocked, helper],
      x: parseFloat($('cp-x').value), y: parseFloat($('cp-y').value) });
  });

  const KEYS = { ArrowUp: 'forward', ArrowDown: 'backward', ArrowLeft: 'left', ArrowRight: 'right' };
  document.addEventListener('keydown', (ev) => {
    const tag = ev.target.tagName;
    if (tag === 'INPUT' || tag === 'SELECT' || tag === 'TEXTAREA') {
      if (ev.key === 'Escape') send({ command: 'stop', robot_id: 0 });
      return;
    }
    if (KEYS[ev.key]) {
      ev.preventDefault();
      if (!ev.repeat) freeRide(KEYS[ev.key]);
    } else if (ev.key === 'Escape') {
      send({ command: 'stop', robot_id: 0 });
    } else if (ev.key === ' ' && app.selected !== null) {
      ev.preventDefault();
      send({ command: 'stop', robot_id: app.selected });
    }
  });

  // ------------------------------------------------------------------ for tests and benchmarks
  window.smartDashboard = {
    get state() { return app.state; },
    get view() { return app.view; },
    get selected() { return app.selected; },
    get stats() { return { ...app.stats, connected: app.ws !== null && app.ws.readyState === 1 }; },
    toView: (x, y) => toView(x, y),
    toArena: (u, v) => toArena(u, v),
    select,
    send,
    // Resolves with {received, drawn}: Date.now() when the first state message with robot `id`
    // within `tol` m of (x, y) arrived, and when a draw first showed it (for benchmarks).
    whenRobotNear(id, x, y, tol) {
      return new Promise((resolve) => app.watchers.push({ id, x, y, tol, resolve }));
    },
  };

  setConn('connecting…', 'warn');
  connect();
})();
