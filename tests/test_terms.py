"""Every term's Jacobian against finite differences, at the place knot of a held mug-like object."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from kpamctl.geometry.bodies import bodies_from_pieces
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.geometry.scene_bodies import scene_bodies
from kpamctl.plan.held import HeldKnot
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.model import TermSpec
from kpamctl.spec.validate import load_task
from kpamctl.terms import TERM_TYPES
from kpamctl.transforms import make_transform
from tests.conftest import REPO

H = 1e-6

TERMS = [
    ("constraint", {"type": "point_to_point", "keypoint": "bottom_center", "target": "container.floor_center", "tolerance": 0.01}),
    ("constraint", {"type": "point_to_point", "keypoint": "bottom_center", "target": [0.5, 0.3, 0.02], "tolerance": [0.01, 0.02, 0.005]}),
    ("cost", {"type": "point_to_point", "keypoint": "handle_center", "target": "container.center", "offset": [0.02, 0, 0], "weight": 2.0}),
    ("constraint", {"type": "point_to_plane", "keypoint": "handle_center", "target": "container.center", "plane_normal": [0, 1, 0], "tolerance": 0.01}),
    ("constraint", {"type": "point_to_plane", "keypoint": "bottom_center", "target": [0, 0, 0.15], "plane_normal": [0, 0, 1], "tolerance": 0.001, "side": "above"}),
    ("constraint", {"type": "point_to_plane", "keypoint": "top_center", "target": [0, 0, 0.4], "plane_normal": [0, 0, 1], "tolerance": 0.001, "side": "below"}),
    ("cost", {"type": "point_to_plane", "keypoint": "top_center", "target": [0.5, 0.3, 0.1], "plane_normal": [1, 1, 0], "weight": 1.0}),
    ("constraint", {"type": "keypoint_axis_alignment", "from": "bottom_center", "to": "top_center", "target_axis": [0, 0, 1], "tolerance_deg": 5}),
    ("cost", {"type": "keypoint_axis_alignment", "from": "bottom_center", "to": "handle_center", "target_axis": [1, 0, 0], "weight": 3.0}),
    ("constraint", {"type": "axis_alignment", "axis": [0, 0, 1], "target_axis": [0, 0, 1], "tolerance_deg": 10}),
    ("cost", {"type": "axis_alignment", "axis": [1, 0, 0], "frame": "gripper", "target_axis": [0, 1, 0], "weight": 1.0}),
    ("constraint", {"type": "containment", "container": "container", "margin": 0.005}),
    ("constraint", {"type": "clearance", "between": ["object", "container"], "min_distance": 0.01}),
    ("cost", {"type": "clearance", "min_distance": 0.2, "weight": 1.0}),
    ("constraint", {"type": "support", "plane": "container.floor_center", "tolerance": 0.01}),
    ("cost", {"type": "support", "plane": "table.top_center", "weight": 1.0}),
]


@pytest.fixture(scope="module")
def setup():
    task = load_task(REPO / "specs" / "mug_in_box.yaml")
    robot = RobotModel.builtin("iiwa14_wsg50")
    world = CollisionWorld(robot, scene_bodies(task))
    # a mug-like object on the table at perception time (object frame = world then)
    base = np.array([0.6, -0.1, 0.0])
    ring = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    body = np.vstack([np.c_[0.04 * np.cos(ring), 0.04 * np.sin(ring), np.zeros(10)], np.c_[0.045 * np.cos(ring), 0.045 * np.sin(ring), np.full(10, 0.1)]]) + base
    handle = ConvexPiece.from_box(base + [0.04, -0.005, 0.03], base + [0.075, 0.005, 0.08], name="handle")
    pieces = [ConvexPiece(body, name="body"), handle]
    keypoints = {"bottom_center": base.copy(), "top_center": base + [0, 0, 0.1], "handle_center": base + [0.06, 0, 0.055]}
    hull = np.vstack([p.hull_vertices for p in pieces])
    # grasp: gripper pointing down at the rim; T_ee_object = inv(T_world_ee at grasp)
    T_grasp = make_transform(np.diag([1.0, -1.0, -1.0]), base + [-0.04, 0, 0.09])
    T_ee_object = np.linalg.inv(T_grasp)
    obj = ObjectState(tuple(bodies_from_pieces(pieces, "object")), T_ee_object=T_ee_object, hand_contact=True)
    place = solve_ik(robot, make_transform(np.diag([1.0, -1.0, -1.0]), [0.55, 0.35, 0.2]), task.start_q)
    return task, robot, world, obj, keypoints, hull, T_ee_object, place.q


def _knot(setup, q):
    task, robot, world, obj, keypoints, hull, T_ee_object, _ = setup
    kin = robot.kinematics()
    kin.update(q)
    return HeldKnot(kin, task, T_ee_object, keypoints, hull, world, obj, margin=0.3)


@pytest.mark.parametrize("role, params", TERMS, ids=[f"{r}-{p['type']}-{i}" for i, (r, p) in enumerate(TERMS)])
def test_term_jacobian_matches_finite_differences(setup, role, params):
    task, robot, *_, q_place = setup
    term = TERM_TYPES[params["type"]](TermSpec(params["type"], role, params, "$.test"), task)
    rng = np.random.default_rng(zlib.crc32(str(params).encode()))  # the same perturbation every run (hash() is salted)
    for q in (q_place, q_place + rng.normal(scale=0.05, size=robot.nq)):
        rows = term.evaluate(_knot(setup, q))
        assert rows.kind == ("cost" if role == "cost" else "ineq")
        assert rows.jac.shape == (len(rows.values), robot.nq) and len(rows.values) > 0
        fd = np.zeros_like(rows.jac)
        for i in range(robot.nq):
            e = np.zeros(robot.nq)
            e[i] = H
            plus, minus = term.evaluate(_knot(setup, q + e)).values, term.evaluate(_knot(setup, q - e)).values
            assert plus.shape == rows.values.shape, "active set changed under a tiny step"
            fd[:, i] = (plus - minus) / (2 * H)
        np.testing.assert_allclose(rows.jac, fd, atol=5e-5)


@pytest.mark.parametrize("params, shrink", [
    # a plane bound: the band loses the keypoint's expected error (m)
    ({"type": "point_to_plane", "keypoint": "bottom_center", "target": [0, 0, 0.15], "plane_normal": [0, 0, 1], "tolerance": 0.01, "side": "above"},
     lambda errors, kp: errors["bottom_center"]),
    # an axis: the cone loses atan((e_from + e_to) / length) — seen in the cosine row, cos(tol) - a.t
    ({"type": "keypoint_axis_alignment", "from": "bottom_center", "to": "top_center", "target_axis": [0, 0, 1], "tolerance_deg": 20},
     None),
])
def test_constraints_keep_the_keypoints_expected_errors_in_reserve(setup, params, shrink):
    task, robot, world, obj, keypoints, hull, T_ee_object, q = setup
    term = TERM_TYPES[params["type"]](TermSpec(params["type"], "constraint", params, "$.test"), task)
    kin = robot.kinematics()
    kin.update(q)
    errors = {"bottom_center": 0.003, "top_center": 0.002}
    plain = term.evaluate(HeldKnot(kin, task, T_ee_object, keypoints, hull, world, obj, margin=0.3))
    held = term.evaluate(HeldKnot(kin, task, T_ee_object, keypoints, hull, world, obj, margin=0.3, keypoint_errors=errors))
    if shrink is not None:
        np.testing.assert_allclose(held.values - plain.values, shrink(errors, keypoints), atol=1e-12)
    else:
        tol = np.radians(20.0)
        reserve = np.arctan2(0.005, 0.1)  # the keypoints are 0.1 m apart
        np.testing.assert_allclose(held.values[-1] - plain.values[-1], np.cos(tol - reserve) - np.cos(tol), atol=1e-12)
        assert held.values[0] > plain.values[0]  # the square rows shrink too
    # a huge error still leaves a fifth of the tolerance
    huge = term.evaluate(HeldKnot(kin, task, T_ee_object, keypoints, hull, world, obj, margin=0.3,
                                  keypoint_errors={"bottom_center": 1.0, "top_center": 1.0}))
    if shrink is not None:
        np.testing.assert_allclose(huge.values - plain.values, 0.8 * 0.01, atol=1e-12)
    else:
        np.testing.assert_allclose(huge.values[-1] - plain.values[-1], np.cos(0.2 * tol) - np.cos(tol), atol=1e-12)
