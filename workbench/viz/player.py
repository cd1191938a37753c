"""The animation page: MeshCat's viewer embedded, the run's data, and the player (play/pause, time
scrubber, speed) that replays the precomputed poses.

The page exposes ``window.wbAnimation`` for scripts and tests: ``seek(t)``, ``time()``, ``play()``,
``pause()``, ``setSpeed(s)``, ``frameTimes(run)`` (the run's frame instants), ``poses(groupId)``
(``{body: [x, y, z, qx, qy, qz, qw]}``, each body's pose in the world read back from the three.js
scene graph: the inverse of MeshCat's root times the body's ``matrixWorld``) and ``ready``.
"""
from __future__ import annotations

import html
import json
from pathlib import Path

__all__ = ["page", "viewer_js", "PLAYER_JS", "PLAYER_CSS"]


def viewer_js():
    """MeshCat's viewer (``meshcat/viewer/dist/main.min.js`` of the installed meshcat package)."""
    import importlib.util

    from ..errors import WorkbenchError

    spec = importlib.util.find_spec("meshcat")  # located, not imported (its __init__ starts on zmq)
    if spec is None or not spec.submodule_search_locations:
        raise WorkbenchError("the animation needs the meshcat package (pip install meshcat): its viewer is embedded")
    p = Path(list(spec.submodule_search_locations)[0]) / "viewer" / "dist" / "main.min.js"
    if not p.is_file():
        raise WorkbenchError(f"meshcat's viewer script is missing ({p}); reinstall meshcat")
    return p.read_text(encoding="utf-8")


PLAYER_CSS = """
html,body{margin:0;height:100%;overflow:hidden;font:13px/1.3 system-ui,sans-serif;background:#fff}
#meshcat-pane{position:absolute;left:0;right:0;top:0;bottom:0}
#wb-bar{position:absolute;left:0;right:0;bottom:0;background:rgba(255,255,255,.92);border-top:1px solid #bbb;
 padding:4px 8px;display:flex;flex-wrap:wrap;align-items:center;gap:6px 10px;z-index:10}
#wb-bar button{min-width:4.5em}
#wb-scrub{flex:1 1 260px}
#wb-ticks{position:absolute;left:0;right:0;bottom:100%;height:6px;pointer-events:none}
#wb-time{font-family:monospace;min-width:12em}
#wb-legend{position:absolute;left:6px;top:6px;background:rgba(255,255,255,.88);padding:4px 8px;border-radius:4px;z-index:10;
 max-width:60%}
#wb-legend label{display:block;white-space:nowrap}
#wb-legend .sw{display:inline-block;width:.9em;height:.9em;margin:0 .3em;vertical-align:-.1em;border:1px solid #555}
#wb-notes{color:#7a3b00;white-space:normal}
"""

PLAYER_JS = r"""
(function () {
  const D = JSON.parse(document.getElementById("wb-animation-data").textContent);
  const THREE = MeshCat.THREE;
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  const f64 = (s) => { const b = atob(s); const u = new Uint8Array(b.length);
    for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i); return new Float64Array(u.buffer); };
  const u8 = (s) => { const b = atob(s); const u = new Uint8Array(b.length);
    for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i); return u; };
  const tracks = D.tracks.map((tr) => f64(tr.t));
  const geomCache = {};
  let uuid = 0;
  const uid = () => "wb-" + (++uuid);
  function material(g) {
    return new THREE.MeshLambertMaterial({color: g.color, transparent: g.opacity < 1, opacity: g.opacity,
                                          depthWrite: g.opacity >= 1});
  }
  function meshObject(b, g, path) {
    // a mesh file is parsed once (by MeshCat's loaders) and its geometry shared by every body using it
    const m = D.meshes[b.mesh];
    const scale = new THREE.Matrix4().makeScale(b.scale[0], b.scale[1], b.scale[2]);
    if (geomCache[b.mesh] === undefined) {
      const gid = uid(), mid = uid(), oid = uid();
      const col = new THREE.Color(g.color).getHex();
      viewer.handle_command({type: "set_object", path: path, object: {
        metadata: {version: 4.5, type: "Object"},
        geometries: [{uuid: gid, type: "_meshfile_geometry", format: m.format, data: m.format === "stl" ? u8(m.b64) : m.text}],
        materials: [{uuid: mid, type: "MeshLambertMaterial", color: col, transparent: g.opacity < 1, opacity: g.opacity,
                     depthWrite: g.opacity >= 1}],
        object: {uuid: oid, type: "Mesh", geometry: gid, material: mid, matrix: scale.toArray()}}});
      const obj = viewer.scene_tree.find(path.split("/").filter((x) => x).concat(["<object>"])).object;
      if (m.format === "stl") obj.geometry.computeVertexNormals();  // an STL's facet normals are often 0
      geomCache[b.mesh] = obj.geometry;
      return null;
    }
    const mesh = new THREE.Mesh(geomCache[b.mesh], material(g));
    mesh.matrix.copy(scale); mesh.matrix.decompose(mesh.position, mesh.quaternion, mesh.scale);
    return mesh;
  }
  function shapeObject(b, g) {
    let geo;
    if (b.kind === "box") geo = new THREE.BoxGeometry(b.size[0], b.size[1], b.size[2]);
    else if (b.kind === "sphere") geo = new THREE.SphereGeometry(b.size[0], 24, 16);
    else { geo = new THREE.CylinderGeometry(b.size[0], b.size[0], b.size[1], 24); geo.rotateX(Math.PI / 2); }
    return new THREE.Mesh(geo, material(g));
  }
  const nodes = {};  // group id -> [body nodes]
  const root = viewer.scene_tree.find(["meshcat"]);
  for (const g of D.groups) {
    const bodies = D.bodies[g.shapes];
    g.P = f64(g.poses);
    g.T = tracks[g.track];
    nodes[g.id] = [];
    bodies.forEach((b, k) => {
      const path = "/meshcat/" + g.id + "/" + b.name;
      const obj = b.kind === "mesh" ? meshObject(b, g, path) : shapeObject(b, g);
      if (obj !== null) viewer.set_object(path.split("/").filter((x) => x), obj);
      nodes[g.id].push(viewer.scene_tree.find(path.split("/").filter((x) => x)));
    });
    if (g.tool) {
      const tp = f64(g.tool);
      const geo = new THREE.BufferGeometry();
      geo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(tp), 3));
      viewer.set_object(["meshcat", g.id, "tool path"], new THREE.Line(geo, new THREE.LineBasicMaterial({color: g.color})));
      g.tp = tp;
      const dot = new THREE.Mesh(new THREE.SphereGeometry(0.012 * Math.max(D.radius, 0.3) / 0.3, 16, 12),
                                 new THREE.MeshBasicMaterial({color: g.color, transparent: g.opacity < 1, opacity: Math.max(g.opacity, 0.5)}));
      viewer.set_object(["meshcat", g.id, "tool"], dot);
      g.toolNode = viewer.scene_tree.find(["meshcat", g.id, "tool"]);
    }
    if (g.samples) {
      const sp = f64(g.samples);
      const geo = new THREE.BufferGeometry();
      geo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(sp), 3));
      viewer.set_object(["meshcat", g.id, "sample instants"],
                        new THREE.Points(geo, new THREE.PointsMaterial({color: "#222222", size: 4, sizeAttenuation: false})));
    }
  }
  // camera: looking at the runs' bounding box from the front right, above
  // (the camera's frame is three.js's, y up: a point (x, y, z) of the z-up world is (x, z, -y) there)
  const c = D.centre, r = Math.max(D.radius, 0.3);
  const ex = [c[0] + 2.6 * r, c[1] + 1.9 * r, c[2] + 1.3 * r];
  viewer.camera.position.set(ex[0], ex[2], -ex[1]);
  viewer.controls.target.set(c[0], c[2], -c[1]);
  viewer.controls.update();

  let t = D.t0, playing = false, speed = D.speed, last = null;
  const scrub = document.getElementById("wb-scrub"), btn = document.getElementById("wb-play");
  const tl = document.getElementById("wb-time"), sel = document.getElementById("wb-speed");
  scrub.min = D.t0; scrub.max = D.t1; scrub.step = "any"; scrub.value = D.t0;
  function frameAt(T, x) {  // index i and weight a: x between T[i] and T[i+1]
    const n = T.length;
    if (x <= T[0]) return [0, 0];
    if (x >= T[n - 1]) return [n - 1, 0];
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (T[mid] <= x) lo = mid; else hi = mid; }
    return [lo, (x - T[lo]) / (T[lo + 1] - T[lo])];
  }
  const qa = new THREE.Quaternion(), qb = new THREE.Quaternion();
  function show(x) {
    for (const g of D.groups) {
      const [i, a] = frameAt(g.T, x), ns = nodes[g.id], S = ns.length, j = Math.min(i + 1, g.T.length - 1);
      ns.forEach((nd, k) => {
        const p = g.P, o = (i * S + k) * 7, o2 = (j * S + k) * 7, ob = nd.object;
        if (a === 0) {
          ob.position.set(p[o], p[o + 1], p[o + 2]);
          ob.quaternion.set(p[o + 3], p[o + 4], p[o + 5], p[o + 6]);
        } else {
          ob.position.set(p[o] + a * (p[o2] - p[o]), p[o + 1] + a * (p[o2 + 1] - p[o + 1]), p[o + 2] + a * (p[o2 + 2] - p[o + 2]));
          qa.set(p[o + 3], p[o + 4], p[o + 5], p[o + 6]); qb.set(p[o2 + 3], p[o2 + 4], p[o2 + 5], p[o2 + 6]);
          if (qa.dot(qb) < 0) qb.set(-qb.x, -qb.y, -qb.z, -qb.w);
          ob.quaternion.set(qa.x + a * (qb.x - qa.x), qa.y + a * (qb.y - qa.y), qa.z + a * (qb.z - qa.z), qa.w + a * (qb.w - qa.w)).normalize();
        }
      });
      if (g.toolNode) {
        const p = g.tp, o = i * 3, o2 = j * 3;
        g.toolNode.object.position.set(p[o] + a * (p[o2] - p[o]), p[o + 1] + a * (p[o2 + 1] - p[o + 1]), p[o + 2] + a * (p[o2 + 2] - p[o + 2]));
      }
    }
    tl.textContent = "t = " + x.toFixed(3) + " s / " + D.t1.toFixed(3) + " s";
    viewer.set_dirty();
  }
  function seek(x) { t = Math.min(Math.max(Number(x), D.t0), D.t1); scrub.value = t; show(t); }
  function tick(now) {
    if (!playing) return;
    if (last !== null) {
      t += (now - last) / 1000 * speed;
      if (t >= D.t1) { t = D.t1; playing = false; btn.textContent = "Play"; }
    }
    last = now; scrub.value = t; show(t);
    if (playing) requestAnimationFrame(tick);
  }
  function play() { if (t >= D.t1) t = D.t0; playing = true; last = null; btn.textContent = "Pause"; requestAnimationFrame(tick); }
  function pause() { playing = false; btn.textContent = "Play"; }
  btn.addEventListener("click", () => (playing ? pause() : play()));
  scrub.addEventListener("input", () => { pause(); seek(scrub.value); });
  sel.value = String(speed);
  if (sel.value !== String(speed)) { const o = document.createElement("option"); o.value = String(speed); o.textContent = speed + "x"; sel.appendChild(o); sel.value = String(speed); }
  sel.addEventListener("change", () => { speed = Number(sel.value); });
  // legend: one line per group, its checkbox toggles it
  const lg = document.getElementById("wb-legend");
  const title = document.createElement("b"); title.textContent = D.title; lg.appendChild(title);
  for (const g of D.groups) {
    const l = document.createElement("label"), cb = document.createElement("input"), sw = document.createElement("span");
    cb.type = "checkbox"; cb.checked = true; cb.dataset.group = g.id;
    cb.addEventListener("change", () => { root.find([g.id]).object.visible = cb.checked; viewer.set_dirty(); });
    sw.className = "sw"; sw.style.background = g.color; sw.style.opacity = Math.max(g.opacity, 0.4);
    l.appendChild(cb); l.appendChild(sw); l.appendChild(document.createTextNode(g.label)); lg.appendChild(l);
  }
  const nt = document.getElementById("wb-notes");
  nt.textContent = D.notes.concat(D.problems).join("; ");
  // the time bar's ticks: sample instants, the end of a run that stopped early
  const cv = document.getElementById("wb-ticks");
  function ticks() {
    const w = scrub.clientWidth, x0 = scrub.offsetLeft; cv.width = cv.parentElement.clientWidth; cv.height = 6;
    const cx = cv.getContext("2d"); cx.clearRect(0, 0, cv.width, 6);
    const X = (s) => x0 + 8 + (w - 16) * (s - D.t0) / Math.max(D.t1 - D.t0, 1e-12);
    cx.fillStyle = "rgba(0,0,0,.45)";
    for (const g of D.groups) if (g.sampleTimes) { const ts = f64(g.sampleTimes); const st = Math.max(1, Math.floor(ts.length / w));
      for (let k = 0; k < ts.length; k += st) cx.fillRect(Math.round(X(ts[k])), 0, 1, 6); }
    cx.fillStyle = "#c0392b";
    for (const g of D.groups) { const e = g.T[g.T.length - 1]; if (e < D.t1) cx.fillRect(Math.round(X(e)) - 1, 0, 3, 6); }
  }
  window.addEventListener("resize", ticks);
  ticks();
  seek(D.t0);
  window.wbAnimation = {
    seek: seek, play: play, pause: pause, time: () => t, setSpeed: (s) => { speed = Number(s); },
    frameTimes: (run) => Array.from(tracks[run]), groups: D.groups.map((g) => g.id),
    poses: function (gid) {
      root.object.updateMatrixWorld(true);
      const inv = root.object.matrixWorld.clone().invert(), out = {}, m = new THREE.Matrix4();
      const pos = new THREE.Vector3(), q = new THREE.Quaternion(), sc = new THREE.Vector3();
      D.bodies[D.groups.find((g) => g.id === gid).shapes].forEach((b, k) => {
        m.multiplyMatrices(inv, nodes[gid][k].object.matrixWorld); m.decompose(pos, q, sc);
        out[b.name] = [pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w];
      });
      return out;
    },
    viewer: viewer, ready: true,
  };
})();
"""


def page(data, generator):
    """The HTML page of an animation: ``data`` (:func:`workbench.viz.animation.animate`'s JSON-able dict)
    embedded with the viewer and the player."""
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    js = viewer_js().replace("</script", "<\\/script")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
        f'<meta name="generator" content="{generator}">\n'
        f"<title>{html.escape(data['title'])}</title>\n<style>{PLAYER_CSS}</style></head>\n<body>\n"
        '<div id="meshcat-pane"></div>\n<div id="wb-legend"></div>\n'
        '<div id="wb-bar"><canvas id="wb-ticks"></canvas><button id="wb-play" type="button">Play</button>'
        '<input id="wb-scrub" type="range" aria-label="time"><span id="wb-time"></span>'
        '<label>speed <select id="wb-speed"><option value="2">2x</option><option value="1">1x (real time)</option>'
        '<option value="0.5">1/2</option><option value="0.25">1/4</option><option value="0.1">1/10</option>'
        '</select></label><span id="wb-notes"></span></div>\n'
        f'<script id="wb-animation-data" type="application/json">{blob}</script>\n'
        f"<script>{js}</script>\n<script>{PLAYER_JS}</script>\n</body></html>\n"
    )
