"""Contact sheets: a grid of procedural instances of a category, each rendered alone, labelled with
its design family, to show what a synthetic world holds (docs/synthetic-world.md).

Every tile looks at the instance's bounding-box centre from the same elevation and azimuth, at a
distance that fits the instance's largest extent, with the renderer of :mod:`kpamctl.synth.render`
(flat Lambertian shading, no sensor noise). The tile's caption is the seed and the instance's
``family`` parameter (and its modifiers where the generator records them).
"""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kpamctl.synth.camera import Camera
from kpamctl.synth.instance import DEFAULT_WORLD, make_instance
from kpamctl.synth.render import Renderer, RenderObject

#: Caption keys: instance parameters shown under a tile when present and true (or non-empty): a
#: mug's family, handle shape, facet count and thick-wall flag; a shoe's family and modifiers.
CAPTION_KEYS = ("family", "handle_shape", "facets", "thick_wall", "modifiers")
#: Pixel height of a tile's caption (two lines of PIL's default font) and that font's width per
#: character, pixels: captions wrap at the tile's width.
CAPTION_PX, CHAR_PX = 26, 6


@dataclass(frozen=True)
class ContactSheet:
    """A rendered sheet: ``image`` uint8 H×W×3, the seeds in reading order, their captions and
    design families ("classic" where the generator records none)."""

    image: np.ndarray
    seeds: list[int]
    captions: list[str]
    families: list[str]


def caption(params: dict, seed: int) -> str:
    """The tile caption of an instance: its seed and the design parameters of :data:`CAPTION_KEYS`."""
    parts = [str(seed)]
    for key in CAPTION_KEYS:
        value = params.get(key)
        if value is None or value is False or value == "" or value == 0 or value == [] or value == ():
            continue
        if isinstance(value, (list, tuple)):
            parts.extend(str(v) for v in value)
        else:
            parts.append(str(value) if not isinstance(value, bool) else key)
    return " ".join(parts)


def tile_camera(vertices: np.ndarray, size_px: int, elevation_deg: float = 25.0, azimuth_deg: float = -60.0) -> Camera:
    """A square camera (``size_px`` pixels) looking at the box centre of ``vertices`` (metres)
    from ``elevation_deg``/``azimuth_deg``, far enough that the box's diagonal fills ~90 % of the
    view (field of view 40°)."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    half_fov = np.radians(20.0)
    distance = radius / np.sin(half_fov) / 0.9
    f = 0.5 * size_px / np.tan(half_fov)
    return Camera(width=size_px, height=size_px, fx=f, fy=f, cx=(size_px - 1) / 2, cy=(size_px - 1) / 2,
                  distance=float(distance), elevation_deg=elevation_deg, azimuth_deg=azimuth_deg,
                  target=tuple(float(c) for c in centre))  # type: ignore[arg-type]


def render_tile(category: str, seed: int, world: str, size_px: int) -> tuple[np.ndarray, dict]:
    """One instance rendered alone (RGB uint8, size_px²) and its parameters."""
    inst = make_instance(category, seed, world)
    camera = tile_camera(inst.mesh.vertices, size_px)
    result = Renderer([RenderObject(inst.mesh, 1, inst.color)], nthreads=1).render(camera)
    return result.rgb, inst.params


def contact_sheet(category: str, seeds: list[int], *, world: str = DEFAULT_WORLD, columns: int = 8,
                  tile_px: int = 160) -> ContactSheet:
    """The instances of ``seeds`` (``category``, ``world``) on a grid of ``columns`` tiles of
    ``tile_px`` pixels, each with a caption line below it."""
    from PIL import Image, ImageDraw

    rows = -(-len(seeds) // columns)
    cell_h = tile_px + CAPTION_PX
    sheet = Image.new("RGB", (columns * tile_px, rows * cell_h), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    captions, families = [], []
    for i, seed in enumerate(seeds):
        rgb, params = render_tile(category, seed, world, tile_px)
        text = caption(params, seed)
        families.append(str(params.get("family", "classic")))
        x, y = (i % columns) * tile_px, (i // columns) * cell_h
        sheet.paste(Image.fromarray(rgb), (x, y))
        wrapped = "\n".join(textwrap.wrap(text, max(8, (tile_px - 4) // CHAR_PX))[:2])
        draw.text((x + 3, y + tile_px + 1), wrapped, fill=(0, 0, 0), spacing=1)
        captions.append(text)
    return ContactSheet(np.asarray(sheet), list(seeds), captions, families)


def write_contact_sheet(path: str | os.PathLike[str], sheet: ContactSheet) -> Path:
    """Write ``sheet`` as a PNG (the parent folder must exist)."""
    from PIL import Image

    out = Path(path)
    Image.fromarray(sheet.image).save(out, optimize=True)
    return out
