// octonav viewer: routing on the embedded graph (standalone page), with the server's profile filter.
// The page carries, per built-in profile, the nodes and edges the router's filter lets that actor use
// (app.routing.profile_graph.profile_filter, corner edges included), so the page only searches them: A* on
// the edge lengths with the straight-line distance as heuristic (edge lengths are 3-D centre distances, so
// it never overestimates). Runs in the browser and, for the tests, in node.
"use strict";

// CSR adjacency of the usable edges: {allowed, start, neighbour, weight}
function usableAdjacency(n, usable) {
  const degree = new Int32Array(n + 1);
  for (let e = 0; e < usable.src.length; e++) { degree[usable.src[e] + 1]++; degree[usable.dst[e] + 1]++; }
  for (let i = 0; i < n; i++) degree[i + 1] += degree[i];
  const fill = degree.slice(0, n), neighbour = new Int32Array(degree[n]), weight = new Float64Array(degree[n]);
  for (let e = 0; e < usable.src.length; e++) {
    const a = usable.src[e], b = usable.dst[e], w = usable.length[e];
    neighbour[fill[a]] = b; weight[fill[a]++] = w;
    neighbour[fill[b]] = a; weight[fill[b]++] = w;
  }
  return {allowed: usable.allowed, start: degree, neighbour: neighbour, weight: weight};
}

function straight(xyz, a, b) {
  return Math.hypot(xyz.x[a] - xyz.x[b], xyz.y[a] - xyz.y[b], xyz.z[a] - xyz.z[b]);
}

// the allowed node nearest in plan to p whose surface lies at most 2.5 m below / 0.3 m above p
function snapNode(p, adjacency, xyz) {
  let best = -1, bestD = Infinity;
  for (let i = 0; i < adjacency.allowed.length; i++) {
    const dz = p[2] - xyz.z[i];
    if (!adjacency.allowed[i] || dz > 2.5 || dz < -0.3) continue;
    const d = Math.hypot(xyz.x[i] - p[0], xyz.y[i] - p[1]) + 0.01 * Math.abs(dz);
    if (d < bestD) { bestD = d; best = i; }
  }
  return best;
}

// shortest path from node `from` to node `to` as {path: [nodes], length_m}, or null when not connected
function aStar(from, to, adjacency, xyz) {
  const n = adjacency.allowed.length, g = new Float64Array(n).fill(Infinity), prev = new Int32Array(n).fill(-1);
  const heap = [[straight(xyz, from, to), from]];
  g[from] = 0;
  const push = (item) => {
    heap.push(item);
    for (let i = heap.length - 1; i > 0;) {
      const up = (i - 1) >> 1;
      if (heap[up][0] <= heap[i][0]) break;
      [heap[up], heap[i]] = [heap[i], heap[up]]; i = up;
    }
  };
  const pop = () => {
    const top = heap[0], last = heap.pop();
    if (heap.length) {
      heap[0] = last;
      for (let i = 0; ;) {
        const l = 2 * i + 1, r = l + 1;
        let m = i;
        if (l < heap.length && heap[l][0] < heap[m][0]) m = l;
        if (r < heap.length && heap[r][0] < heap[m][0]) m = r;
        if (m === i) break;
        [heap[m], heap[i]] = [heap[i], heap[m]]; i = m;
      }
    }
    return top;
  };
  const closed = new Uint8Array(n);
  while (heap.length) {
    const [, u] = pop();
    if (closed[u]) continue;
    if (u === to) break;
    closed[u] = 1;
    for (let k = adjacency.start[u]; k < adjacency.start[u + 1]; k++) {
      const v = adjacency.neighbour[k], cost = g[u] + adjacency.weight[k];
      if (cost < g[v]) { g[v] = cost; prev[v] = u; push([cost + straight(xyz, v, to), v]); }
    }
  }
  if (!isFinite(g[to])) return null;
  const path = [];
  for (let v = to; v !== -1; v = prev[v]) path.push(v);
  return {path: path.reverse(), length_m: g[to]};
}

if (typeof module !== "undefined") module.exports = {usableAdjacency, snapNode, aStar};
