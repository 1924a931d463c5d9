"""Pictures of a simulation: PNG frames in a folder, or one video file.

PNG frames need nothing beyond numpy and zlib. An ``.mp4`` needs ``imageio`` with its ffmpeg plugin
(``pip install imageio imageio-ffmpeg``, not a kpamctl dependency), a ``.gif`` needs Pillow; when
the writer is missing the error says so before anything is simulated.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from kpamctl.errors import InputError
from kpamctl.fileio import write_atomic

VIDEO_SUFFIXES = (".mp4", ".gif")


def png_bytes(image: np.ndarray) -> bytes:
    """An 8-bit RGB image (H×W×3 uint8) as PNG file bytes."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    h, w, _ = img.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * 3)], axis=1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")


def check_video_target(path: Path) -> None:
    """Fail early (``InputError``, exit 3) when ``path`` cannot be written as a video here."""
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise InputError(f"{path}: --video writes {' or '.join(VIDEO_SUFFIXES)}; use --frames DIR for PNG frames")
    if not path.parent.is_dir():
        raise InputError(f"{path}: folder {path.parent} does not exist")
    try:
        if suffix == ".mp4":
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        else:
            import PIL  # noqa: F401
    except ImportError:
        need = "imageio and imageio-ffmpeg (pip install imageio imageio-ffmpeg)" if suffix == ".mp4" else "Pillow (pip install pillow)"
        raise InputError(f"{path}: writing {suffix} needs {need}, which is not installed; use --frames DIR for PNG frames") from None


def write_frames(frames: list[np.ndarray], folder: Path) -> list[str]:
    """Write ``frame_00000.png`` … into ``folder`` (created), each atomically; returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, img in enumerate(frames):
        p = folder / f"frame_{i:05d}.png"
        write_atomic(p, png_bytes(img))
        out.append(str(p))
    return out


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> list[str]:
    """Encode ``frames`` into ``path`` (``.mp4`` or ``.gif``) through a temporary file and rename."""
    check_video_target(path)
    tmp = path.with_name(f".{path.name}.partial{path.suffix}")
    try:
        if path.suffix.lower() == ".mp4":
            import imageio.v2 as imageio

            with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=8) as w:
                for img in frames:
                    w.append_data(img)
        else:
            from PIL import Image

            images = [Image.fromarray(img) for img in frames]
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return [str(path)]
