"""Signed-distance engine: Jacobian rows against finite differences, known answers, swept checks."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from kpamctl.errors import GeometryError, InputError
from kpamctl.geometry.bodies import bodies_from_pieces, make_body
from kpamctl.geometry.convex import ConvexPiece
from kpamctl.geometry.distance import CollisionWorld, ObjectState
from kpamctl.geometry.scene_bodies import scene_bodies
from kpamctl.robot.ik import solve_ik
from kpamctl.robot.model import RobotModel
from kpamctl.spec.validate import load_task
from kpamctl.transforms import make_transform, rotation_rpy
from tests.conftest import REPO

H = 1e-5  # rad: central differences; Coal's GJK runs at 1e-9 m tolerance


@pytest.fixture(scope="module")
def robot():
    return RobotModel.builtin("iiwa14_wsg50")


@pytest.fixture(scope="module")
def world(robot):
    return CollisionWorld(robot, scene_bodies(load_task(REPO / "specs" / "mug_in_box.yaml")))


def _object_bodies(rng):
    """A mug-sized object: a box body, a cylinder-ish hull and a random convex handle (object frame)."""
    pts = rng.normal(size=(30, 3)) * [0.01, 0.03, 0.02] + [0.06, 0.0, 0.05]
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.c_[0.04 * np.cos(angles), 0.04 * np.sin(angles)]
    body = np.vstack([np.c_[ring, np.zeros(12)], np.c_[ring, np.full(12, 0.1)]])
    pieces = [ConvexPiece.from_box([-0.03, -0.03, 0.0], [0.03, 0.03, 0.02], name="foot"), ConvexPiece(body, name="body"), ConvexPiece(pts, name="handle")]
    return tuple(bodies_from_pieces(pieces, "object"))


def _random_q(robot, rng):
    return rng.uniform(robot.lower * 0.8, robot.upper * 0.8)


def _rows(world, robot, q, obj=None, margin=0.4):
    kin = robot.kinematics()
    kin.update(q)
    return {(r.a, r.b): r for r in world.query(kin, obj, margin=margin)}


def _fd_check(world, robot, q, obj, pick):
    rows = _rows(world, robot, q, obj)
    chosen = [r for r in rows.values() if pick(r)]
    for r in chosen:
        fd = np.zeros(robot.nq)
        for i in range(robot.nq):
            e = np.zeros(robot.nq)
            e[i] = H
            m = r.distance + 0.01
            plus = _rows(world, robot, q + e, obj, m)[(r.a, r.b)].distance
            minus = _rows(world, robot, q - e, obj, m)[(r.a, r.b)].distance
            fd[i] = (plus - minus) / (2 * H)
        np.testing.assert_allclose(r.jac, fd, atol=2e-4, err_msg=f"{r.a} vs {r.b} at d={r.distance:.4f}")
    return len(chosen)


def test_robot_env_jacobian_rows_match_finite_differences(world, robot):
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(3):
        q = _random_q(robot, rng)
        checked += _fd_check(world, robot, q, None, lambda r: r.a.startswith("robot/") and not r.b.startswith("robot/"))
    assert checked >= 10


def test_self_collision_jacobian_rows_match_finite_differences(world, robot):
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(3):
        checked += _fd_check(world, robot, _random_q(robot, rng), None, lambda r: r.b.startswith("robot/") and r.distance < 0.2)
    assert checked >= 5


def test_object_env_and_robot_object_jacobian_rows_match_finite_differences(world, robot):
    rng = np.random.default_rng(3)
    bodies = _object_bodies(rng)
    checked = 0
    for k in range(3):
        T_ee_object = make_transform(rotation_rpy(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.05, 0.05, 3) + [0, 0, 0.08])
        obj = ObjectState(bodies, T_ee_object=T_ee_object, hand_contact=True)
        checked += _fd_check(world, robot, _random_q(robot, rng), obj, lambda r: "object/" in r.a or "object/" in r.b)
    assert checked >= 10


def test_swept_jacobian_rows_match_finite_differences(world, robot):
    rng = np.random.default_rng(4)
    bodies = _object_bodies(rng)

    def swept(q0, q1, obj, margin=1.0):
        k0, k1 = robot.kinematics(), robot.kinematics()
        k0.update(q0)
        k1.update(q1)
        return {(r.a, r.b): r for r in world.query_swept(k0, k1, obj, margin=margin)}

    checked = 0
    for _ in range(4):
        q0 = _random_q(robot, rng)
        q1 = q0 + rng.uniform(-0.25, 0.25, robot.nq)
        T_ee_object = make_transform(rotation_rpy(rng.uniform(-np.pi, np.pi, 3)), [0.0, 0.0, 0.08])
        obj = ObjectState(bodies, T_ee_object=T_ee_object, hand_contact=True)
        for key, r in list(swept(q0, q1, obj, 0.25).items())[:6]:
            fd0, fd1 = np.zeros(robot.nq), np.zeros(robot.nq)
            for i in range(robot.nq):
                e = np.zeros(robot.nq)
                e[i] = H
                m = r.distance + 0.01
                fd0[i] = (swept(q0 + e, q1, obj, m)[key].distance - swept(q0 - e, q1, obj, m)[key].distance) / (2 * H)
                fd1[i] = (swept(q0, q1 + e, obj, m)[key].distance - swept(q0, q1 - e, obj, m)[key].distance) / (2 * H)
            np.testing.assert_allclose(r.jac0, fd0, atol=2e-3, err_msg=f"{key} ∂/∂q_t")
            np.testing.assert_allclose(r.jac1, fd1, atol=2e-3, err_msg=f"{key} ∂/∂q_t+1")
            checked += 1
    assert checked >= 8


def test_overlapping_boxes_give_the_exact_depth(robot):
    """A held box placed (via T_ee_object) to overlap a scene box by 7 mm along z reports −7 mm."""
    table = make_body("top", "table", coal.Box(0.4, 0.4, 0.04), make_transform(translation=[0.5, 0.0, -0.02]))
    world = CollisionWorld(robot, [table])
    q = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 1.2, 0.0])
    kin = robot.kinematics()
    kin.update(q)
    T_world_box = make_transform(translation=[0.55, 0.03, 0.05 - 0.007])  # box half height 0.05: bottom 7 mm under z = 0
    T_ee_object = np.linalg.solve(kin.frame_pose(robot.ee_frame_id), T_world_box)
    box = tuple(bodies_from_pieces([ConvexPiece.from_box([-0.05, -0.05, -0.05], [0.05, 0.05, 0.05], name="box")], "object"))
    rows = {(r.a, r.b): r for r in world.query(kin, ObjectState(box, T_ee_object=T_ee_object, hand_contact=True), margin=0.1)}
    row = rows[("object/box", "table/top")]
    assert row.distance == pytest.approx(-0.007, abs=1e-9)
    np.testing.assert_allclose(np.abs(row.normal), [0, 0, 1], atol=1e-9)


def test_thin_wall_between_knots_is_caught_only_by_the_swept_check(robot):
    """The hand moves 30 cm sideways through a 4 mm wall; both knots are 8+ cm from it."""
    down = np.diag([1.0, -1.0, -1.0])
    q_start = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 1.2, 0.0])
    a = solve_ik(robot, make_transform(down, [0.55, -0.15, 0.3]), q_start)
    b = solve_ik(robot, make_transform(down, [0.55, 0.15, 0.3]), a.q)
    assert a.success and b.success
    wall = make_body("wall", "wall", coal.Box(0.3, 0.004, 0.3), make_transform(translation=[0.55, 0.0, 0.3]))
    world = CollisionWorld(robot, [wall])
    k0, k1 = robot.kinematics(), robot.kinematics()
    k0.update(a.q)
    k1.update(b.q)
    at_knots = [r.distance for k in (k0, k1) for r in world.query(k, margin=1.0, self_collision=False)]
    assert min(at_knots) > 0.05, "neither knot is near the wall"
    swept = world.query_swept(k0, k1, margin=0.05)
    assert swept and min(r.distance for r in swept) < 0.0


def test_broad_phase_does_not_drop_close_pairs(world, robot):
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = _random_q(robot, rng)
        near = _rows(world, robot, q, margin=0.02)
        everything = _rows(world, robot, q, margin=10.0)
        assert {k for k, r in everything.items() if r.distance < 0.02} == set(near)


def test_nan_inputs_are_errors_not_crashes(robot):
    with pytest.raises(GeometryError, match="finite"):
        make_body("b", "scene", coal.Box(1, 1, 1), np.full((4, 4), np.nan))
    kin = robot.kinematics()
    with pytest.raises(InputError, match="NaN"):
        kin.update(np.full(robot.nq, np.nan))


def test_faceless_point_shape_measures_as_the_qhull_hull():
    """Swept hulls of up to SCANNED_POINTS points are Coal convexes without faces (support by
    scanning the points): distances and witnesses equal those of qhull's hull, touching and
    penetrating included, so a Coal that changed its scan threshold fails here."""
    from kpamctl.geometry.swept import SCANNED_POINTS, point_cloud

    request = coal.DistanceRequest()
    request.gjk_tolerance = request.epa_tolerance = 1e-9
    rng = np.random.default_rng(6)
    for k in (4, 16, SCANNED_POINTS):
        for _ in range(60):
            pts = rng.normal(size=(k, 3)) * rng.uniform(0.02, 0.2) + rng.normal(size=3) * 0.1
            radius = float(rng.choice([0.0, 0.03]))
            v = coal.StdVec_Vec3s()
            v.extend(list(pts))
            ref = coal.Convex.convexHull(v, False, None)
            if radius > 0:
                ref.setSweptSphereRadius(radius)
            box = coal.Box(*rng.uniform(0.02, 0.3, 3))
            tf = coal.Transform3s()
            tf.setTranslation(rng.normal(size=3) * 0.2)
            R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            tf.setRotation(R * np.sign(np.linalg.det(R)))
            a, b = coal.DistanceResult(), coal.DistanceResult()
            d_ref = coal.distance(ref, coal.Transform3s(), box, tf, request, a)
            d = coal.distance(point_cloud(pts, radius), coal.Transform3s(), box, tf, request, b)
            assert d == pytest.approx(d_ref, abs=1e-9)
            if d_ref > 1e-6:
                np.testing.assert_allclose(b.getNearestPoint1(), a.getNearestPoint1(), atol=1e-7)
    with pytest.raises(ValueError, match="at most"):
        point_cloud(np.zeros((SCANNED_POINTS + 1, 3)), 0.0)


def test_a_query_is_answered_again_only_while_the_workspace_is_unmoved(world, robot):
    rng = np.random.default_rng(7)
    kin = robot.kinematics()
    q = _random_q(robot, rng)
    kin.update(q)
    obj = ObjectState(_object_bodies(rng), T_ee_object=make_transform(translation=[0.0, 0.0, 0.08]), hand_contact=True)
    first = world.query(kin, obj, margin=0.4)
    again = world.query(kin, ObjectState(obj.bodies, T_ee_object=obj.T_ee_object.copy(), hand_contact=True), margin=0.4)
    assert [(r.a, r.b, r.distance) for r in again] == [(r.a, r.b, r.distance) for r in first]
    other = ObjectState(_object_bodies(rng), T_ee_object=obj.T_ee_object, hand_contact=True)  # another body set
    fresh = robot.kinematics()
    fresh.update(q)
    assert [r.distance for r in world.query(kin, other, margin=0.4)] == [r.distance for r in world.query(fresh, other, margin=0.4)]
    kin.update(q + 0.05)
    moved = robot.kinematics()
    moved.update(q + 0.05)
    assert [r.distance for r in world.query(kin, obj, margin=0.4)] == [r.distance for r in world.query(moved, obj, margin=0.4)]
