"""GIF export: frames written as a looping GIF, atomically."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from midas.errors import ConfigError
from midas.io import atomic_writer

#: The frame rates a GIF can hold: its frame durations are 1–65535 hundredths of a second.
MIN_FPS, MAX_FPS = 0.01, 100.0


def save_gif(
    frames: Sequence[NDArray[np.uint8]], path: str | os.PathLike[str], fps: float = 10.0
) -> None:
    """Write frames as a looping GIF, atomically (a temporary file beside ``path``, then a rename).

    Args:
        frames: (H, W, 3) uint8 RGB images, all of one shape.
        path: Output file; its directory must exist.
        fps: Frames per second (> 0). GIF stores frame durations in hundredths of a second, so the
            played rate is rounded to that; consecutive identical frames are merged into one longer
            frame by Pillow.

    Raises:
        ConfigError: if ``frames`` is empty, a frame is not (H, W, 3) uint8 or differs in shape
            from the first, ``fps`` is not a positive finite number, or the directory is missing.
    """
    if (
        isinstance(fps, bool)
        or not isinstance(fps, int | float)
        or not (math.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS)
    ):
        raise ConfigError(
            f"fps must be a number in [{MIN_FPS}, {MAX_FPS}] (a GIF frame lasts 0.01–655 s), "
            f"got {fps!r}"
        )
    if len(frames) == 0:
        raise ConfigError("save_gif needs at least one frame, got none")
    first = np.asarray(frames[0])
    for k, f in enumerate(frames):
        arr = np.asarray(f)
        if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
            raise ConfigError(
                f"frame {k} must be an (H, W, 3) uint8 RGB image, got {arr.dtype} {arr.shape}"
            )
        if arr.shape != first.shape:
            raise ConfigError(f"frame {k} has shape {arr.shape}, the first frame {first.shape}")
    target = Path(path)
    if not target.parent.is_dir():
        raise ConfigError(
            f"cannot write {str(target)!r}: directory {str(target.parent)!r} does not exist"
        )
    # Fast octree quantisation: ~10x faster than Pillow's default median cut, and indistinguishable
    # on frames made of a few flat colours.
    images = [
        Image.fromarray(np.ascontiguousarray(f)).quantize(
            256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )
        for f in frames
    ]
    duration_ms = max(10, round(1000.0 / fps))
    with atomic_writer(target) as fh:
        images[0].save(
            fh, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms, loop=0
        )
