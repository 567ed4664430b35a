// The report's replay: draws the network and the vehicles on a canvas, and
// moves a cursor across every chart whose x axis is simulated time.
(function () {
  "use strict";
  // The charts come after the replay in the page: start once they exist.
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();

  function start() {
    var D = JSON.parse(document.getElementById("replay-data").textContent);
    var canvas = document.getElementById("replay");
    var ctx = canvas.getContext("2d");
    var playBtn = document.getElementById("replay-play");
    var scrub = document.getElementById("replay-scrub");
    var speedSel = document.getElementById("replay-speed");
    var labels = document.getElementById("replay-labels");
    var timeEl = document.getElementById("replay-time");
    var countEl = document.getElementById("replay-count");

    // Route polylines with cumulative arc length, for the pose at a distance.
    var routes = D.routes.map(function (r) {
      var cum = [0];
      for (var i = 1; i < r.pts.length; i++) {
        var dx = r.pts[i][0] - r.pts[i - 1][0], dy = r.pts[i][1] - r.pts[i - 1][1];
        cum.push(cum[i - 1] + Math.sqrt(dx * dx + dy * dy));
      }
      return { name: r.name, colour: r.colour, pts: r.pts, cum: cum };
    });

    // The pose at arc length s, extended along the end segments' tangents.
    function poseAt(route, s) {
      var pts = route.pts, cum = route.cum, i = 0;
      while (i < pts.length - 2 && cum[i + 1] <= s) i++;
      var len = cum[i + 1] - cum[i];
      var ux = (pts[i + 1][0] - pts[i][0]) / len, uy = (pts[i + 1][1] - pts[i][1]) / len;
      var d = s - cum[i];
      return { x: pts[i][0] + ux * d, y: pts[i][1] + uy * d, h: Math.atan2(uy, ux) };
    }

    // World-to-canvas transform fitting every edge with a margin; y is north.
    var minX = Infinity, minY = Infinity, maxX = -Infinity, maxY = -Infinity;
    D.edges.forEach(function (e) {
      e.forEach(function (p) {
        minX = Math.min(minX, p[0]); maxX = Math.max(maxX, p[0]);
        minY = Math.min(minY, p[1]); maxY = Math.max(maxY, p[1]);
      });
    });
    var pad = D.lane_w + D.length;
    minX -= pad; minY -= pad; maxX += pad; maxY += pad;
    var W = canvas.width, H = canvas.height;
    var scale = Math.min(W / (maxX - minX), H / (maxY - minY));
    var offX = (W - scale * (maxX - minX)) / 2, offY = (H - scale * (maxY - minY)) / 2;
    function cx(x) { return offX + (x - minX) * scale; }
    function cy(y) { return H - offY - (y - minY) * scale; }

    function strokePath(pts, width, colour, dash) {
      ctx.beginPath();
      pts.forEach(function (p, i) {
        if (i === 0) ctx.moveTo(cx(p[0]), cy(p[1])); else ctx.lineTo(cx(p[0]), cy(p[1]));
      });
      ctx.lineWidth = width;
      ctx.strokeStyle = colour;
      ctx.setLineDash(dash || []);
      ctx.lineCap = "butt";
      ctx.lineJoin = "round";
      ctx.stroke();
      ctx.setLineDash([]);
    }

    // The stretch of a route between two distances, as points.
    function stretch(route, s0, s1) {
      var out = [], p = poseAt(route, s0);
      out.push([p.x, p.y]);
      for (var i = 0; i < route.pts.length; i++) {
        if (route.cum[i] > s0 && route.cum[i] < s1) out.push(route.pts[i]);
      }
      p = poseAt(route, s1);
      out.push([p.x, p.y]);
      return out;
    }

    // Which vehicles break ε at a tick, and when agents were lost.
    var bad = {};
    D.violations.forEach(function (v) {
      (bad[v[0]] = bad[v[0]] || {})[v[1]] = true;
      bad[v[0]][v[2]] = true;
    });
    var lostAt = {};
    D.lost.forEach(function (l) { lostAt[l[1]] = l[0]; });

    var k = D.k0;
    scrub.min = D.k0;
    scrub.max = D.k1;
    scrub.value = D.k0;

    function drawNetwork() {
      ctx.fillStyle = "#eef3e8";
      ctx.fillRect(0, 0, W, H);
      D.edges.forEach(function (e) { strokePath(e, D.lane_w * scale, "#b8b8b8"); });
      // Conflict zones: each route's stretch [entry, exit] about each point.
      D.points.forEach(function (c) {
        for (var j = 0; j < c.routes.length; j++) {
          var r = routes[c.routes[j]];
          if (r) strokePath(stretch(r, c.entry[j], c.exit[j]), D.lane_w * scale, "rgba(220,60,60,0.35)");
        }
      });
      routes.forEach(function (r) { strokePath(r.pts, 1.2, r.colour, [6, 5]); });
      // A scale bar of 10 m.
      ctx.fillStyle = "#333";
      ctx.fillRect(12, H - 18, 10 * scale, 3);
      ctx.font = "12px sans-serif";
      ctx.fillText("10 m", 12, H - 24);
    }

    function draw() {
      drawNetwork();
      var active = 0, L = D.length, Wd = D.width;
      D.vehicles.forEach(function (v) {
        var i = k - v.k0;
        if (i < 0 || i >= v.s.length || v.s[i] === null) return;
        active++;
        var route = routes[v.r];
        var p = poseAt(route, v.s[i] / 100 - L / 2);
        ctx.save();
        ctx.translate(cx(p.x), cy(p.y));
        ctx.rotate(-p.h);
        var lost = lostAt[v.id] !== undefined && k >= lostAt[v.id];
        ctx.fillStyle = lost ? "#888" : route.colour;
        ctx.fillRect(-L / 2 * scale, -Wd / 2 * scale, L * scale, Wd * scale);
        ctx.fillStyle = "rgba(255,255,255,0.75)";
        ctx.fillRect((L / 2 - 1.2) * scale, -Wd / 2 * scale + 1, 0.5 * scale, Wd * scale - 2);
        if (bad[k] && bad[k][v.id]) {
          ctx.lineWidth = 3;
          ctx.strokeStyle = "#c00000";
          ctx.strokeRect(-L / 2 * scale, -Wd / 2 * scale, L * scale, Wd * scale);
        }
        ctx.restore();
        if (labels.checked) {
          ctx.fillStyle = "#111";
          ctx.font = "11px sans-serif";
          ctx.fillText(v.id, cx(p.x) + 8, cy(p.y) - 8);
        }
      });
      var t = k * D.dt;
      timeEl.textContent = "t = " + t.toFixed(1) + " s";
      countEl.textContent = active + " vehicle" + (active === 1 ? "" : "s") + " on the road";
      scrub.value = k;
      document.querySelectorAll("svg.tchart").forEach(function (svg) {
        var t0 = +svg.dataset.t0, t1 = +svg.dataset.t1, x0 = +svg.dataset.px0, x1 = +svg.dataset.px1;
        var line = svg.querySelector("line.cursor");
        if (!line) return;
        var x = x0 + (t - t0) / (t1 - t0) * (x1 - x0);
        line.setAttribute("x1", x);
        line.setAttribute("x2", x);
        line.setAttribute("visibility", "visible");
      });
    }

    // Playback on a timer rather than animation frames: simulated time
    // follows the wall clock whatever the frame rate (a hidden tab, a
    // headless browser), and each step draws the tick it lands on.
    var timer = null, last = 0, acc = 0;
    function step() {
      var now = performance.now();
      acc += (now - last) / 1000 * +speedSel.value;
      last = now;
      var steps = Math.floor(acc / D.dt);
      if (steps > 0) {
        acc -= steps * D.dt;
        k = Math.min(D.k1, k + steps);
        draw();
        if (k >= D.k1) setPlaying(false);
      }
    }
    function setPlaying(on) {
      if (timer !== null) { clearInterval(timer); timer = null; }
      playBtn.textContent = on ? "Pause" : "Play";
      if (on) {
        if (k >= D.k1) k = D.k0;
        last = performance.now();
        acc = 0;
        timer = setInterval(step, 40);
      }
    }
    playBtn.addEventListener("click", function () { setPlaying(timer === null); });
    scrub.addEventListener("input", function () { k = +scrub.value; draw(); });
    labels.addEventListener("change", draw);
    document.addEventListener("keydown", function (e) {
      if (e.target && e.target.tagName === "SELECT") return;
      if (e.key === " ") { e.preventDefault(); setPlaying(timer === null); }
      else if (e.key === "ArrowRight") { k = Math.min(D.k1, k + 1); draw(); }
      else if (e.key === "ArrowLeft") { k = Math.max(D.k0, k - 1); draw(); }
    });

    // Start on the busiest tick, so that a still picture shows the junction at work.
    var busiest = D.k0, most = -1, counts = {};
    D.vehicles.forEach(function (v) {
      for (var i = 0; i < v.s.length; i++) if (v.s[i] !== null) counts[v.k0 + i] = (counts[v.k0 + i] || 0) + 1;
    });
    Object.keys(counts).forEach(function (key) {
      if (counts[key] > most || (counts[key] === most && +key < busiest)) { most = counts[key]; busiest = +key; }
    });
    k = busiest;
    draw();
    document.documentElement.setAttribute("data-replay", "ready");
  }
})();
