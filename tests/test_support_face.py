"""``support`` on an anchor of a bounded face keeps the object on that face, not beside it."""

from __future__ import annotations

import numpy as np
import pytest

from kpamctl.spec.model import TermSpec
from kpamctl.spec.validate import load_task
from kpamctl.terms import TERM_TYPES
from tests.conftest import REPO


class _Translated:
    """A place knot whose object is a box's corners translated by ``shift`` (world = object + shift)."""

    nq = 3

    def __init__(self, task, lo, hi, shift):
        self.task = task
        c = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
        self.hull = c
        self.shift = np.asarray(shift, dtype=float)

    def points(self, p):
        return p + self.shift, np.repeat(np.eye(3)[None], len(p), axis=0)


@pytest.fixture(scope="module")
def shelf_task():
    return load_task(REPO / "specs" / "shoe_on_shelf.yaml")


def _support(task, plane="shelf.board_center", tolerance=0.03):
    params = {"type": "support", "plane": plane, "tolerance": tolerance}
    return TERM_TYPES["support"](TermSpec("support", "constraint", params, "$.test"), task)


def _shoe_at(task, x, y, z):
    """A 0.26 × 0.10 × 0.10 m box, long along y, its bottom centre at (x, y, z)."""
    return _Translated(task, (-0.05, -0.13, 0.0), (0.05, 0.13, 0.10), (x, y, z))


def test_a_shoe_on_the_board_is_supported(shelf_task):
    board = shelf_task.scene["shelf"].anchor("board_center")[:3, 3]  # (0.62, 0.38, 0.12)
    term = _support(shelf_task)
    assert term.satisfied(_shoe_at(shelf_task, *board[:2], board[2] + 0.005))


def test_a_shoe_beside_the_board_at_its_height_is_not_supported(shelf_task):
    board = shelf_task.scene["shelf"].anchor("board_center")[:3, 3]
    term = _support(shelf_task)
    beside = _shoe_at(shelf_task, board[0], -0.02, board[2] + 0.005)  # in front of the near side wall
    assert not term.satisfied(beside)
    rows = term.evaluate(beside)
    # the face rows say by how much: the shoe's near end (y = -0.15) is 28 cm short of the board's (y = 0.13)
    assert rows.values.max() == pytest.approx(0.13 - (-0.15), abs=1e-9)


def test_a_shoe_hanging_over_the_back_edge_is_not_supported(shelf_task):
    board = shelf_task.scene["shelf"].anchor("board_center")[:3, 3]
    term = _support(shelf_task)
    over = _shoe_at(shelf_task, board[0] + 0.13, board[1], board[2] + 0.005)  # x 0.70 to 0.80; board ends at 0.78
    assert not term.satisfied(over)
    assert term.evaluate(over).values.max() == pytest.approx(0.02, abs=1e-9)


def test_an_anchor_on_no_face_bounds_nothing(shelf_task):
    """``shelf.origin`` is the shelf's footprint on the floor, no face: the plane there is unlimited."""
    term = _support(shelf_task, plane="shelf.origin")
    far = _shoe_at(shelf_task, 2.0, -3.0, 0.005)
    assert term.satisfied(far)


@pytest.mark.parametrize("spec, obj, anchor, lo, hi", [
    ("shoe_on_shelf.yaml", "shelf", "board_center", (-0.16, -0.25), (0.16, 0.25)),
    ("shoe_on_shelf.yaml", "shelf", "front_edge", (0.0, -0.25), (0.32, 0.25)),
    ("shoe_on_shelf.yaml", "table", "top_center", (-0.45, -0.6), (0.45, 0.6)),
    ("mug_in_box.yaml", "container", "floor_center", None, None),
])
def test_faces_of_the_scene_kinds(spec, obj, anchor, lo, hi):
    task = load_task(REPO / "specs" / spec)
    face = task.scene[obj].face(anchor)
    assert face is not None
    if lo is not None:
        np.testing.assert_allclose(face.lo, lo)
        np.testing.assert_allclose(face.hi, hi)
    else:
        inner = task.scene[obj].kind.params["inner"]
        np.testing.assert_allclose(face.hi, (inner[0] / 2, inner[1] / 2))
        np.testing.assert_allclose(face.lo, (-inner[0] / 2, -inner[1] / 2))
    assert task.scene[obj].face("origin") is None
