// echinus replay page (format echinus-replay/2, docs/formats.md): decodes the packed run and terrain
// written by echinus.eval.replay_html and draws them with the embedded plotly.js. No network.
(function () {
  "use strict";
  var t0 = performance.now();
  var D = JSON.parse(document.getElementById("echinus-data").textContent);
  var status = document.getElementById("echinus-status");

  // base64 of little-endian Int32 / Int16 -> numbers (DataView: independent of the host's byte order).
  function decode(b64, bytes, scale) {
    var s = atob(b64), n = s.length / bytes, dv = new DataView(new ArrayBuffer(s.length));
    for (var i = 0; i < s.length; i++) dv.setUint8(i, s.charCodeAt(i));
    var out = new Float64Array(n);
    for (var k = 0; k < n; k++) out[k] = (bytes === 4 ? dv.getInt32(4 * k, true) : dv.getInt16(2 * k, true)) * scale;
    return out;
  }
  var L = D.length_unit, N = D.legs, F = D.frames;
  var T = decode(D.t, 4, D.time_unit), P = decode(D.pos, 4, L), Q = decode(D.quat, 2, 1 / D.quat_scale);
  var G = decode(D.leg, 4, L), dirs = D.leg_directions;
  var X = [], Y = [], Z = [];
  for (var f = 0; f < F; f++) { X.push(P[3 * f]); Y.push(P[3 * f + 1]); Z.push(P[3 * f + 2]); }

  // Centre -> foot tip segments of frame f (one line trace, segments separated by null).
  function legs(f) {
    var w = Q[4 * f], x = Q[4 * f + 1], y = Q[4 * f + 2], z = Q[4 * f + 3];
    var R = [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
             2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
             2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)];
    var lx = [], ly = [], lz = [], c = [X[f], Y[f], Z[f]];
    for (var i = 0; i < N; i++) {
      var d = dirs[i], l = G[N * f + i];
      lx.push(c[0], c[0] + l * (R[0] * d[0] + R[1] * d[1] + R[2] * d[2]), null);
      ly.push(c[1], c[1] + l * (R[3] * d[0] + R[4] * d[1] + R[5] * d[2]), null);
      lz.push(c[2], c[2] + l * (R[6] * d[0] + R[7] * d[1] + R[8] * d[2]), null);
    }
    return [lx, ly, lz];
  }

  // Terrain: one mesh per kind (all boxes in one trace: a boards terrain has hundreds).
  var TR = D.terrain, traces = [];
  function mesh(corners, count, tris, perItem, style) {
    var v = decode(corners, 4, L), m = {type: "mesh3d", x: [], y: [], z: [], i: [], j: [], k: [], hoverinfo: "skip"};
    for (var a = 0; a < v.length; a += 3) { m.x.push(v[a]); m.y.push(v[a + 1]); m.z.push(v[a + 2]); }
    for (var b = 0; b < count; b++)
      for (var t = 0; t < tris.length; t++) {
        m.i.push(b * perItem + tris[t][0]); m.j.push(b * perItem + tris[t][1]); m.k.push(b * perItem + tris[t][2]);
      }
    for (var key in style) m[key] = style[key];
    return m;
  }
  if (TR.planes) traces.push(mesh(TR.plane_corners, TR.planes, [[0, 1, 2], [0, 2, 3]], 4,
    {color: "#c8c8c8", name: "ground", flatshading: true}));
  // A box's corners are indexed (sx, sy, sz) -> 4 sx + 2 sy + sz; its 12 triangles:
  var BOX = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]];
  if (TR.boxes) traces.push(mesh(TR.box_corners, TR.boxes, BOX, 8,
    {color: "#a0785a", name: "boards", flatshading: true, lighting: {ambient: 0.55, diffuse: 0.7}}));
  var hfTriangles = 0;
  TR.heightfields.forEach(function (h) {
    var xs = decode(h.x, 4, L), ys = decode(h.y, 4, L), zs = decode(h.z, 4, L);
    var m = {type: "mesh3d", x: [], y: [], z: [], i: [], j: [], k: [], intensity: [], colorscale: "Earth",
             showscale: false, name: "heightfield", hoverinfo: "skip"};
    for (var a = 0; a < h.nx; a++)
      for (var b = 0; b < h.ny; b++) { m.x.push(xs[a]); m.y.push(ys[b]); m.z.push(zs[a * h.ny + b]); }
    m.intensity = m.z;
    for (a = 0; a + 1 < h.nx; a++)
      for (b = 0; b + 1 < h.ny; b++) {
        var p = a * h.ny + b;
        m.i.push(p, p); m.j.push(p + h.ny, p + h.ny + 1); m.k.push(p + h.ny + 1, p + 1);
        hfTriangles += 2;
      }
    traces.push(m);
  });
  if (D.path.length) traces.push({type: "scatter3d", mode: "lines", name: "desired path",
    x: D.path.map(function (p) { return p[0]; }), y: D.path.map(function (p) { return p[1]; }),
    z: D.path.map(function (p) { return p[2]; }), line: {width: 4, color: "#2ca02c", dash: "dash"}});

  var first = traces.length, l0 = legs(0);
  traces.push({type: "scatter3d", mode: "markers", name: "body", x: [X[0]], y: [Y[0]], z: [Z[0]],
               marker: {size: 10, color: "#444"}});
  traces.push({type: "scatter3d", mode: "lines", name: "legs", x: l0[0], y: l0[1], z: l0[2],
               line: {width: 5, color: "#d62728"}});
  traces.push({type: "scatter3d", mode: "lines", name: "trail", x: [X[0]], y: [Y[0]], z: [Z[0]],
               line: {width: 3, color: "#1f77b4"}});
  var r = D.range, layout = {
    title: {text: D.title, font: {size: 13}}, margin: {l: 0, r: 0, t: 36, b: 0}, showlegend: true,
    scene: {aspectmode: "manual", aspectratio: D.aspect,
            xaxis: {title: {text: "x [m]"}, range: r.x}, yaxis: {title: {text: "y [m]"}, range: r.y},
            zaxis: {title: {text: "z [m]"}, range: r.z}, camera: {eye: {x: -0.9, y: -1.5, z: 0.9}}}};

  var gd = document.getElementById("echinus-replay"), slider = document.getElementById("echinus-slider");
  var label = document.getElementById("echinus-time"), button = document.getElementById("echinus-play");
  var speed = document.getElementById("echinus-speed");
  slider.max = String(F - 1);
  var shown = 0, busy = false, pending = -1;

  function show(f) {
    // One redraw at a time; a newer request replaces a waiting one (so slow machines skip frames).
    if (busy) { pending = f; return; }
    busy = true; shown = f; slider.value = String(f);
    label.textContent = "t = " + (D.t0 + T[f]).toFixed(2) + " s";
    var l = legs(f);
    Plotly.restyle(gd, {x: [[X[f]], l[0], X.slice(0, f + 1)], y: [[Y[f]], l[1], Y.slice(0, f + 1)],
                        z: [[Z[f]], l[2], Z.slice(0, f + 1)]}, [first, first + 1, first + 2]).then(function () {
      busy = false;
      if (pending >= 0) { var p = pending; pending = -1; show(p); }
    });
  }
  slider.addEventListener("input", function () { stop(); show(+slider.value); });

  var playing = false, wall0 = 0, sim0 = 0;
  function stop() { playing = false; button.textContent = "play"; }
  // A timer, not requestAnimationFrame: background tabs and headless browsers starve the latter.
  function tick() {
    if (!playing) return;
    var sim = sim0 + (performance.now() - wall0) / 1000 * (+speed.value), f = shown;
    while (f + 1 < F && T[f + 1] <= sim) f++;
    if (f !== shown) show(f);
    if (f >= F - 1) { stop(); return; }
    setTimeout(tick, 33);
  }
  button.addEventListener("click", function () {
    if (playing) { stop(); return; }
    if (shown >= F - 1) show(0);
    playing = true; button.textContent = "pause"; wall0 = performance.now(); sim0 = T[shown];
    setTimeout(tick, 0);
  });
  speed.addEventListener("change", function () { if (playing) { wall0 = performance.now(); sim0 = T[shown]; } });

  // replay.html#t=12.5 opens at the frame of t = 12.5 s (for screenshots and links).
  var m = /[#&]t=([0-9.]+)/.exec(location.hash), start = 0;
  if (m) while (start + 1 < F && D.t0 + T[start + 1] <= +m[1]) start++;
  Plotly.newPlot(gd, traces, layout, {responsive: true}).then(function () {
    if (start) show(start);
    requestAnimationFrame(function () {
      // What the page drew, for tests and benchmarks (tests/test_cli.py reads it from the DOM).
      var s = status.dataset;
      s.loadMs = (performance.now() - t0).toFixed(0);
      s.sincePageStartMs = performance.now().toFixed(0);
      s.frames = String(F); s.boxes = String(TR.boxes); s.planes = String(TR.planes);
      s.heightfieldTriangles = String(hfTriangles);
      s.canvases = String(gd.querySelectorAll("canvas").length);
      s.last = [X[F - 1], Y[F - 1], Z[F - 1], G[N * F - 1]].map(function (v) { return v.toFixed(4); }).join(",");
      s.drawn = "1";
    });
  });
})();
