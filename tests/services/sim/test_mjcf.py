"""The MJCF writer: what a world without drawn geometry still has."""


def test_a_world_drawn_with_nothing_has_the_same_navigable_grid():
    """What `tsnav dataset build` uses: the collision boxes alone give the very grid the sim navigates."""
    import numpy as np

    from tsnav.services.sim.mjcf import house_to_mjcf
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    house = generate_house(1003)
    bare = house_to_mjcf(house, drawn=False)
    assert "<mesh" not in bare and "<mesh" in house_to_mjcf(house)
    full, lean = World(house), World(house, drawn=False)
    try:
        assert lean.model.ngeom < full.model.ngeom
        assert np.array_equal(full.grid.navigable, lean.grid.navigable) and full.grid.spec == lean.grid.spec
    finally:
        full.close()
        lean.close()
