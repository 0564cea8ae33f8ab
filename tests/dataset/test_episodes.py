"""The shipped benchmark splits: sizes, disjoint houses, distances, paths, and reproducibility."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from tsnav.dataset.build import SPLIT_SPECS, build_split
from tsnav.dataset.episodes import (
    GENERATED_SPLITS,
    SPLITS,
    dataset_id,
    encode_split,
    find_episode,
    load_split,
)
from tsnav.dataset.speaker import SEEN_FAMILIES, UNSEEN_FAMILIES
from tsnav.kernel.errors import UserError
from tsnav.services.sim.navgraph import build_navgraph
from tsnav.services.sim.world import World
from tsnav.world.generator import GENERATOR_VERSION, generate_house


@pytest.fixture(scope="module")
def splits():
    return {s: load_split(s) for s in SPLITS}


def test_split_sizes(splits):
    assert {s: len(v) for s, v in splits.items()} == {
        "train": 600,
        "val_seen": 100,
        "val_unseen": 100,
        "test": 100,
        "rxr_val_seen": 60,
        "rxr_val_unseen": 100,
        "dev_unseen": 100,
        "human_dev": 60,
        "reworded_dev": 100,
    }
    assert len({e.scene for e in splits["val_unseen"]}) == 10
    ids = [e.episode_id for s in splits.values() for e in s]
    assert len(ids) == len(set(ids))


def test_houses_are_disjoint_where_they_must_be(splits):
    houses = {s: {e.scene for e in v} for s, v in splits.items()}
    assert not houses["train"] & houses["val_unseen"]
    assert not houses["train"] & houses["test"]
    assert not houses["val_unseen"] & houses["test"]
    generated = houses["train"] | houses["val_unseen"] | houses["test"]
    assert len(houses["dev_unseen"]) == 10 and not houses["dev_unseen"] & generated
    assert houses["val_seen"] <= houses["train"] and houses["rxr_val_seen"] <= houses["train"]
    train_pairs = {(e.scene, e.route[0], e.route[-1]) for e in splits["train"]}
    assert not train_pairs & {(e.scene, e.route[0], e.route[-1]) for e in splits["val_seen"]}


def test_distances_are_r2r_like(splits):
    for s in ("train", "val_seen", "val_unseen", "test", "dev_unseen"):
        d = np.array([e.geodesic_distance for e in splits[s]])
        assert d.min() >= 5.0 and d.max() <= 20.0
        assert 8.5 <= d.mean() <= 11.0, (s, d.mean())
    rxr = np.array([e.geodesic_distance for e in splits["rxr_val_unseen"]])
    assert rxr.min() >= 8.0 and rxr.mean() > np.mean([e.geodesic_distance for e in splits["val_unseen"]])


def test_instructions_and_families(splits):
    assert {e.family for e in splits["test"]} <= set(UNSEEN_FAMILIES)
    for s in ("train", "val_seen", "val_unseen", "rxr_val_seen", "rxr_val_unseen", "dev_unseen"):
        assert {e.family for e in splits[s]} <= set(SEEN_FAMILIES)
    r2r = np.mean([len(e.instruction.split()) for e in splits["val_unseen"]])
    rxr = np.mean([len(e.instruction.split()) for e in splits["rxr_val_unseen"]])
    assert rxr > 2 * r2r
    assert all(e.style == "rxr" for e in splits["rxr_val_unseen"] + splits["rxr_val_seen"])


def test_reference_paths_are_dense_and_follow_the_graph(splits):
    for e in splits["val_unseen"][:30]:
        path = np.array(e.reference_path)
        gaps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert gaps.max() <= 0.3 and gaps.min() >= 0.1
        assert np.allclose(path[0], e.start_position, atol=1e-3)
        assert np.allclose(path[-1], e.goal_position, atol=1e-3)
        assert gaps.sum() >= e.geodesic_distance - 1e-6  # the graph route is never shorter than the geodesic


def test_episodes_stand_on_the_navigable_floor(splits):
    for scene in (2000, 2004):
        house = generate_house(scene)
        world = World(house)
        graph = build_navgraph(house, world.grid, np.random.default_rng([scene, 17]))
        in_scene = [e for e in splits["val_unseen"] if e.scene == scene]
        assert in_scene, scene
        for e in in_scene:
            assert world.grid.is_navigable(np.array(e.start_position))
            world.reset(*e.start_position, e.start_heading)  # MuJoCo agrees: no collision
            assert world.grid.geodesic_distance(e.start_position, e.goal_position) == pytest.approx(
                e.geodesic_distance, abs=1e-3
            )
            on_nodes = [p for p in e.reference_path if np.min(np.linalg.norm(graph.nodes - p, axis=1)) < 2e-3]
            assert np.allclose(graph.nodes[list(e.route)], on_nodes, atol=2e-3)
        world.close()


def test_rebuilding_a_split_is_byte_identical():
    from tsnav.dataset.episodes import split_path

    rebuilt = encode_split("val_unseen", build_split("val_unseen"), GENERATOR_VERSION)
    assert rebuilt == split_path("val_unseen").read_bytes()
    assert dataset_id("val_unseen").startswith("tsnav-r2r-1.0/val_unseen@")


def test_split_specs_cover_the_generated_splits():
    assert set(SPLIT_SPECS) == set(GENERATED_SPLITS)


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(UserError, match="unknown split"):
        load_split("val_nope")
    with pytest.raises(UserError, match="missing"):
        load_split("val_unseen", root=tmp_path)
    (tmp_path / "val_unseen.json.gz").write_bytes(gzip.compress(b"{oops"))
    with pytest.raises(UserError, match="malformed"):
        load_split("val_unseen", root=tmp_path)
    with pytest.raises(UserError, match="SPLIT:ID"):
        find_episode("val_unseen")
    assert find_episode("val_unseen:3").episode_id == "val_unseen_0003"
    assert find_episode("val_unseen:val_unseen_0007").episode_id == "val_unseen_0007"
    with pytest.raises(UserError, match="no episode"):
        find_episode("val_unseen:9999")
