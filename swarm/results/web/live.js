// swarm view: the live picture of a running world, pushed by the server as Server-Sent Events.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const D = JSON.parse($("swarm-data").textContent) || {};
  const view = new SwarmView.View($("view"), D.colours);
  const MAX_TRAIL = 600; // points per agent kept for its trail
  const order = new Map(); // agent id -> index (colour), in order of appearance
  const trails = new Map(); // agent id -> [t, x, y, t, x, y, ...] (simulated time)
  let frame = null;
  let paths = [];
  let trailSeconds = 10;
  let frames = 0;
  let dirty = true;

  function indexOf(id) {
    if (!order.has(id)) order.set(id, order.size);
    return order.get(id);
  }

  function onFrame(f) {
    frame = f;
    frames += 1;
    for (const [id, x, y] of f.agents) {
      let tr = trails.get(id);
      if (!tr) { tr = []; trails.set(id, tr); indexOf(id); }
      const n = tr.length;
      if (n === 0 || tr[n - 2] !== x || tr[n - 1] !== y) tr.push(f.t, x, y);
      if (tr.length > 3 * MAX_TRAIL) tr.splice(0, tr.length - 3 * MAX_TRAIL);
    }
    dirty = true;
  }

  function onPaths(p) {
    paths = Object.entries(p.paths).map(([id, pts]) => ({ id, index: indexOf(id), pts, goal: p.goals[id] || null }));
    dirty = true;
  }

  function onMap(msg) {
    if (msg.bounds) view.setBounds(msg.bounds);
    if (msg.map) view.setMap(msg.map);
    dirty = true;
  }

  function esc(s) {
    return String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));
  }

  function panel(f) {
    const alive = f.alive ? "up" : '<span class="down">down</span>';
    $("status").innerHTML = `world <b>${esc(f.world)}</b> ${alive} · tick ${f.tick} · ` +
      `${f.rate.toFixed(1)} ticks/s (${f.speed.toFixed(2)}x real time) · ${f.agents.length} bodies`;
    $("time").textContent = `t = ${SwarmView.fmtTime(f.t)}` + (f.stale !== null && f.stale > 2 ? ` · no state for ${f.stale.toFixed(0)} s` : "");
    const rows = f.agents.slice().sort((a, b) => b[5] - a[5]).slice(0, 40);
    $("agents").innerHTML = rows.map(([id, , , , st, age]) =>
      `<tr><td>${esc(id)}</td><td><span class="sw" style="background:${view.colours[st] || "#777"}"></span>${esc(st)}</td>` +
      `<td class="num">${age < 10000 ? age + " ms" : (age / 1000).toFixed(0) + " s"}</td></tr>`).join("");
    $("events").innerHTML = f.events.slice().reverse().slice(0, 20).map(([, t, kind, agent, detail]) =>
      `<div>${t.toFixed(1)} s <b>${esc(kind)}</b> ${esc(agent)} ${esc(detail)}</div>`).join("");
    SwarmView.legend($("legend"), view.colours, f.counts);
    document.body.dataset.tick = String(f.tick);
    document.body.dataset.agents = f.agents.map((a) => a[0]).join(",");
  }

  function render() {
    if (dirty && frame) {
      const agents = frame.agents.map(([id, x, y, r, status]) => {
        const tr = trails.get(id) || [];
        const trail = [];
        if (trailSeconds > 0) {
          for (let k = 0; k < tr.length; k += 3) if (tr[k] >= frame.t - trailSeconds) trail.push(tr[k + 1], tr[k + 2]);
        }
        return { id, index: indexOf(id), x, y, r, status, trail };
      });
      const contacts = frame.contacts.map(([t, x, y]) => ({ x, y, age: frame.t - t }));
      view.draw({ agents, paths, contacts, labels: agents.length <= 40 });
      panel(frame);
      dirty = false;
    }
    requestAnimationFrame(render);
  }

  function connect() {
    const es = new EventSource("stream");
    es.onopen = () => { $("status").textContent = "connected, waiting for the world..."; };
    es.onmessage = (e) => {
      const msg = JSON.parse(e.data);
      if (msg.type === "frame") onFrame(msg);
      else if (msg.type === "paths") onPaths(msg);
      else if (msg.type === "map") onMap(msg);
    };
    es.onerror = () => { $("status").innerHTML = '<span class="down">view server unreachable, retrying...</span>'; };
  }

  $("trail").addEventListener("change", (e) => { trailSeconds = parseFloat(e.target.value); dirty = true; });
  view.onload = () => { dirty = true; };
  window.swarmLive = {
    agents: () => (frame ? frame.agents.map((a) => a[0]) : []),
    frame: () => frame,
    frames: () => frames,
  };
  connect();
  requestAnimationFrame(render);
})();
