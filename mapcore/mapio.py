"""ROS map_server map files: a YAML description plus a PGM (or other 8-bit) image.

``load_map(yaml_path) -> (grid, meta)`` and ``save_map(yaml_path, grid, meta)``. Grid conventions are those of
``mapcore.grid``: int8, -1 unknown, 0 free, 100 occupied, cell (0, 0) at the lower-left, so image rows are
flipped relative to grid rows.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import yaml

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta

# map_saver's pixel values and thresholds.
PIXEL_FREE = 254
PIXEL_OCCUPIED = 0
PIXEL_UNKNOWN = 205
SAVE_OCCUPIED_THRESH = 0.65
SAVE_FREE_THRESH = 0.196

class MapFormatError(ValueError):
    """A map YAML or image is malformed; the message names the file and the field."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def load_map(yaml_path) -> tuple[np.ndarray, GridMeta]:
    """Read a map_server YAML and its image into ``(grid int8, GridMeta)``."""
    import cv2

    yaml_path = Path(yaml_path)
    where = f"map {yaml_path.name}"
    try:
        with open(yaml_path, "r", encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as e:
        raise MapFormatError(f"{where}: cannot read: {e}") from e
    except yaml.YAMLError as e:
        raise MapFormatError(f"{where}: not valid YAML: {e}") from e
    if not isinstance(doc, dict):
        raise MapFormatError(f"{where}: expected a mapping of fields, got {type(doc).__name__}")

    def fail(field, msg):
        raise MapFormatError(f"{where}: {field}: {msg}")

    for field in ("image", "resolution", "origin"):
        if field not in doc:
            fail(field, "required field missing")

    image = doc["image"]
    if not isinstance(image, str) or not image:
        fail("image", f"must be a file name, got {image!r}")
    res = doc["resolution"]
    if not _is_number(res) or res <= 0:
        fail("resolution", f"must be a positive number, got {res!r}")
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3 or not all(_is_number(v) for v in origin):
        fail("origin", f"must be [x, y, yaw] numbers, got {origin!r}")
    if abs(origin[2]) > 1e-9:
        fail("origin", f"only yaw 0 is supported, got yaw {origin[2]!r}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        fail("negate", f"must be 0 or 1, got {negate!r}")
    occ_t = doc.get("occupied_thresh", SAVE_OCCUPIED_THRESH)
    free_t = doc.get("free_thresh", SAVE_FREE_THRESH)
    if not _is_number(occ_t) or not 0.0 <= occ_t <= 1.0:
        fail("occupied_thresh", f"must be a number in [0, 1], got {occ_t!r}")
    if not _is_number(free_t) or not 0.0 <= free_t <= 1.0:
        fail("free_thresh", f"must be a number in [0, 1], got {free_t!r}")
    if free_t > occ_t:
        fail("free_thresh", f"must not exceed occupied_thresh ({occ_t}), got {free_t}")
    mode = doc.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        # raw mode stores cell values directly; none of our maps use it, so reject rather than guess.
        fail("mode", f"must be 'trinary' or 'scale', got {mode!r}")

    img_path = Path(image) if os.path.isabs(image) else yaml_path.parent / image
    if not img_path.is_file():
        fail("image", f"file not found: {img_path}")
    img = cv2.imread(str(img_path), cv2.IMREAD_UNCHANGED)
    if img is None:
        fail("image", f"cannot decode image {img_path}")
    if img.dtype != np.uint8:
        fail("image", f"only 8-bit images are supported, got {img.dtype}")
    if img.ndim == 3:
        # Colour images: map_server averages the colour channels and ignores alpha.
        img = img[:, :, :3].mean(axis=2)

    pix = img.astype(np.float64)
    p = pix / 255.0 if negate else (255.0 - pix) / 255.0
    grid = np.full(p.shape, UNKNOWN, dtype=np.int8)
    grid[p > occ_t] = OCCUPIED
    grid[p < free_t] = FREE
    grid = np.ascontiguousarray(grid[::-1])  # image row 0 is the top; grid row 0 is the bottom
    return grid, GridMeta(float(res), float(origin[0]), float(origin[1]))


def grid_to_pixels(grid: np.ndarray) -> np.ndarray:
    """Grid values to map_saver pixels (image orientation: row 0 on top)."""
    g = np.asarray(grid)
    pix = np.full(g.shape, PIXEL_UNKNOWN, dtype=np.uint8)
    # map_saver thresholds for probabilistic cells: <= 25 free, >= 65 occupied.
    pix[(g >= 0) & (g <= 25)] = PIXEL_FREE
    pix[g >= 65] = PIXEL_OCCUPIED
    return np.ascontiguousarray(pix[::-1])


def save_map(yaml_path, grid: np.ndarray, meta: GridMeta, image_name: str | None = None,
             comment: str | None = None) -> Path:
    """Write ``grid`` as a P5 PGM plus a map_server YAML (trinary, 0.65 / 0.196). Returns the YAML path.

    ``comment`` lines are written as ``#`` comments at the top of the YAML.
    """
    grid = np.asarray(grid)
    if grid.ndim != 2 or grid.size == 0:
        raise MapFormatError(f"map {Path(yaml_path).name}: grid: must be a non-empty 2-D array")
    yaml_path = Path(yaml_path)
    if image_name is None:
        image_name = yaml_path.stem + ".pgm"
    img_path = Path(image_name) if os.path.isabs(image_name) else yaml_path.parent / image_name
    pix = grid_to_pixels(grid)
    h, w = pix.shape
    with open(img_path, "wb") as f:
        f.write(b"P5\n# CREATOR: relaymap mapcore.mapio %.3f m/pix\n%d %d\n255\n" % (meta.resolution, w, h))
        f.write(pix.tobytes())
    lines = []
    if comment:
        lines += [("# " + ln).rstrip() for ln in comment.strip("\n").splitlines()]
    lines += [
        f"image: {image_name}",
        f"resolution: {meta.resolution!r}",
        f"origin: [{float(meta.origin_x)!r}, {float(meta.origin_y)!r}, 0.0]",
        "negate: 0",
        f"occupied_thresh: {SAVE_OCCUPIED_THRESH}",
        f"free_thresh: {SAVE_FREE_THRESH}",
        "mode: trinary",
    ]
    yaml_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return yaml_path
