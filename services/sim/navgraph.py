"""The navigation graph of a house: nodes over the free floor 1–3 m apart, one in every doorway.

It plays the part of Matterport's connectivity graph in R2R: reference paths follow it, and the
waypoint predictor learns its neighbours as targets. Nodes are drawn by Poisson-disc sampling from
the seed, preferring floor with clearance; an edge joins two nodes within `max_edge` metres whose
straight segment stays on the navigable floor.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from tsnav.services.sim.navmesh import NavGrid
from tsnav.world.house import House


@dataclass
class NavGraph:
    nodes: np.ndarray  # (N, 2) xy
    rooms: np.ndarray  # (N,) room id of each node
    doorway: np.ndarray  # (N,) door id for the nodes either side of a doorway, -1 otherwise
    edges: np.ndarray  # (E, 2) node index pairs, i < j

    @property
    def lengths(self) -> np.ndarray:
        """Length in metres of each edge."""
        return np.linalg.norm(self.nodes[self.edges[:, 0]] - self.nodes[self.edges[:, 1]], axis=1)

    def adjacency(self) -> csr_matrix:
        """Symmetric sparse matrix of edge lengths, for scipy's graph routines."""
        n = len(self.nodes)
        w = self.lengths
        rows = np.concatenate([self.edges[:, 0], self.edges[:, 1]])
        cols = np.concatenate([self.edges[:, 1], self.edges[:, 0]])
        return csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n))

    def neighbours(self, i: int) -> np.ndarray:
        """Indices of the nodes that share an edge with node i."""
        mask = (self.edges[:, 0] == i) | (self.edges[:, 1] == i)
        pairs = self.edges[mask]
        return np.where(pairs[:, 0] == i, pairs[:, 1], pairs[:, 0])

    def shortest_route(self, a: int, b: int) -> list[int]:
        """Node indices from a to b along the graph's shortest route."""
        _, pred = dijkstra(self.adjacency(), indices=a, return_predecessors=True)
        if pred[b] < 0 and a != b:
            raise ValueError(f"nodes {a} and {b} are not connected")
        route = [b]
        while route[-1] != a:
            route.append(int(pred[route[-1]]))
        return route[::-1]

    def distances_from(self, a: int) -> np.ndarray:
        """Graph distance in metres from node a to every node (inf where unconnected)."""
        return dijkstra(self.adjacency(), indices=a)

    def to_dict(self) -> dict:
        """The graph as plain lists, node positions rounded to millimetres."""
        return {
            "nodes": np.round(self.nodes, 3).tolist(),
            "rooms": self.rooms.tolist(),
            "doorway": self.doorway.tolist(),
            "edges": self.edges.tolist(),
        }


def build_navgraph(
    house: House,
    grid: NavGrid,
    rng: np.random.Generator,
    spacing: float = 1.5,
    max_edge: float = 3.0,
    min_clearance: float = 0.15,
) -> NavGraph:
    """Samples nodes and links them; connects stray components through extra nodes on shortest paths."""
    spec = grid.spec
    reachable = grid.largest_component()
    nodes: list[np.ndarray] = []
    doorway: list[int] = []
    for door in house.doors:
        # a node on each side of the doorway, on its axis, so an edge passes straight through it
        normal = np.array([0.0, 1.0]) if door.axis == "x" else np.array([1.0, 0.0])
        for side in (-1.0, 1.0):
            for offset in (0.75, 0.6, 0.9, 0.45):
                p = np.array([door.x, door.y]) + side * offset * normal
                if grid.is_navigable(p) and reachable[tuple(spec.cell_of(p[None])[0])]:
                    nodes.append(p)
                    doorway.append(door.id)
                    break
    # Poisson-disc over cells with clearance, visiting the most open floor first within random order
    lattice = np.zeros_like(reachable)
    lattice[::2, ::2] = True  # a 10 cm lattice is fine enough for 1.5 m spacing, and 4x cheaper
    cand = np.argwhere(reachable & lattice & (grid.clearance >= min_clearance))
    order = rng.permutation(len(cand))
    cand = cand[order]
    clear = grid.clearance[cand[:, 0], cand[:, 1]]
    cand = cand[np.argsort(-np.minimum(clear, 0.6), kind="stable")]
    pts = spec.centre_of(cand)
    taken = np.array(nodes) if nodes else np.zeros((0, 2))
    for p in pts:
        if len(taken) and np.min(np.sum((taken - p) ** 2, axis=1)) < spacing * spacing:
            continue
        taken = np.vstack([taken, p])
        doorway.append(-1)
    nodes_arr = taken
    edges = _link(grid, nodes_arr, max_edge)
    # joining paths keep off the walls, so their corners are proper places to stand and see from
    roomy = NavGrid(grid.navigable & (grid.clearance >= min_clearance), spec)
    nodes_arr, doorway_arr, edges = _join_components(
        grid, roomy, nodes_arr, np.array(doorway), edges, max_edge
    )
    rooms = np.array([(house.room_at(x, y).id if house.room_at(x, y) else -1) for x, y in nodes_arr])
    return NavGraph(nodes_arr, rooms, doorway_arr, edges)


def _link(grid: NavGrid, nodes: np.ndarray, max_edge: float) -> np.ndarray:
    edges = []
    for i in range(len(nodes)):
        d = np.linalg.norm(nodes[i + 1 :] - nodes[i], axis=1)
        for k in np.flatnonzero(d <= max_edge):
            j = i + 1 + int(k)
            if grid.line_of_sight(nodes[i], nodes[j]):
                edges.append((i, j))
    return np.array(edges, dtype=np.int64).reshape(-1, 2)


def _join_components(grid: NavGrid, roomy: NavGrid, nodes, doorway, edges, max_edge: float):
    """Joins stray components to the main one along grid shortest paths.

    A string-pulled path's consecutive corners see each other, so the corners (split so no piece
    is longer than an edge may be) become nodes chained by edges that are free by construction.
    """
    forced: list[tuple[int, int]] = []
    for _ in range(200):
        adj = NavGraph(nodes, np.zeros(len(nodes), int), doorway, edges).adjacency()
        n_comp, labels = connected_components(adj, directed=False)
        if n_comp <= 1:
            break
        main = np.bincount(labels).argmax()
        stray, inside = np.flatnonzero(labels != main), np.flatnonzero(labels == main)
        d = np.linalg.norm(nodes[stray][:, None] - nodes[inside][None], axis=2)
        si, mi = np.unravel_index(np.argmin(d), d.shape)
        a, b = int(stray[si]), int(inside[mi])
        try:
            route = roomy.shortest_path(nodes[a], nodes[b])
        except ValueError:  # the stray node is in a tight spot: route it on the full floor
            try:
                route = grid.shortest_path(nodes[a], nodes[b])
            except ValueError:  # floor walled off from the rest (no door reaches it): no place to be
                keep = labels != labels[a]
                nodes, doorway, edges, forced = _keep_nodes(keep, nodes, doorway, edges, forced)
                continue
        path = _sparse_chain(grid, route, 0.9 * max_edge)
        chain = [a]
        for k in range(1, len(path) - 1):
            p, after = path[k], path[k + 1]
            # reuse a node close by if it links both ways, so joins keep the nodes spaced out
            d = np.linalg.norm(nodes - p, axis=1)
            reuse = [
                int(i)
                for i in np.argsort(d)[:4]
                if d[i] < 0.9
                and i != chain[-1]
                and np.linalg.norm(nodes[i] - nodes[chain[-1]]) <= max_edge
                and np.linalg.norm(nodes[i] - after) <= max_edge
                and grid.line_of_sight(nodes[chain[-1]], nodes[i])
                and grid.line_of_sight(nodes[i], after)
            ]
            if reuse:
                chain.append(reuse[0])
            else:
                nodes = np.vstack([nodes, p])
                doorway = np.concatenate([doorway, [-1]])
                chain.append(len(nodes) - 1)
        chain.append(b)
        forced += [(min(p, q), max(p, q)) for p, q in itertools.pairwise(chain) if p != q]
        edges = np.unique(np.vstack([_link(grid, nodes, max_edge), np.array(forced)]), axis=0)
    return nodes, doorway, edges


def _keep_nodes(keep: np.ndarray, nodes, doorway, edges, forced: list[tuple[int, int]]):
    """The graph without the nodes `keep` leaves out, its edges renumbered."""
    index = np.cumsum(keep) - 1
    kept = [e for e in edges.tolist() if keep[e[0]] and keep[e[1]]]
    edges = index[np.array(kept, dtype=np.int64).reshape(-1, 2)]
    forced = [(int(index[p]), int(index[q])) for p, q in forced if keep[p] and keep[q]]
    return nodes[keep], doorway[keep], edges, forced


def _sparse_chain(grid: NavGrid, path: np.ndarray, longest: float) -> np.ndarray:
    """Few points along a free path: from each, the farthest later point in sight and within reach."""
    dense = [path[0]]
    for p, q in itertools.pairwise(path):
        n = max(int(np.ceil(np.linalg.norm(q - p) / 0.1)), 1)
        dense.extend(p + (q - p) * t for t in np.linspace(0, 1, n + 1)[1:])
    out, i = [dense[0]], 0
    while i < len(dense) - 1:
        j = i + 1
        for k in range(len(dense) - 1, i, -1):
            if np.linalg.norm(dense[k] - dense[i]) <= longest and grid.line_of_sight(dense[i], dense[k]):
                j = k
                break
        out.append(dense[j])
        i = j
    return np.array(out)
