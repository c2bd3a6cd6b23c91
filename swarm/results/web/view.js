// The drawing of a swarm on a canvas, shared by replay.html (a run folder) and `swarm view` (live).
// No library, nothing fetched: the page inlines this file. World frame: x right, y up, metres.
"use strict";

const SwarmView = (() => {
  const DEFAULT_COLOURS = {
    running: "#1f77b4", arrived: "#2ca02c", failed: "#ff7f0e", lost: "#d62728",
    no_path: "#9467bd", timeout: "#7f7f7f", refused: "#8c564b",
  };

  /** Colour of agent number i (golden-angle hues: neighbours in the list differ). */
  function hue(i, alpha) {
    const h = (i * 137.508) % 360;
    return alpha === undefined ? `hsl(${h},65%,42%)` : `hsla(${h},65%,42%,${alpha})`;
  }

  /** The canvas view: fits the world bounds, draws map, paths, trails, discs, contacts. */
  class View {
    constructor(canvas, colours) {
      this.canvas = canvas;
      this.ctx = canvas.getContext("2d");
      this.colours = Object.assign({}, DEFAULT_COLOURS, colours || {});
      this.bounds = [0, 0, 10, 10];
      this.map = null;
      this.onload = null; // called when the map image has loaded
      this.resize();
      window.addEventListener("resize", () => this.resize());
    }

    setBounds(b) {
      this.bounds = b.slice();
      this._fit();
    }

    /** info: {png: data URL, x0, y0, w, h} [m]; the image's top row is the map's top. */
    setMap(info) {
      if (!info || !info.png) return;
      const img = new Image();
      img.onload = () => {
        this.map = Object.assign({ img }, info);
        if (this.onload) this.onload();
      };
      img.src = info.png;
    }

    resize() {
      const dpr = window.devicePixelRatio || 1;
      const r = this.canvas.getBoundingClientRect();
      const w = Math.max(100, Math.round(r.width || 800));
      const h = Math.max(100, Math.round(r.height || 600));
      this.canvas.width = Math.round(w * dpr);
      this.canvas.height = Math.round(h * dpr);
      this.dpr = dpr;
      this.cssW = w;
      this.cssH = h;
      this._fit();
      if (this.onload) this.onload();
    }

    _fit() {
      const [x0, y0, x1, y1] = this.bounds;
      const pad = 12 * this.dpr;
      const W = this.canvas.width - 2 * pad;
      const H = this.canvas.height - 2 * pad;
      const s = Math.max(1e-6, Math.min(W / Math.max(1e-6, x1 - x0), H / Math.max(1e-6, y1 - y0)));
      this.s = s;
      this.ox = pad + (W - s * (x1 - x0)) / 2;
      this.oy = pad + (H - s * (y1 - y0)) / 2;
    }

    X(x) { return this.ox + (x - this.bounds[0]) * this.s; }
    Y(y) { return this.oy + (this.bounds[3] - y) * this.s; }

    /**
     * scene = {
     *   agents: [{id, index, x, y, r, status, trail: [x, y, x, y, ...] | null}],
     *   paths: [{id, index, pts: [[x, y], ...], goal: [x, y] | null}],
     *   contacts: [{x, y, age}],   // age [s] since the contact began (for a short flash)
     *   labels: bool,
     * }
     */
    draw(scene) {
      const c = this.ctx;
      const s = this.s;
      const dpr = this.dpr;
      c.setTransform(1, 0, 0, 1, 0, 0);
      c.fillStyle = "#e9ecef";
      c.fillRect(0, 0, this.canvas.width, this.canvas.height);
      const [bx0, by0, bx1, by1] = this.bounds;
      c.fillStyle = "#ffffff";
      c.fillRect(this.X(bx0), this.Y(by1), (bx1 - bx0) * s, (by1 - by0) * s);
      if (this.map) {
        const m = this.map;
        c.imageSmoothingEnabled = false;
        c.drawImage(m.img, this.X(m.x0), this.Y(m.y0 + m.h), m.w * s, m.h * s);
      }
      // planned paths, dashed, and goals
      c.lineWidth = Math.max(1, 1.2 * dpr);
      c.setLineDash([5 * dpr, 4 * dpr]);
      for (const p of scene.paths || []) {
        if (!p.pts || p.pts.length < 2) continue;
        c.strokeStyle = hue(p.index, 0.55);
        c.beginPath();
        c.moveTo(this.X(p.pts[0][0]), this.Y(p.pts[0][1]));
        for (let k = 1; k < p.pts.length; k++) c.lineTo(this.X(p.pts[k][0]), this.Y(p.pts[k][1]));
        c.stroke();
      }
      c.setLineDash([]);
      for (const p of scene.paths || []) {
        if (!p.goal) continue;
        const gx = this.X(p.goal[0]);
        const gy = this.Y(p.goal[1]);
        const g = Math.max(3 * dpr, 0.15 * s);
        c.strokeStyle = hue(p.index, 0.9);
        c.lineWidth = Math.max(1, 1.5 * dpr);
        c.beginPath();
        c.moveTo(gx - g, gy - g); c.lineTo(gx + g, gy + g);
        c.moveTo(gx - g, gy + g); c.lineTo(gx + g, gy - g);
        c.stroke();
      }
      // trails
      c.lineWidth = Math.max(1, 2 * dpr);
      c.lineJoin = "round";
      for (const a of scene.agents) {
        const t = a.trail;
        if (!t || t.length < 4) continue;
        c.strokeStyle = hue(a.index, 0.8);
        c.beginPath();
        c.moveTo(this.X(t[0]), this.Y(t[1]));
        for (let k = 2; k < t.length; k += 2) c.lineTo(this.X(t[k]), this.Y(t[k + 1]));
        c.stroke();
      }
      // discs, coloured by status
      for (const a of scene.agents) {
        const r = Math.max(2 * dpr, a.r * s);
        c.fillStyle = this.colours[a.status] || "#7f7f7f";
        c.strokeStyle = "#212529";
        c.lineWidth = Math.max(1, dpr);
        c.beginPath();
        c.arc(this.X(a.x), this.Y(a.y), r, 0, 2 * Math.PI);
        c.fill();
        c.stroke();
      }
      if (scene.labels) {
        c.fillStyle = "#212529";
        c.font = `${Math.round(11 * dpr)}px sans-serif`;
        c.textAlign = "center";
        for (const a of scene.agents) {
          c.fillText(a.id, this.X(a.x), this.Y(a.y) - Math.max(2 * dpr, a.r * s) - 3 * dpr);
        }
      }
      // contacts: a red cross where each began, a ring for the first second
      for (const k of scene.contacts || []) {
        const x = this.X(k.x);
        const y = this.Y(k.y);
        const g = 5 * dpr;
        c.strokeStyle = "#e41a1c";
        c.lineWidth = Math.max(1.5, 2 * dpr);
        c.beginPath();
        c.moveTo(x - g, y - g); c.lineTo(x + g, y + g);
        c.moveTo(x - g, y + g); c.lineTo(x + g, y - g);
        c.stroke();
        if (k.age !== undefined && k.age >= 0 && k.age < 1) {
          c.beginPath();
          c.arc(x, y, g + 14 * dpr * k.age, 0, 2 * Math.PI);
          c.stroke();
        }
      }
    }
  }

  /** The legend: one swatch per status with its count. */
  function legend(el, colours, counts) {
    const parts = [];
    for (const [name, col] of Object.entries(Object.assign({}, DEFAULT_COLOURS, colours || {}))) {
      const n = counts[name] || 0;
      if (!n && !["running", "arrived", "failed", "lost"].includes(name)) continue;
      parts.push(`<span class="sw" style="background:${col}"></span>${name} ${n}`);
    }
    el.innerHTML = parts.join(" &nbsp; ");
  }

  function fmtTime(t) {
    return `${t.toFixed(1)} s`;
  }

  return { View, hue, legend, fmtTime, DEFAULT_COLOURS };
})();
