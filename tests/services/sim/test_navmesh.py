import itertools
import math

import numpy as np
import pytest

from tsnav.services.sim.navgraph import build_navgraph
from tsnav.services.sim.navmesh import NavGrid


def test_resolution_is_at_most_5cm(two_rooms):
    assert two_rooms.grid.spec.resolution <= 0.05
    with pytest.raises(ValueError, match="coarser"):
        NavGrid.from_model(two_rooms.model, two_rooms.data, 0, 0.1, 1.5, (0, 0, 1, 1), resolution=0.1)


def test_geodesic_in_open_floor_is_euclidean(two_rooms):
    grid = two_rooms.grid
    a, b = np.array([0.8, 0.8]), np.array([3.2, 2.2])
    assert grid.geodesic_distance(a, b) == pytest.approx(np.linalg.norm(b - a), rel=0.015)


def test_geodesic_goes_round_the_wall_through_the_door(two_rooms):
    grid = two_rooms.grid
    a, b = np.array([2.0, 0.5]), np.array([6.0, 0.5])
    # the agent's centre must pass the 0.9 m door (y 1.05..1.95) at least 0.1 m inside it
    via = np.array([4.0, 1.15])
    expected = np.linalg.norm(via - a) + np.linalg.norm(b - via)
    geo = grid.geodesic_distance(a, b)
    assert geo > 4.0 + 0.15
    assert geo == pytest.approx(expected, rel=0.03)
    path = grid.shortest_path(a, b)
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert length == pytest.approx(geo, rel=0.03)
    assert all(grid.line_of_sight(p, q) for p, q in itertools.pairwise(path))
    assert path[0] == pytest.approx(a) and path[-1] == pytest.approx(b)


def test_batched_queries_match_single_ones(two_rooms):
    grid = two_rooms.grid
    field = grid.field(np.array([6.5, 2.0]))
    pts = np.array([[1.0, 1.0], [3.3, 2.5], [5.0, 0.4], [7.5, 2.7]])
    batched = field.distance(pts)
    single = [field.distance(p[None])[0] for p in pts]
    assert batched == pytest.approx(single)
    assert batched[3] < batched[2] < batched[1] < batched[0]


def test_points_in_walls_snap_to_the_nearest_floor(two_rooms):
    grid = two_rooms.grid
    goal = np.array([6.0, 1.5])
    inside_wall = grid.geodesic_distance(np.array([4.0, 0.3]), goal)
    assert math.isfinite(inside_wall)


def test_a_goal_off_the_floor_is_refused(two_rooms):
    with pytest.raises(ValueError, match="not on the navigable floor"):
        two_rooms.grid.field(np.array([4.0, 0.5]))


def test_unreachable_pockets_are_infinite(world):
    grid = world.grid
    main = grid.largest_component()
    pockets = np.argwhere(grid.navigable & ~main)
    goal = grid.spec.centre_of(np.argwhere(main))[0]
    field = grid.field(goal)
    if len(pockets):
        assert np.isinf(field.field[pockets[:, 0], pockets[:, 1]]).all()
    assert np.isfinite(field.field[main]).all()


@pytest.fixture(scope="module")
def graph(world):
    return build_navgraph(world.house, world.grid, np.random.default_rng(4))


def test_navgraph_spacing_edges_and_connectivity(world, graph):
    grid = world.grid
    lengths = graph.lengths
    assert lengths.max() <= 3.0 + 1e-9
    pts = graph.nodes
    nearest = (np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 99).min(axis=1)
    assert (
        np.median(nearest) >= 1.0
    )  # spread out like R2R viewpoints (nodes joining stray areas may be closer)
    assert nearest.min() > 0.05
    for i, j in graph.edges:
        assert grid.line_of_sight(graph.nodes[i], graph.nodes[j])
    dist = graph.distances_from(0)
    assert np.isfinite(dist).all(), "the graph is not connected"


def test_navgraph_covers_the_floor_and_every_doorway(world, graph):
    house, grid = world.house, world.grid
    assert {int(d) for d in graph.doorway if d >= 0} == {d.id for d in house.doors}
    for door in house.doors:  # an edge passes straight through every doorway
        pair = np.flatnonzero(graph.doorway == door.id)
        assert len(pair) == 2 and any(set(e) == set(pair) for e in graph.edges.tolist())
    floor = grid.spec.centre_of(np.argwhere(grid.largest_component()))[::7]
    nearest = np.min(np.linalg.norm(floor[:, None] - graph.nodes[None], axis=2), axis=1)
    assert nearest.max() <= 3.0, "some floor is more than 3 m from every node"
    assert set(graph.rooms.tolist()) >= {r.id for r in house.rooms}
    # typical neighbours are 1-3 m apart, as R2R's viewpoints are
    assert 1.0 <= np.median(graph.lengths) <= 3.0


def test_navgraph_leaves_out_floor_walled_off_from_the_rest():
    """Generated house 5153 has a pocket of floor no door reaches; a node put there can join nothing,
    so the graph leaves it out instead of failing (its building raised before)."""
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    world = World(generate_house(5153))
    try:
        graph = build_navgraph(world.house, world.grid, np.random.default_rng([5153, 17]))
        assert np.isfinite(graph.distances_from(0)).all(), "the graph is not connected"
        main = world.grid.largest_component()
        cells = world.grid.spec.cell_of(graph.nodes)
        assert main[cells[:, 0], cells[:, 1]].all(), "a node stands off the house's main floor"
        assert len(graph.edges) > 0
        for i, j in graph.edges:
            assert world.grid.line_of_sight(graph.nodes[i], graph.nodes[j])
    finally:
        world.close()
