// The mechanism of a lab run on a plain 2-D canvas: links, joints and the traced path of
// the API's geometry frames; 3-D points are projected orthographically with the model's
// view (elevation, azimuth in degrees, as matplotlib's 3-D axes). Used by lab.js.
"use strict";

window.dynalabMechanism = (function () {
  // Orthographic projection for elevation/azimuth in degrees, as matplotlib's 3-D view:
  // the screen's x axis is the horizontal direction across the line of sight, y is up.
  function projector(geo) {
    if (geo.dim !== 3) return (p) => [p[0], p[1]];
    const view = geo.view || [30, -60];
    const el_ = view[0] * Math.PI / 180, az = view[1] * Math.PI / 180;
    const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el_), se = Math.sin(el_);
    return (p) => [-sa * p[0] + ca * p[1], -se * (ca * p[0] + sa * p[1]) + ce * p[2]];
  }

  // The frames' points projected once, and one box that holds every frame (no rescaling
  // while it plays). `geo` is the API's geometry: {dim, view, points, links, joints, trace}.
  function prepare(geo) {
    const proj = projector(geo);
    const pts = {};
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    for (const [name, rows] of Object.entries(geo.points)) {
      pts[name] = rows.map((r) => (r.some((v) => v === null) ? null : proj(r)));
      for (const q of pts[name]) {
        if (!q) continue;
        xmin = Math.min(xmin, q[0]); xmax = Math.max(xmax, q[0]);
        ymin = Math.min(ymin, q[1]); ymax = Math.max(ymax, q[1]);
      }
    }
    const pad = 0.08 * Math.max(xmax - xmin, ymax - ymin, 1e-9);
    return { geo: geo, pts: pts, box: [xmin - pad, xmax + pad, ymin - pad, ymax + pad] };
  }

  // Frame k on the canvas: the traced path so far, the links, the joints.
  function draw(canvas, m, k) {
    const w = canvas.clientWidth || 480, h = Math.round(w * 0.75);
    const dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const [x0, x1, y0, y1] = m.box;
    const s = Math.min(w / (x1 - x0), h / (y1 - y0));   // one scale: shapes are not distorted
    const ox = (w - s * (x1 - x0)) / 2, oy = (h - s * (y1 - y0)) / 2;
    const map = (q) => [ox + s * (q[0] - x0), h - oy - s * (q[1] - y0)];
    if (m.geo.trace && m.pts[m.geo.trace]) {
      ctx.strokeStyle = "rgba(214, 39, 40, 0.55)"; ctx.lineWidth = 1.2;
      ctx.beginPath();
      m.pts[m.geo.trace].slice(0, k + 1).forEach((q, i) => {
        if (!q) return;
        const [a, b] = map(q);
        if (i === 0) ctx.moveTo(a, b); else ctx.lineTo(a, b);
      });
      ctx.stroke();
    }
    ctx.strokeStyle = "#1f3b57"; ctx.lineWidth = 4; ctx.lineCap = "round";
    for (const [a, b] of m.geo.links) {
      const p = m.pts[a] && m.pts[a][k], q = m.pts[b] && m.pts[b][k];
      if (!p || !q) continue;
      ctx.beginPath(); ctx.moveTo(...map(p)); ctx.lineTo(...map(q)); ctx.stroke();
    }
    ctx.fillStyle = "#ff7f0e";
    for (const name of m.geo.joints || []) {
      const p = m.pts[name] && m.pts[name][k];
      if (!p) continue;
      ctx.beginPath(); ctx.arc(...map(p), 5, 0, 2 * Math.PI); ctx.fill();
    }
  }

  return { projector: projector, prepare: prepare, draw: draw };
})();
