/* The cycle view's script (planner.outputs.view): builds the scene from the page's
 * #cycle-data JSON with the inlined three.js and replays the cycle.
 *
 * three.js is imported from blob: URLs made here from the inlined text, so the page makes no
 * request. For tests and tools: window.cycleDuration (s), window.cycleView (state, seek(t)),
 * and, once the first frame is drawn, <html data-view-state="{...}">. A location hash
 * "#probe=t1,t2" records the pose of every joint and the tool point at those times.
 */
(function () {
  "use strict";
  var state = { ready: false, errors: [], duration: 0, drawn: 0, webgl: null, probes: [] };
  window.cycleView = state;
  var consoleError = console.error.bind(console);
  console.error = function () {
    state.errors.push(Array.prototype.map.call(arguments, String).join(" "));
    consoleError.apply(null, arguments);
  };
  window.addEventListener("error", function (e) { state.errors.push(String(e.message || e)); });
  window.addEventListener("unhandledrejection", function (e) {
    state.errors.push("unhandled rejection: " + e.reason);
  });

  var data = JSON.parse(document.getElementById("cycle-data").textContent);
  var D = data.duration_s;
  window.cycleDuration = D;
  state.duration = D;

  function report() {
    document.documentElement.setAttribute("data-view-state", JSON.stringify(state));
  }
  function source(id) { return document.getElementById("src-" + id).textContent; }
  function blobUrl(text) {
    return URL.createObjectURL(new Blob([text], { type: "text/javascript" }));
  }
  function bytes(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }
  function f32(b64) { return new Float32Array(bytes(b64)); }
  function u32(b64) { return new Uint32Array(bytes(b64)); }
  function fmt(x, d) { return Number(x).toFixed(d === undefined ? 3 : d); }
  function el(tag, cls, text) {
    var e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  async function load() {
    var core = blobUrl(source("three-core"));
    var module = blobUrl(source("three-module").split('"./three.core.min.js"').join(JSON.stringify(core)));
    var THREE = await import(module);
    var orbit = blobUrl(source("orbitcontrols").split("'three'").join(JSON.stringify(module)));
    var controls = await import(orbit);
    build(THREE, controls.OrbitControls);
  }

  function build(THREE, OrbitControls) {
    THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
    var R = data.scene.radius, C = new THREE.Vector3().fromArray(data.scene.center);
    var container = document.getElementById("viewport");
    var renderer = new THREE.WebGLRenderer({ antialias: true });
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    renderer.setSize(window.innerWidth, window.innerHeight);
    container.appendChild(renderer.domElement);
    var gl = renderer.getContext();
    state.webgl = (typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext)
      ? "webgl2" : "webgl";

    var scene = new THREE.Scene();
    scene.background = new THREE.Color(0xf3f4f6);
    var camera = new THREE.PerspectiveCamera(40, window.innerWidth / window.innerHeight, R / 200, R * 60);
    camera.up.set(0, 0, 1);
    camera.position.copy(C).add(new THREE.Vector3(1.7 * R, -2.3 * R, 1.4 * R));
    var orbit = new OrbitControls(camera, renderer.domElement);
    orbit.target.copy(C);
    orbit.update();

    scene.add(new THREE.HemisphereLight(0xffffff, 0x7f8796, 2.2));
    var sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.copy(C).add(new THREE.Vector3(2 * R, -3 * R, 4 * R));
    scene.add(sun);
    var step = R > 2 ? 0.5 : 0.1;
    var half = Math.ceil((Math.max(Math.abs(C.x), Math.abs(C.y)) + 1.2 * R) / step) * step;
    var grid = new THREE.GridHelper(2 * half, Math.min(200, Math.round(2 * half / step)), 0xb8bcc4, 0xdde0e5);
    grid.rotation.x = Math.PI / 2;
    scene.add(grid);
    scene.add(new THREE.AxesHelper(Math.max(0.25 * data.scene.reach, 0.05)));

    // The robot: one group per joint of its model (0: the base), posed every frame.
    var nJ = data.frames.n_joints;
    var bodies = [scene];
    for (var j = 1; j <= nJ; j++) { var g = new THREE.Group(); scene.add(g); bodies.push(g); }
    var triangles = 0;
    function geometry(part) {
      var g;
      switch (part.type) {
        case "box": return new THREE.BoxGeometry(part.size[0], part.size[1], part.size[2]);
        case "sphere": return new THREE.SphereGeometry(part.radius, 24, 16);
        case "cylinder":
          g = new THREE.CylinderGeometry(part.radius, part.radius, part.length, 32);
          g.rotateX(Math.PI / 2);
          return g;
        case "capsule":
          g = new THREE.CapsuleGeometry(part.radius, part.length, 6, 16);
          g.rotateX(Math.PI / 2);
          return g;
        case "plane": return new THREE.PlaneGeometry(part.size, part.size);
        case "mesh":
          g = new THREE.BufferGeometry();
          g.setAttribute("position", new THREE.BufferAttribute(f32(part.positions), 3));
          g.setIndex(new THREE.BufferAttribute(u32(part.indices), 1));
          g.computeVertexNormals();
          return g;
      }
      return null;
    }
    function addPart(part) {
      var g = geometry(part);
      if (!g) return;
      var m = new THREE.Mesh(g, new THREE.MeshStandardMaterial({
        color: part.color, roughness: 0.55, metalness: 0.1,
        transparent: part.opacity < 1, opacity: part.opacity,
        side: part.type === "mesh" || part.type === "plane" ? THREE.DoubleSide : THREE.FrontSide,
        depthWrite: part.opacity >= 1,
      }));
      m.matrixAutoUpdate = false;
      m.matrix.fromArray(part.matrix);
      (bodies[part.body] || scene).add(m);
      triangles += g.index ? g.index.count / 3 : g.attributes.position.count / 3;
    }
    data.robot_parts.forEach(addPart);
    data.cell.forEach(addPart);

    // Tool paths, coloured by leg time; the current leg thicker.
    var legPaths = new THREE.Group();
    scene.add(legPaths);
    var tube = Math.max(0.0025 * R, 0.0015);
    var curves = data.legs.map(function (leg) {
      var a = f32(leg.path), pts = [];
      for (var i = 0; i < leg.n; i++) pts.push(new THREE.Vector3(a[3 * i], a[3 * i + 1], a[3 * i + 2]));
      return pts;
    });
    data.legs.forEach(function (leg, k) {
      var pts = curves[k];
      var color = new THREE.Color(leg.color);
      if (data.legs.length <= 200 && pts.length > 1) {
        var curve = new THREE.CatmullRomCurve3(pts);
        var mesh = new THREE.Mesh(new THREE.TubeGeometry(curve, 2 * pts.length, tube, 6, false),
          new THREE.MeshStandardMaterial({ color: color, roughness: 0.7 }));
        legPaths.add(mesh);
        var mid = curve.getPointAt(0.5), dir = curve.getTangentAt(0.5);
        if (curve.getLength() > 1e-6) {
          var cone = new THREE.Mesh(new THREE.ConeGeometry(3 * tube, 9 * tube, 12),
            new THREE.MeshStandardMaterial({ color: color }));
          cone.position.copy(mid);
          cone.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), dir.normalize());
          legPaths.add(cone);
        }
      } else {
        legPaths.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts),
          new THREE.LineBasicMaterial({ color: color })));
      }
    });
    var highlight = null, highlighted = -1;
    function highlightLeg(k) {
      if (k === highlighted) return;
      highlighted = k;
      if (highlight) { scene.remove(highlight); highlight.geometry.dispose(); highlight = null; }
      if (k < 0 || curves[k].length < 2) return;
      highlight = new THREE.Mesh(
        new THREE.TubeGeometry(new THREE.CatmullRomCurve3(curves[k]), 4 * curves[k].length, 2.6 * tube, 10, false),
        new THREE.MeshStandardMaterial({ color: data.legs[k].color, emissive: 0x333333, transparent: true, opacity: 0.85 }));
      highlight.visible = legPaths.visible;
      scene.add(highlight);
    }

    // Task points, the start, the approach axes.
    var ball = Math.max(0.009 * R, 0.004);
    var pointGeom = new THREE.SphereGeometry(ball, 14, 10);
    var pointMat = new THREE.MeshStandardMaterial({ color: 0x2b2f36 });
    var axisLen = 0.09 * R;
    data.points.forEach(function (p) {
      var m = new THREE.Mesh(pointGeom, pointMat);
      m.position.fromArray(p.position);
      scene.add(m);
      if (p.axis) {
        var dir = new THREE.Vector3().fromArray(p.axis).normalize();
        var from = new THREE.Vector3().fromArray(p.position).addScaledVector(dir, -axisLen);
        scene.add(new THREE.ArrowHelper(dir, from, axisLen, 0xd62728, 0.28 * axisLen, 0.14 * axisLen));
      }
    });
    var startMark = new THREE.Mesh(new THREE.OctahedronGeometry(2.4 * ball),
      new THREE.MeshStandardMaterial({ color: 0x2ca02c }));
    startMark.position.fromArray(data.start.position);
    scene.add(startMark);
    var tcp = new THREE.Mesh(new THREE.SphereGeometry(1.5 * ball, 16, 12),
      new THREE.MeshStandardMaterial({ color: 0xff7f0e, emissive: 0x552200 }));
    scene.add(tcp);

    // Point ids: page elements placed over the canvas every frame.
    var layer = document.getElementById("labels-layer");
    var labels = data.points.slice(0, 400).map(function (p) {
      var e = el("div", "label", p.id);
      layer.appendChild(e);
      return { e: e, at: new THREE.Vector3().fromArray(p.position) };
    });
    var showLabels = document.getElementById("labels");
    var v = new THREE.Vector3();
    function placeLabels() {
      layer.style.display = showLabels.checked ? "" : "none";
      if (!showLabels.checked) return;
      var w = window.innerWidth, h = window.innerHeight;
      labels.forEach(function (l) {
        v.copy(l.at).project(camera);
        if (v.z > 1 || v.z < -1) { l.e.style.display = "none"; return; }
        l.e.style.display = "";
        l.e.style.transform = "translate(" + ((v.x + 1) / 2 * w + 6).toFixed(1) + "px," +
          ((1 - v.y) / 2 * h - 16).toFixed(1) + "px)";
      });
    }

    // The motion: poses of every joint every period_s, interpolated.
    var P = data.frames.period_s, N = data.frames.n;
    var poses = f32(data.frames.poses), tool = f32(data.frames.tool);
    var qa = new THREE.Quaternion(), qb = new THREE.Quaternion();
    function apply(t) {
      var x = Math.min(Math.max(t / P, 0), N - 1);
      var i0 = Math.min(Math.floor(x), N - 1), i1 = Math.min(i0 + 1, N - 1), w = x - i0;
      for (var j = 1; j <= nJ; j++) {
        var a = (i0 * nJ + j - 1) * 7, b = (i1 * nJ + j - 1) * 7, body = bodies[j];
        body.position.set(poses[a] + w * (poses[b] - poses[a]), poses[a + 1] + w * (poses[b + 1] - poses[a + 1]),
          poses[a + 2] + w * (poses[b + 2] - poses[a + 2]));
        qa.set(poses[a + 3], poses[a + 4], poses[a + 5], poses[a + 6]);
        qb.set(poses[b + 3], poses[b + 4], poses[b + 5], poses[b + 6]);
        body.quaternion.slerpQuaternions(qa, qb, w);
      }
      tcp.position.set(tool[3 * i0] + w * (tool[3 * i1] - tool[3 * i0]),
        tool[3 * i0 + 1] + w * (tool[3 * i1 + 1] - tool[3 * i0 + 1]),
        tool[3 * i0 + 2] + w * (tool[3 * i1 + 2] - tool[3 * i0 + 2]));
      var seg = segmentAt(t);
      highlightLeg(seg && seg.kind === "leg" ? seg.leg : -1);
      return seg;
    }
    function segmentAt(t) {
      var segs = data.segments;
      for (var i = 0; i < segs.length; i++) {
        if (t < segs[i].end || (i === segs.length - 1 && t <= segs[i].end)) return t >= segs[i].start ? segs[i] : null;
      }
      return null;
    }
    function describe(seg) {
      if (!seg) return "at rest";
      if (seg.kind === "dwell") return "dwell at " + seg.at + " (" + fmt(seg.end - seg.start) + " s)";
      return "leg " + (seg.leg + 1) + " of " + data.legs.length + ": " + seg.from + " → " + seg.to +
        " (" + fmt(seg.end - seg.start) + " s)";
    }

    // The controls.
    document.getElementById("title").textContent = (data.name ? data.name + " — " : "") + data.robot +
      ": cycle " + fmt(data.cycle_time_s) + " s, " + data.points.length + " points, " + data.legs.length +
      " legs" + (data.verified ? "" : " — NOT verified against the limits");
    var notes = document.getElementById("notes");
    notes.textContent = "robot drawn from its " + data.geometry +
      (data.notes.length ? "; " + data.notes.join("; ") : "");
    var play = document.getElementById("play"), speedSel = document.getElementById("speed");
    var scrub = document.getElementById("scrub"), now = document.getElementById("now");
    var showPaths = document.getElementById("paths");
    scrub.max = String(D);
    var t = 0, playing = D > 0, speed = 1, last = null, frames = 0;
    play.textContent = playing ? "Pause" : "Play";
    play.addEventListener("click", function () {
      playing = !playing && D > 0;
      play.textContent = playing ? "Pause" : "Play";
    });
    speedSel.addEventListener("change", function () { speed = Number(speedSel.value); });
    scrub.addEventListener("input", function () { t = Number(scrub.value); });
    showPaths.addEventListener("change", function () {
      legPaths.visible = showPaths.checked;
      if (highlight) highlight.visible = showPaths.checked;
    });
    window.addEventListener("keydown", function (e) {
      if (e.code === "Space" && e.target.tagName !== "SELECT") { e.preventDefault(); play.click(); }
    });
    window.addEventListener("resize", function () {
      camera.aspect = window.innerWidth / window.innerHeight;
      camera.updateProjectionMatrix();
      renderer.setSize(window.innerWidth, window.innerHeight);
    });
    legend(data);

    state.seek = function (time) { t = Math.min(Math.max(Number(time), 0), D); return apply(t); };
    state.time = function () { return t; };
    state.frames = N;
    state.joints = nJ;
    state.legs = data.legs.length;
    state.points = data.points.length;
    state.triangles = triangles;
    state.geometry = data.geometry;

    var probe = /probe=([^&]*)/.exec(window.location.hash);
    if (probe) {
      playing = false;
      probe[1].split(",").filter(Boolean).forEach(function (s) {
        var time = Number(s), seg = state.seek(time), body = [];
        scene.updateMatrixWorld(true);
        for (var j = 1; j <= nJ; j++) {
          body.push(bodies[j].position.toArray().concat(bodies[j].quaternion.toArray()));
        }
        state.probes.push({ t: time, segment: describe(seg), tool: tcp.position.toArray(), bodies: body });
      });
      t = 0;
    }

    function frame(ms) {
      if (last !== null && playing) {
        t += Math.min((ms - last) / 1000, 0.25) * speed;
        if (t > D) t = D > 0 ? t % D : 0;
      }
      last = ms;
      var seg = apply(t);
      scrub.value = String(t);
      now.textContent = "t = " + fmt(t) + " s of " + fmt(D) + " s · " + describe(seg);
      renderer.render(scene, camera);
      placeLabels();
      if (!state.ready) firstFrame();
      if (++frames % 30 === 0) report();  // later errors reach the page's state too
      requestAnimationFrame(frame);
    }
    function firstFrame() {
      var w = gl.drawingBufferWidth, h = gl.drawingBufferHeight, px = new Uint8Array(4 * w * h);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      var bg = [0xf3, 0xf4, 0xf6], drawn = 0;
      for (var i = 0; i < px.length; i += 16) {
        if (Math.abs(px[i] - bg[0]) + Math.abs(px[i + 1] - bg[1]) + Math.abs(px[i + 2] - bg[2]) > 24) drawn++;
      }
      state.drawn = drawn / (px.length / 16);
      state.ready = true;
      report();
    }
    requestAnimationFrame(frame);
  }

  function legend(d) {
    var box = document.getElementById("legend");
    box.appendChild(el("div", "legend-title", "leg time (s)"));
    var bar = el("div", "bar");
    bar.style.background = "linear-gradient(to right," + d.scale.join(",") + ")";
    box.appendChild(bar);
    var ends = el("div", "ends");
    ends.appendChild(el("span", "", fmt(d.leg_time_s[0], 2)));
    ends.appendChild(el("span", "", fmt(d.leg_time_s[1], 2)));
    box.appendChild(ends);
    [["dot", "#2b2f36", "task point"], ["diamond", "#2ca02c", "start"],
      ["arrow", "#d62728", "approach axis (tool direction)"], ["dot", "#ff7f0e", "tool centre point"],
      ["line", d.scale[4], "tool path of a leg (thick: current leg)"]].forEach(function (item) {
      var row = el("div", "item");
      var mark = el("span", "mark " + item[0]);
      mark.style.setProperty("--c", item[1]);
      row.appendChild(mark);
      row.appendChild(el("span", "", item[2]));
      box.appendChild(row);
    });
  }

  load().catch(function (e) {
    console.error("the view could not start: " + ((e && e.stack) || e));
    var n = document.getElementById("notes");
    if (n) n.textContent = "The 3-D view could not start: " + e;
    report();
  });
})();
