"""Contact sheets: one tile per instance, each showing its object, captioned with its family."""

import numpy as np

from kpamctl.synth.contact_sheet import CAPTION_PX, caption, contact_sheet, tile_camera
from kpamctl.synth.instance import make_instance
from kpamctl.synth.mesh_utils import transform_points
from kpamctl.synth.render import BACKGROUND_RGB


def test_each_tile_shows_its_instance_and_caption():
    sheet = contact_sheet("mug", [3, 4, 5], world="wide", columns=2, tile_px=64)
    assert sheet.image.shape == (2 * (64 + CAPTION_PX), 2 * 64, 3)
    background = np.round(np.array(BACKGROUND_RGB) * 255).astype(np.uint8)
    for i in range(3):
        y, x = (i // 2) * (64 + CAPTION_PX), (i % 2) * 64
        tile = sheet.image[y : y + 64, x : x + 64]
        covered = (np.abs(tile.astype(int) - background).sum(axis=2) > 10).mean()
        assert 0.1 < covered < 0.9, f"tile {i}: the object covers {covered:.0%} of it"
    assert sheet.captions[0].startswith("3")
    # the fourth cell has no instance: left white
    assert (sheet.image[64 + CAPTION_PX :, 64:] == 255).all()


def test_caption_names_the_family_and_true_modifiers():
    params = {"family": "barrel", "handle_shape": "ring", "thick_wall": True, "facets": 0}
    assert caption(params, 12) == "12 barrel ring thick_wall"
    assert caption({"family": "boot", "modifiers": ["rocker", "heel_tab"]}, 3) == "3 boot rocker heel_tab"


def test_the_tile_camera_sees_the_whole_instance():
    inst = make_instance("shoe", 1)
    cam = tile_camera(inst.mesh.vertices, 100)
    p = transform_points(np.linalg.inv(cam.T_world_camera), inst.mesh.vertices)
    u = cam.fx * p[:, 0] / p[:, 2] + cam.cx
    v = cam.fy * p[:, 1] / p[:, 2] + cam.cy
    assert (p[:, 2] > 0).all() and (u >= 0).all() and (u < 100).all() and (v >= 0).all() and (v < 100).all()
