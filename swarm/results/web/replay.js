// replay.html: plays a finished run from the data inlined in the page (#swarm-data).
"use strict";

(() => {
  const D = JSON.parse(document.getElementById("swarm-data").textContent);
  const $ = (id) => document.getElementById(id);
  const view = new SwarmView.View($("view"), D.colours);
  view.setBounds(D.bounds);
  const F = D.frames; // frame f is at time D.t0 + f * D.dt
  const scale = D.scale;

  // positions: delta-coded integers (1 / scale m) from each agent's first frame
  const agents = D.agents.map((a, index) => {
    const n = a.x.length;
    const xs = new Float64Array(n);
    const ys = new Float64Array(n);
    let x = 0;
    let y = 0;
    for (let k = 0; k < n; k++) {
      x += a.x[k];
      y += a.y[k];
      xs[k] = x / scale;
      ys[k] = y / scale;
    }
    return { id: a.id, index, r: a.r, first: a.first, xs, ys, status: a.status };
  });
  const paths = D.agents
    .map((a, index) => ({ id: a.id, index, pts: a.path, goal: a.goal }))
    .filter((p) => p.pts || p.goal);
  const tEnd = D.t0 + Math.max(0, F - 1) * D.dt;

  let t = D.t0;
  let playing = D.autoplay !== false;
  let speed = D.speed || 1;
  let trailSeconds = 10;
  let last = null;

  const slider = $("slider");
  slider.max = String(Math.max(0, F - 1));
  $("title").textContent = D.title;
  $("summary").textContent = D.summary;
  $("speed").value = String(speed);

  function statusAt(a, time) {
    let s = "running";
    for (const [ts, st] of a.status) if (time + 1e-9 >= ts) s = st;
    return s;
  }

  function sceneAt(time) {
    const fpos = (time - D.t0) / D.dt;
    const out = [];
    const counts = {};
    const trailFrames = trailSeconds < 0 ? F : Math.round(trailSeconds / D.dt);
    for (const a of agents) {
      const k = fpos - a.first;
      if (k < 0 || a.xs.length === 0) continue;
      const k0 = Math.min(Math.floor(k), a.xs.length - 1);
      const k1 = Math.min(k0 + 1, a.xs.length - 1);
      const w = Math.min(1, Math.max(0, k - k0));
      const x = a.xs[k0] * (1 - w) + a.xs[k1] * w;
      const y = a.ys[k0] * (1 - w) + a.ys[k1] * w;
      const trail = [];
      for (let j = Math.max(0, k0 - trailFrames); j <= k0; j++) trail.push(a.xs[j], a.ys[j]);
      trail.push(x, y);
      const status = statusAt(a, time);
      counts[status] = (counts[status] || 0) + 1;
      out.push({ id: a.id, index: a.index, x, y, r: a.r, status, trail });
    }
    const contacts = [];
    for (const [tc, x, y] of D.contacts) {
      if (tc <= time + 1e-9) contacts.push({ x, y, age: time - tc });
    }
    return { agents: out, paths, contacts, labels: agents.length <= 40, counts };
  }

  function render() {
    const sc = sceneAt(t);
    view.draw(sc);
    SwarmView.legend($("legend"), D.colours, sc.counts);
    $("time").textContent = `t = ${SwarmView.fmtTime(t)} / ${SwarmView.fmtTime(tEnd)}`;
    slider.value = String(Math.round((t - D.t0) / D.dt));
    $("play").textContent = playing ? "pause" : "play";
    document.body.dataset.time = t.toFixed(3);
    document.body.dataset.playing = String(playing);
  }

  function frame(now) {
    if (last !== null && playing) {
      t = Math.min(tEnd, t + ((now - last) / 1000) * speed);
      if (t >= tEnd) playing = false;
    }
    last = now;
    render();
    requestAnimationFrame(frame);
  }

  $("play").addEventListener("click", () => {
    if (!playing && t >= tEnd) t = D.t0;
    playing = !playing;
  });
  $("speed").addEventListener("change", (e) => { speed = parseFloat(e.target.value); });
  $("trail").addEventListener("change", (e) => { trailSeconds = parseFloat(e.target.value); });
  slider.addEventListener("input", (e) => {
    t = D.t0 + parseInt(e.target.value, 10) * D.dt;
  });
  window.addEventListener("keydown", (e) => {
    if (e.key === " ") { playing = !playing; e.preventDefault(); }
  });
  view.onload = render;
  view.setMap(D.map);
  window.swarmReplay = { get time() { return t; }, agents: () => agents.map((a) => a.id) };
  requestAnimationFrame(frame);
})();
