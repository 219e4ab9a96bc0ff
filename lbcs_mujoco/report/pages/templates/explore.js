/* The run page's own plots (docs/outputs.md, "The pages"): drawn as SVG from the JSON in
   <script id="series-data">, one time axis for every panel. The cursor (every element
   data-role="time-cursor", its data-t in simulated seconds) follows the video (simulated
   time = video time x video_speed) or a click; hovering reads the values; dragging across a
   panel zooms every panel to that span, a double click or "whole run" zooms out. */
(function () {
  "use strict";
  var NS = "http://www.w3.org/2000/svg";
  var source = document.getElementById("series-data");
  var host = document.getElementById("explore-panels");
  if (!source || !host) { return; }
  var data = JSON.parse(source.textContent);
  var t = data.t, n = t.length;
  var W = 760, H = 160, ML = 64, MR = 10, MT = 8, MB = 24;
  var video = document.querySelector("video[data-role=run-video]");
  var speed = data.video_speed;
  var full = [t[0], t[n - 1] > t[0] ? t[n - 1] : t[0] + 1];
  var view = full.slice();
  var panels = [];

  function el(name, attrs, parent) {
    var node = document.createElementNS(NS, name);
    for (var key in attrs) { node.setAttribute(key, attrs[key]); }
    if (parent) { parent.appendChild(node); }
    return node;
  }
  function fmt(v) {
    if (v === null || !isFinite(v)) { return "-"; }
    var a = Math.abs(v);
    return (a !== 0 && (a < 1e-3 || a >= 1e5)) ? v.toExponential(2) : String(+v.toPrecision(4));
  }
  function transform(panel) {
    var c = panel.linthresh || 1;
    if (panel.scale === "log") { return function (y) { return y > 0 ? Math.log10(y) : NaN; }; }
    if (panel.scale === "symlog") {
      return function (y) { return Math.sign(y) * Math.log10(1 + Math.abs(y) / c); };
    }
    return function (y) { return y; };
  }
  function niceTicks(lo, hi, count) {
    var span = hi - lo, raw = span / count, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    var step = [1, 2, 5, 10].map(function (m) { return m * mag; })
      .filter(function (s) { return span / s <= count; })[0] || 10 * mag;
    var ticks = [];
    for (var v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) {
      ticks.push(Math.abs(v) < 1e-12 * span ? 0 : v);
    }
    return ticks;
  }
  function yTicks(panel, lo, hi) {
    if (panel.scale === "linear") {
      return niceTicks(lo, hi, 4).map(function (v) { return [v, fmt(v)]; });
    }
    var f = transform(panel), found = [];
    var candidates = panel.scale === "log" ? [] : [0];
    for (var k = -12; k <= 12; k++) {
      candidates.push(Math.pow(10, k));
      if (panel.scale === "symlog") { candidates.push(-Math.pow(10, k)); }
    }
    candidates.forEach(function (v) {
      var y = f(v);
      if (y >= lo && y <= hi) { found.push([y, v === 0 ? "0" : v.toExponential(0)]); }
    });
    found.sort(function (a, b) { return a[0] - b[0]; });
    var every = Math.max(1, Math.ceil(found.length / 6));
    return found.filter(function (_, i) { return i % every === 0; });
  }
  function index(time) {  // the sample nearest to `time`
    var lo = 0, hi = n - 1;
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (t[mid] < time) { lo = mid; } else { hi = mid; } }
    return Math.abs(t[hi] - time) < Math.abs(time - t[lo]) ? hi : lo;
  }
  function xOf(time) { return ML + (time - view[0]) / (view[1] - view[0]) * (W - ML - MR); }
  function tOf(x) { return view[0] + (x - ML) / (W - ML - MR) * (view[1] - view[0]); }
  function svgX(svg, event) {
    var box = svg.getBoundingClientRect();
    return (event.clientX - box.left) / box.width * W;
  }

  function Panel(spec) {
    this.spec = spec;
    this.f = transform(spec);
    var figure = document.createElement("figure");
    figure.className = "panel";
    figure.id = "panel-" + spec.id;
    var caption = document.createElement("figcaption");
    caption.textContent = spec.title;
    this.readout = document.createElement("div");
    this.readout.className = "readout";
    this.readout.textContent = "hover for values; drag to zoom";
    figure.appendChild(caption);
    this.svg = el("svg", {viewBox: "0 0 " + W + " " + H, role: "img",
                          "aria-label": spec.title}, figure);
    figure.appendChild(this.readout);
    host.appendChild(figure);
    this.axes = el("g", {}, this.svg);
    this.plot = el("g", {}, this.svg);
    this.hover = el("line", {"class": "hover", y1: MT, y2: H - MB, visibility: "hidden"},
                    this.svg);
    this.cursor = el("line", {"class": "cursor", "data-role": "time-cursor", "data-t": "0",
                              y1: MT, y2: H - MB}, this.svg);
    this.band = el("rect", {"class": "band", y: MT, height: H - MT - MB, width: 0,
                            visibility: "hidden"}, this.svg);
    this.listen();
  }
  Panel.prototype.draw = function () {
    var self = this, f = this.f, spec = this.spec;
    var lo = Infinity, hi = -Infinity;
    var first = Math.max(0, index(view[0]) - 1), last = Math.min(n - 1, index(view[1]) + 1);
    spec.series.forEach(function (s) {
      for (var i = first; i <= last; i++) {
        var y = s.y[i] === null ? NaN : f(s.y[i]);
        if (isFinite(y)) { lo = Math.min(lo, y); hi = Math.max(hi, y); }
      }
    });
    spec.lines.forEach(function (line) {
      var y = f(line.y);
      if (isFinite(y) && (!isFinite(lo) || (y >= lo - (hi - lo) && y <= hi + (hi - lo)))) {
        lo = Math.min(isFinite(lo) ? lo : y, y); hi = Math.max(isFinite(hi) ? hi : y, y);
      }
    });
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-12) { lo -= 0.5; hi += 0.5; }
    var pad = 0.05 * (hi - lo);
    lo -= pad; hi += pad;
    function yOf(y) { return MT + (hi - y) / (hi - lo) * (H - MT - MB); }
    this.yOf = yOf;
    while (this.axes.firstChild) { this.axes.removeChild(this.axes.firstChild); }
    while (this.plot.firstChild) { this.plot.removeChild(this.plot.firstChild); }
    el("rect", {x: ML, y: MT, width: W - ML - MR, height: H - MT - MB, "class": "frame"},
       this.axes);
    yTicks(spec, lo, hi).forEach(function (tick) {
      var y = yOf(tick[0]);
      el("line", {x1: ML, x2: W - MR, y1: y, y2: y, "class": "grid"}, self.axes);
      el("text", {x: ML - 4, y: y + 4, "text-anchor": "end"}, self.axes).textContent = tick[1];
    });
    niceTicks(view[0], view[1], 8).forEach(function (time) {
      var x = xOf(time);
      el("line", {x1: x, x2: x, y1: MT, y2: H - MB, "class": "grid"}, self.axes);
      el("text", {x: x, y: H - 8, "text-anchor": "middle"}, self.axes).textContent = fmt(time);
    });
    el("text", {x: W - MR, y: H - 8, "text-anchor": "end"}, this.axes).textContent = "t [s]";
    var clip = "clip-" + spec.id;
    var defs = el("defs", {}, this.plot);
    el("rect", {x: ML, y: MT, width: W - ML - MR, height: H - MT - MB}, el("clipPath", {id: clip}, defs));
    var group = el("g", {"clip-path": "url(#" + clip + ")"}, this.plot);
    spec.lines.forEach(function (line) {
      var y = yOf(f(line.y));
      if (isFinite(y)) {
        el("line", {x1: ML, x2: W - MR, y1: y, y2: y, stroke: line.color, "class": "bound"}, group);
      }
    });
    spec.series.forEach(function (s) {
      var d = "", pen = "M";
      for (var i = first; i <= last; i++) {
        var y = s.y[i] === null ? NaN : f(s.y[i]);
        if (!isFinite(y)) { pen = "M"; continue; }
        d += pen + xOf(t[i]).toFixed(1) + " " + yOf(y).toFixed(1);
        pen = "L";
      }
      el("path", {d: d, stroke: s.color, "class": "series"}, group);
    });
  };
  Panel.prototype.showHover = function (time) {
    var x = xOf(time), i = index(time);
    this.hover.setAttribute("x1", x); this.hover.setAttribute("x2", x);
    this.hover.setAttribute("visibility", "visible");
    this.readout.textContent = "t = " + fmt(t[i]) + " s: " + this.spec.series.map(function (s) {
      return (s.name ? s.name + " " : "") + fmt(s.y[i]);
    }).join(", ");
  };
  Panel.prototype.listen = function () {
    var self = this, svg = this.svg, start = null;
    svg.addEventListener("mousemove", function (event) {
      var x = Math.min(Math.max(svgX(svg, event), ML), W - MR);
      panels.forEach(function (p) { p.showHover(tOf(x)); });
      if (start !== null) {
        self.band.setAttribute("x", Math.min(start, x));
        self.band.setAttribute("width", Math.abs(x - start));
        self.band.setAttribute("visibility", "visible");
      }
    });
    svg.addEventListener("mouseleave", function () {
      panels.forEach(function (p) { p.hover.setAttribute("visibility", "hidden"); });
    });
    svg.addEventListener("mousedown", function (event) {
      start = Math.min(Math.max(svgX(svg, event), ML), W - MR);
      event.preventDefault();
    });
    window.addEventListener("mouseup", function (event) {
      if (start === null) { return; }
      var end = Math.min(Math.max(svgX(svg, event), ML), W - MR);
      self.band.setAttribute("visibility", "hidden");
      if (Math.abs(end - start) > 4) {
        zoom(tOf(Math.min(start, end)), tOf(Math.max(start, end)));
      } else if (event.target && svg.contains(event.target)) {
        seek(tOf(end));
      }
      start = null;
    });
    svg.addEventListener("dblclick", function () { zoom(full[0], full[1]); });
  };

  function zoom(a, b) {
    view = [Math.max(full[0], a), Math.min(full[1], b)];
    if (view[1] - view[0] < 1e-9) { view = full.slice(); }
    panels.forEach(function (p) { p.draw(); });
    setCursor(cursor);
  }
  var cursor = t[0];
  function setCursor(time) {
    cursor = Math.min(Math.max(time, full[0]), full[1]);
    var x = xOf(cursor), inside = cursor >= view[0] && cursor <= view[1];
    panels.forEach(function (p) {
      p.cursor.setAttribute("x1", x); p.cursor.setAttribute("x2", x);
      p.cursor.setAttribute("data-t", cursor.toFixed(3));
      p.cursor.setAttribute("visibility", inside ? "visible" : "hidden");
    });
    top.move(cursor);
  }
  function seek(time) {
    if (video && speed) {
      video.currentTime = Math.max(0, time / speed);
    }
    setCursor(time);
  }

  // The top view: the workspace in world coordinates (y up), each car's path and where it is.
  var top = (function () {
    var spec = data.top, figure = document.getElementById("explore-top");
    if (!figure || !spec) { return {move: function () {}}; }
    var margin = 0.04 * Math.max(spec.width, spec.height);
    var svg = el("svg", {viewBox: [-margin, -margin, spec.width + 2 * margin,
                                   spec.height + 2 * margin].join(" "),
                         role: "img", "aria-label": "top view"}, null);
    figure.insertBefore(svg, figure.firstChild);
    var world = el("g", {transform: "translate(0," + spec.height + ") scale(1,-1)"}, svg);
    var unit = Math.max(spec.width, spec.height) / 400;
    el("rect", {x: 0, y: 0, width: spec.width, height: spec.height, "class": "walls",
                "stroke-width": 3 * unit}, world);
    spec.boids.x.forEach(function (x, i) {
      el("circle", {cx: x, cy: spec.boids.y[i], r: spec.boids.r[i], fill: spec.boids.color[i],
                    "class": "boid"}, world);
    });
    var markers = spec.cars.map(function (car) {
      var points = car.x.map(function (x, i) { return x === null ? null : x + "," + car.y[i]; })
        .filter(function (p) { return p !== null; }).join(" ");
      el("polyline", {points: points, stroke: car.color, "stroke-width": 2 * unit,
                      "class": "path"}, world);
      el("circle", {cx: car.start[0], cy: car.start[1], r: 4 * unit, stroke: car.color,
                    "stroke-width": unit, fill: "none"}, world);
      el("circle", {cx: car.target[0], cy: car.target[1], r: car.tolerance, stroke: car.color,
                    "stroke-width": unit, fill: car.color, "fill-opacity": 0.2}, world);
      var marker = el("circle", {r: car.radius, fill: car.color, "fill-opacity": 0.55,
                                 stroke: "#1b1f24", "stroke-width": unit}, world);
      var label = el("text", {"font-size": 12 * unit, "class": "label"}, svg);
      label.textContent = car.name;
      return {car: car, marker: marker, label: label};
    });
    return {move: function (time) {
      var ts = spec.t, lo = 0, hi = ts.length - 1;
      while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (ts[mid] < time) { lo = mid; } else { hi = mid; } }
      var i = Math.abs(ts[hi] - time) < Math.abs(time - ts[lo]) ? hi : lo;
      markers.forEach(function (m) {
        var x = m.car.x[i], y = m.car.y[i];
        if (x === null) { return; }
        m.marker.setAttribute("cx", x); m.marker.setAttribute("cy", y);
        m.label.setAttribute("x", x + m.car.radius);
        m.label.setAttribute("y", spec.height - y - m.car.radius);
      });
    }};
  })();

  data.panels.forEach(function (spec) { panels.push(new Panel(spec)); });
  panels.forEach(function (p) { p.draw(); });
  var reset = document.getElementById("explore-reset");
  if (reset) { reset.addEventListener("click", function () { zoom(full[0], full[1]); }); }
  setCursor(video && speed ? 0 : full[1]);
  if (video && speed) {
    var follow = function () { setCursor(video.currentTime * speed); };
    ["timeupdate", "seeked", "seeking", "loadedmetadata"].forEach(function (name) {
      video.addEventListener(name, follow);
    });
    var tick = function () {
      follow();
      if (!video.paused && !video.ended) { window.requestAnimationFrame(tick); }
    };
    video.addEventListener("play", function () { window.requestAnimationFrame(tick); });
  }
  document.documentElement.setAttribute("data-explore", "ready");
})();
