// octonav viewer: labelled octree cells, storeys, the navigation graph and routes (plotly.js, WebGL).
// Everything is drawn in the building's local (aligned) frame; query points in the URL and the route
// endpoint use input coordinates, converted with the frame recorded by `octonav process`.
"use strict";

const DATA = JSON.parse(document.getElementById("octonav-data").textContent);
const ROUTE_COLOUR = "#ff00ff";
const GRAPH_COLOUR = "#1f4fd0";
// lift the route line above the walking surface so floor cells do not hide it
const ROUTE_LIFT_M = 0.15;
const EDGE_STAIR = 1, EDGE_TRANSITION = 2, NODE_FLOOR = 0;

function decode(b64, Type) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}

// --- frame: input <-> local (rotation about z through the origin, then the shift) -----------------------
const frame = DATA.frame;
function toLocal(p) {
  const dx = p[0] - frame.origin[0], dy = p[1] - frame.origin[1];
  const c = Math.cos(-frame.rotation_rad), s = Math.sin(-frame.rotation_rad);
  return [c * dx - s * dy, s * dx + c * dy, p[2] - frame.origin[2]];
}
function toInput(p) {
  const c = Math.cos(frame.rotation_rad), s = Math.sin(frame.rotation_rad);
  return [c * p[0] - s * p[1] + frame.origin[0], s * p[0] + c * p[1] + frame.origin[1], p[2] + frame.origin[2]];
}

// --- cells per class and storey ------------------------------------------------------------------------
const classes = DATA.classes.map((cls) => {
  const xyz = decode(cls.xyz, Float32Array);
  const m = xyz.length / 3;
  return Object.assign({}, cls, {x: xyz.subarray(0, m), y: xyz.subarray(m, 2 * m), z: xyz.subarray(2 * m)});
});

const state = {
  classOn: Object.fromEntries(classes.map((c) => [c.name, c.visible])),
  storey: "all",
  graph: false,
  profile: Object.keys(DATA.profiles)[0],
  picks: [],        // local-frame points picked (start, goal)
  route: null,      // {xyz: [[x,y,z],...]} local frame
};

function storeyShown(storey) {
  return state.storey === "all" || String(storey) === state.storey;
}

function cellTraces() {
  const traces = [];
  for (const cls of classes) {
    for (const [storey, start, end] of cls.storey_ranges) {
      traces.push({
        type: "scatter3d", mode: "markers", name: `${cls.name} ${storey}`, hoverinfo: "x+y+z+name",
        x: cls.x.subarray(start, end), y: cls.y.subarray(start, end), z: cls.z.subarray(start, end),
        marker: {size: cls.marker_px, color: cls.color, symbol: "square", line: {width: 0}},
        visible: state.classOn[cls.name] && storeyShown(storey),
        meta: {kind: "cells", cls: cls.name},
      });
    }
  }
  return traces;
}

// --- the navigation graph ------------------------------------------------------------------------------
const graph = DATA.graph && (() => {
  const g = DATA.graph;
  const xyz = decode(g.xyz, Float32Array), n = xyz.length / 3;
  return {
    n: n, x: xyz.subarray(0, n), y: xyz.subarray(n, 2 * n), z: xyz.subarray(2 * n),
    clearance: decode(g.clearance_m, Float32Array), headroom: decode(g.headroom_m, Float32Array),
    kind: decode(g.node_kind, Int8Array), storey: decode(g.node_storey, Int16Array),
    src: decode(g.edge_src, Int32Array), dst: decode(g.edge_dst, Int32Array),
    ekind: decode(g.edge_kind, Int8Array),
  };
})();

function graphTrace() {
  const x = [], y = [], z = [];
  for (let e = 0; e < graph.src.length; e++) {
    const a = graph.src[e], b = graph.dst[e];
    if (!storeyShown(graph.storey[a]) && !storeyShown(graph.storey[b])) continue;
    x.push(graph.x[a], graph.x[b], null); y.push(graph.y[a], graph.y[b], null);
    z.push(graph.z[a] + 0.02, graph.z[b] + 0.02, null);
  }
  return {type: "scatter3d", mode: "lines", name: "graph", hoverinfo: "skip", x: x, y: y, z: z,
          line: {color: GRAPH_COLOUR, width: 1}};
}

// --- routing on the embedded graph (standalone page): route.js, on the server's usable edges ------------
function distance(a, b) {
  return Math.hypot(graph.x[a] - graph.x[b], graph.y[a] - graph.y[b], graph.z[a] - graph.z[b]);
}

const adjacencies = {};
function routeOnEmbeddedGraph(fromLocal, toLocal, profileName) {
  const profile = DATA.profiles[profileName];
  if (!graph) return Promise.resolve({reason: "this page has no navigation graph"});
  if (!adjacencies[profileName]) {
    const u = DATA.graph.usable[profileName];
    adjacencies[profileName] = usableAdjacency(graph.n, {
      allowed: decode(u.allowed, Uint8Array), src: decode(u.edge_src, Int32Array),
      dst: decode(u.edge_dst, Int32Array), length: decode(u.edge_length_m, Float32Array),
    });
  }
  const adjacency = adjacencies[profileName];
  const a = snapNode(fromLocal, adjacency, graph), b = snapNode(toLocal, adjacency, graph);
  if (a < 0 || b < 0) return Promise.resolve({reason: `no walkable space for a ${profileName} near the ${a < 0 ? "start" : "goal"}`});
  const found = aStar(a, b, adjacency, graph);
  if (!found) return Promise.resolve({reason: `start and goal are not connected for a ${profileName}`});
  const path = found.path;
  let length = 0, time = 0, stairs = false;
  const storeys = [];
  for (let i = 0; i < path.length; i++) {
    const v = path[i];
    if (graph.kind[v] === NODE_FLOOR && storeys[storeys.length - 1] !== graph.storey[v]) storeys.push(graph.storey[v]);
    if (i === 0) continue;
    const d = distance(path[i - 1], v), onStair = graph.kind[v] !== NODE_FLOOR || graph.kind[path[i - 1]] !== NODE_FLOOR;
    stairs = stairs || onStair;
    length += d; time += d / (onStair ? profile.stair_speed_mps : profile.walking_speed_mps);
  }
  return Promise.resolve({
    xyz: path.map((v) => [graph.x[v], graph.y[v], graph.z[v]]),
    length_m: length, walking_time_s: time, storeys: storeys, uses_stairs: stairs,
  });
}

// --- routing through the service (served page) ---------------------------------------------------------
function routeThroughService(fromLocal, toLocal, profileName) {
  const fmt = (p) => toInput(p).map((v) => v.toFixed(3)).join(",");
  const query = new URLSearchParams({from: fmt(fromLocal), to: fmt(toLocal), profile: profileName});
  if (DATA.token) query.set("token", DATA.token);
  return fetch(`${DATA.route_url}?${query}`).then((response) => response.json()).then((body) => {
    if (body.error) return {reason: body.error.message};
    if (!body.geometry) return {reason: body.properties.reason};
    return Object.assign({}, body.properties, {xyz: body.geometry.coordinates.map(toLocal)});
  }).catch((error) => ({reason: `route request failed: ${error}`}));
}

// --- drawing ---------------------------------------------------------------------------------------------
const plotDiv = document.getElementById("plot");
const layout = {
  margin: {l: 0, r: 0, t: 0, b: 0}, showlegend: false, uirevision: "keep", paper_bgcolor: "#ffffff",
  scene: {aspectmode: "data", camera: {eye: {x: -0.6, y: -1.05, z: 2.1}},
          xaxis: {title: {text: "x (m)"}}, yaxis: {title: {text: "y (m)"}}, zaxis: {title: {text: "z (m)"}}},
};

function routeTraces() {
  const traces = [];
  if (state.route) {
    const r = state.route.xyz;
    traces.push({type: "scatter3d", mode: "lines", name: "route", hoverinfo: "skip",
                 x: r.map((p) => p[0]), y: r.map((p) => p[1]), z: r.map((p) => p[2] + ROUTE_LIFT_M),
                 line: {color: ROUTE_COLOUR, width: 10}});
  }
  if (state.picks.length) {
    traces.push({type: "scatter3d", mode: "markers", name: "picked", hoverinfo: "skip",
                 x: state.picks.map((p) => p[0]), y: state.picks.map((p) => p[1]),
                 z: state.picks.map((p) => p[2] + ROUTE_LIFT_M),
                 marker: {size: 9, color: ROUTE_COLOUR, symbol: "diamond", line: {width: 1, color: "#000"}}});
  }
  return traces;
}

function draw() {
  const traces = cellTraces();
  if (state.graph && graph) traces.push(graphTrace());
  return Plotly.react(plotDiv, traces.concat(routeTraces()), layout, {displaylogo: false, responsive: true});
}

function showRoute(result) {
  const info = document.getElementById("route-info");
  if (result.reason) {
    state.route = null;
    info.dataset.route = "none";
    info.textContent = `no route: ${result.reason}`;
    document.body.dataset.route = "none";
    return draw();
  }
  state.route = result;
  info.textContent = `${result.length_m.toFixed(1)} m, about ${Math.round(result.walking_time_s)} s\n`
    + `storeys ${result.storeys.join(" > ")}${result.uses_stairs ? ", uses stairs" : ""}`;
  return draw().then(() => {
    info.dataset.route = "drawn";
    info.dataset.lengthM = result.length_m.toFixed(2);
    info.dataset.vertices = String(result.xyz.length);
    document.body.dataset.route = "drawn";
  });
}

function route() {
  const [a, b] = state.picks;
  const find = DATA.route_url ? routeThroughService : routeOnEmbeddedGraph;
  document.getElementById("route-info").textContent = "routing...";
  return find(a, b, state.profile).then(showRoute);
}

// --- controls ----------------------------------------------------------------------------------------------
function buildControls() {
  const box = document.getElementById("classes");
  for (const cls of classes) {
    const label = document.createElement("label");
    label.innerHTML = `<input type="checkbox"><span class="swatch" style="background:${cls.color}"></span>`
      + `${cls.name} <span class="hint">(${cls.cell_count} cells of ${Math.round(cls.cell_m * 100)} cm)</span>`;
    const input = label.querySelector("input");
    input.checked = state.classOn[cls.name];
    input.dataset.cls = cls.name;
    input.addEventListener("change", () => { state.classOn[cls.name] = input.checked; draw(); });
    box.appendChild(label);
  }
  const storeySelect = document.getElementById("storey");
  for (const s of DATA.storeys) {
    const option = document.createElement("option");
    option.value = String(s.number);
    option.textContent = `storey ${s.number} (floor z ${s.floor_z.toFixed(2)} m)`;
    storeySelect.appendChild(option);
  }
  storeySelect.value = state.storey;
  storeySelect.addEventListener("change", () => { state.storey = storeySelect.value; draw(); });
  const graphBox = document.getElementById("graph");
  graphBox.disabled = !graph;
  graphBox.checked = state.graph;
  graphBox.addEventListener("change", () => { state.graph = graphBox.checked; draw(); });
  const profileSelect = document.getElementById("profile");
  for (const name of Object.keys(DATA.profiles)) profileSelect.add(new Option(name, name));
  profileSelect.value = state.profile;
  profileSelect.addEventListener("change", () => {
    state.profile = profileSelect.value;
    if (state.picks.length === 2) route();
  });
  document.getElementById("clear-route").addEventListener("click", () => {
    state.picks = []; state.route = null;
    const info = document.getElementById("route-info");
    info.textContent = ""; info.dataset.route = "empty"; delete document.body.dataset.route;
    draw();
  });
  if (DATA.plots.length) document.getElementById("plots-title").hidden = false;
  for (const plot of DATA.plots) {
    const link = document.createElement("a");
    link.href = plot.href; link.textContent = plot.name; link.target = "_blank";
    document.getElementById("plots").appendChild(link);
  }
}

// #from=x,y,z&to=x,y,z&profile=person&storey=1&classes=floor,stair&graph=1 (points in input coordinates)
function readHash() {
  const params = new URLSearchParams(window.location.hash.slice(1));
  const point = (text) => {
    const v = (text || "").split(",").map(Number);
    return v.length === 3 && v.every(Number.isFinite) ? toLocal(v) : null;
  };
  if (params.has("profile") && DATA.profiles[params.get("profile")]) state.profile = params.get("profile");
  if (params.has("storey")) state.storey = params.get("storey");
  if (params.has("classes")) {
    const on = new Set(params.get("classes").split(","));
    for (const name of Object.keys(state.classOn)) state.classOn[name] = on.has(name);
  }
  if (params.has("graph")) state.graph = params.get("graph") === "1";
  const a = point(params.get("from")), b = point(params.get("to"));
  return a && b ? [a, b] : null;
}

const fromHash = readHash();
buildControls();
draw().then(() => {
  plotDiv.on("plotly_click", (event) => {
    const p = event.points && event.points[0];
    if (!p || p.data.meta === undefined) return;
    state.picks = state.picks.length === 2 ? [] : state.picks;
    state.picks.push([p.x, p.y, p.z]);
    if (state.picks.length === 2) route(); else draw();
  });
  if (fromHash) { state.picks = fromHash; route(); }
});
