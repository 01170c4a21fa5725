"""The rest LP (reproduce/stocs/rest.py): can a pose be held at rest by its contacts?"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from contactbench.planners.stocs import GRAVITY
from contactbench.planners.stocs.problem import ManipulatorContact
from contactbench.reproduce.stocs import load_tasks
from contactbench.reproduce.stocs.rest import cone_edges, rest_residual


@pytest.fixture
def peg():
    return next(t for t in load_tasks() if t.name == "tilted_hole_peg_insert").to_problem()


def _top_push(problem):
    """The peg's former contact: two points on its top face pushing along its axis."""
    return dataclasses.replace(problem, contact=ManipulatorContact(
        points=np.array([[0.008, 0.0, 0.08], [-0.008, 0.0, 0.08]]),
        normals=np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])))


def test_cone_edges_planar_and_3d():
    e = cone_edges(np.array([0.0, 0.0, 2.0]), 0.5, planar=True)
    np.testing.assert_allclose(e, [[0.5, 0.0, 1.0], [-0.5, 0.0, 1.0]])
    e3 = cone_edges(np.array([0.0, 0.0, 1.0]), 0.5, planar=False, k=4)
    np.testing.assert_allclose(e3[:, 2], 1.0)
    np.testing.assert_allclose(np.linalg.norm(e3[:, :2], axis=1), 0.5)


def test_the_pinched_peg_is_held_at_rest_by_the_fingers_alone(peg):
    for pose in (peg.start, peg.goal):
        res, gap = rest_residual(peg, peg.se3(pose), ground=0)
        assert res == pytest.approx(0.0, abs=1e-9) and gap == 0.0


def test_a_push_on_the_top_face_cannot_hold_the_peg_at_rest(peg):
    push = _top_push(peg)
    mg = peg.mass * GRAVITY
    for pose in (push.start, push.goal):
        res, _ = rest_residual(push, push.se3(pose), ground=0)
        # The push's cone (45 deg about the axis, which points 60 deg below the
        # horizontal) has no upward direction: gravity is left unbalanced.
        assert res > 0.5 * mg
    # At the goal, 1 mm off the lower wall, the wall's own points do not hold it either:
    # friction on one wall holds up to atan(0.5) = 26.6 deg of incline, the slot is at 60.
    res, gap = rest_residual(push, push.se3(push.goal), ground=20)
    assert gap == pytest.approx(1e-3, abs=1e-4)
    assert res > 0.5 * mg


def test_friction_holds_a_wall_contact_below_its_angle_and_not_above(peg):
    """On the lower wall alone (incline 60 deg), friction holds only with mu >= tan 60."""
    push = _top_push(peg)
    no_push = dataclasses.replace(push, mu_mnp=0.0, contact=ManipulatorContact(
        points=np.array([[0.0, 0.0, 0.08]]), normals=np.array([[0.0, 0.0, -1.0]])))
    # The goal moved 0.5 mm across the slot onto the lower wall, (-cos 30, -sin 30) in x-z:
    # its 40 nearest points are on that wall, 0.5 mm off (the other wall is 1.5 mm off),
    # spanning the point below the centre of mass.
    goal = no_push.se3(no_push.goal + 0.5e-3 * np.array([-math.cos(math.pi / 6),
                                                         -math.sin(math.pi / 6), 0.0]))
    _, gap = rest_residual(no_push, goal, ground=40)
    assert gap < 0.6e-3
    t = math.tan(math.radians(60))
    above = dataclasses.replace(no_push, mu_env=1.05 * t)
    below = dataclasses.replace(no_push, mu_env=0.95 * t)
    assert rest_residual(above, goal, ground=40)[0] == pytest.approx(0.0, abs=1e-9)
    assert rest_residual(below, goal, ground=40)[0] > 1e-3


def test_ground_must_not_be_negative(peg):
    with pytest.raises(ValueError, match="ground must be >= 0"):
        rest_residual(peg, peg.se3(peg.start), ground=-1)
