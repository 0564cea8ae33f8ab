import math

import mujoco
import numpy as np
import pytest

from tsnav.services.sim.world import Action, PoseError


def test_agent_is_the_vlnce_cylinder_with_12_cameras(world):
    m = world.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "agent")
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert m.geom_size[g][:2] == pytest.approx([0.1, 0.75])
    assert m.ncam == 12
    assert np.allclose(m.cam_pos[:, 2], 1.25)
    assert np.allclose(m.cam_fovy, 90.0)


def test_reset_refuses_walls_and_the_outside(two_rooms):
    with pytest.raises(PoseError, match="collides with a wall"):
        two_rooms.reset(4.0, 0.5, 0.0)  # on the shared wall
    with pytest.raises(PoseError, match="outside the house"):
        two_rooms.reset(-1.0, 1.0, 0.0)
    with pytest.raises(PoseError, match="collides"):
        two_rooms.reset(0.05, 1.5, 0.0)  # closer to the outer wall than the agent's radius


def test_forward_and_turns(two_rooms):
    two_rooms.reset(1.0, 1.5, 0.0)
    assert not two_rooms.step(Action.MOVE_FORWARD)
    assert two_rooms.pose.x == pytest.approx(1.25) and two_rooms.pose.y == pytest.approx(1.5)
    two_rooms.step(Action.TURN_LEFT)
    assert two_rooms.pose.heading == pytest.approx(math.radians(15))
    for _ in range(5):
        two_rooms.step(Action.TURN_LEFT)
    assert two_rooms.pose.heading == pytest.approx(math.pi / 2)
    two_rooms.step(Action.MOVE_FORWARD)
    assert (two_rooms.pose.x, two_rooms.pose.y) == pytest.approx((1.25, 1.75))
    assert len(two_rooms.trajectory) == 9  # the start plus one position per low-level action


def test_walls_stop_the_agent_at_its_radius(two_rooms):
    two_rooms.reset(1.0, 1.0, -math.pi / 2)  # facing the south wall, whose inner face is at y = 0.1
    collided = [two_rooms.step(Action.MOVE_FORWARD) for _ in range(8)]
    assert any(collided)
    assert two_rooms.pose.y == pytest.approx(0.1 + 0.1, abs=0.051)
    assert not two_rooms.collides(two_rooms.pose.x, two_rooms.pose.y)
    assert two_rooms.pose.x == pytest.approx(1.0)


def test_a_blocked_step_slides_along_the_wall(two_rooms):
    two_rooms.reset(1.0, 0.5, -math.pi / 4)  # 45 degrees into the south wall
    for _ in range(6):
        two_rooms.step(Action.MOVE_FORWARD)
    assert two_rooms.pose.y == pytest.approx(0.2, abs=0.051)
    assert two_rooms.pose.x > 1.0 + 0.6  # kept moving east along the wall
    assert all(not two_rooms.collides(x, y) for x, y in two_rooms.trajectory)


def test_stop_is_recorded(two_rooms):
    two_rooms.reset(1.0, 1.5, 0.0)
    two_rooms.step(Action.STOP)
    assert two_rooms.stopped
    assert two_rooms.trajectory[-1] == two_rooms.trajectory[0]


def test_move_to_turns_in_15_degree_steps_then_walks(two_rooms):
    two_rooms.reset(1.0, 1.5, 0.0)
    result = two_rooms.move_to(math.radians(90), 1.0)  # clockwise-positive: to the right
    assert result.steps == 6 + 4
    assert two_rooms.pose.heading == pytest.approx(math.radians(270))
    assert (two_rooms.pose.x, two_rooms.pose.y) == pytest.approx((1.0, 0.5))
    two_rooms.move_to(math.radians(-100), 0.5)  # anticlockwise 100 -> 105 in 15-degree steps
    assert two_rooms.pose.heading == pytest.approx(math.radians(15))


def test_through_the_door_into_the_next_room(two_rooms):
    two_rooms.reset(3.0, 1.5, 0.0)
    for _ in range(8):
        two_rooms.step(Action.MOVE_FORWARD)
    assert two_rooms.pose.x == pytest.approx(5.0)
    assert two_rooms.house.room_at(two_rooms.pose.x, two_rooms.pose.y).type == "kitchen"


def test_grid_agrees_with_mujoco_collisions(world):
    """A cell centre is navigable exactly when MuJoCo finds the agent free there."""
    grid = world.grid
    rng = np.random.default_rng(0)
    o = world.house.outline
    pts = np.column_stack(
        [rng.uniform(o.x0 + 0.2, o.x1 - 0.2, 1500), rng.uniform(o.y0 + 0.2, o.y1 - 0.2, 1500)]
    )
    centres = grid.spec.centre_of(grid.spec.cell_of(pts))
    disagree = [p for p in centres if grid.is_navigable(p) == world.collides(*p)]
    assert not disagree, f"{len(disagree)} cells disagree, e.g. {disagree[:3]}"
    assert 0.3 < grid.navigable.mean() < 0.9


def test_random_walk_stays_collision_free_and_on_the_floor(world):
    grid = world.grid
    start = grid.spec.centre_of(np.argwhere(grid.largest_component() & (grid.clearance > 0.4)))[0]
    world.reset(start[0], start[1], 0.0)
    rng = np.random.default_rng(3)
    for a in rng.choice([Action.MOVE_FORWARD] * 4 + [Action.TURN_LEFT, Action.TURN_RIGHT], 300):
        world.step(a)
    traj = np.array(world.trajectory)
    assert len(traj) == 301
    assert np.linalg.norm(traj[-1] - traj[0]) > 0.5
    assert all(not world.collides(x, y) for x, y in traj[::5])
    field = grid.field(start)
    assert np.isfinite(field.distance(traj)).all()
