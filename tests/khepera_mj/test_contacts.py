"""Contact events: a new touch counts once, the floor never, an overlap the pipeline missed once."""

from __future__ import annotations

from khepera_mj.contacts import ContactCounter

BOX = ((0.3, 0.0, 0.06), (0.05, 0.2, 0.06))  # its face towards the robot at x = 0.25 m


def _counter(physics, robot, root):
    return ContactCounter(robot.mjcf_model.find_all("geom"), root.find("geom", "floor"))


def test_touching_a_box_is_one_event_until_the_robot_leaves_it(build_world):
    physics, robot, root = build_world(boxes=[BOX])
    counter = _counter(physics, robot, root)
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    for _ in range(20):
        physics.step()
    assert physics.data.ncon > 0  # the wheels and casters on the floor
    assert counter.update(physics, 0.1) == 0
    robot.set_pose(physics, 0.25 - 0.07 + 0.002, 0.0, 0.0)  # the shell 2 mm into the box
    assert counter.update(physics, -0.002) == 1
    assert counter.update(physics, -0.002) == 0  # still the same touch
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    assert counter.update(physics, 0.1) == 0
    robot.set_pose(physics, 0.25 - 0.07 + 0.002, 0.05, 0.0)
    assert counter.update(physics, -0.002) == 1  # a new touch
    assert counter.events == 2
    counter.reset()
    assert counter.events == 0
    assert counter.update(physics, -0.002) == 1  # after a reset the touch is new again


def test_an_overlap_without_a_listed_contact_counts_once(build_world):
    physics, robot, root = build_world()
    counter = _counter(physics, robot, root)
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    assert counter.update(physics, -0.003) == 1
    assert counter.update(physics, -0.002) == 0  # the same overlap
    assert counter.update(physics, 0.01) == 0
    assert counter.update(physics, -0.001) == 1
    assert counter.events == 2


def test_an_event_is_at_fault_when_the_robot_moves_towards_the_contact(build_world):
    physics, robot, root = build_world(boxes=[BOX])
    counter = _counter(physics, robot, root)
    touching = (0.25 - 0.07 + 0.002, 0.0)
    robot.set_pose(physics, *touching, 0.0)
    physics.forward()
    counter.update(physics, -0.002, touching, (0.1, 0.0))  # driving into the box's face
    assert (counter.events, counter.at_fault, counter.passive) == (1, 1, 0)
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    physics.forward()
    counter.update(physics, 0.1, (0.0, 0.0), (0.0, 0.0))
    robot.set_pose(physics, *touching, 0.0)
    physics.forward()
    counter.update(physics, -0.002, touching, (0.01, 0.3))  # sliding along it, barely towards
    robot.set_pose(physics, 0.0, 0.0, 0.0)
    physics.forward()
    counter.update(physics, 0.1, (0.0, 0.0), (0.0, 0.0))
    robot.set_pose(physics, *touching, 0.0)
    physics.forward()
    counter.update(physics, -0.002, touching, (-0.1, 0.0))  # backing away when it touches
    assert (counter.events, counter.at_fault, counter.passive) == (3, 1, 2)
