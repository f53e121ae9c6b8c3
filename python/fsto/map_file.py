"""ROS ``map_server`` maps: a YAML file and the PGM or PNG image it names, read with Pillow.

The YAML keys are ROS's: ``image`` (required, relative to the YAML file), ``resolution``
(required, m per pixel), ``origin`` (required, [x, y, yaw] of the image's lower-left corner),
``occupied_thresh`` (default 0.65), ``free_thresh`` (default 0.196), ``negate`` (default 0) and
``mode`` (default "trinary"). Writing goes the other way: a PGM image and its YAML file.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import numpy.typing as npt

from fsto.errors import is_number, shown
from fsto.geometry import MAX_MAP_PIXELS, OccupancyMap
from fsto.model import ScenarioError

KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}
# A map's YAML file holds a few keys; a larger one is not a map file (and is not read whole).
MAX_YAML_BYTES = 1 << 20
MODES = ("trinary", "scale", "raw")


def load_map(path: str | os.PathLike[str]) -> OccupancyMap:
    import yaml
    from PIL import Image, UnidentifiedImageError

    name = os.fspath(path)

    def fail(field: str, message: str) -> ScenarioError:
        return ScenarioError(field, message, file=name)

    if os.path.exists(name) and not os.path.isfile(name):
        raise fail("", "is not a regular file")
    if os.path.isfile(name) and os.path.getsize(name) > MAX_YAML_BYTES:
        raise fail("", f"is larger than {MAX_YAML_BYTES:,} bytes: a map's YAML file holds a few keys")
    try:
        with open(name, encoding="utf-8") as file:
            document = yaml.safe_load(file)
    except OSError as err:
        raise fail("", f"cannot read map file: {err.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise fail("", f"is not valid YAML: {shown(str(err), 120)}") from None
    if not isinstance(document, dict):
        raise fail("", f"must be a YAML mapping of {sorted(KEYS)}, got {type(document).__name__}")
    unknown = sorted(set(document) - KEYS)
    if unknown:
        raise fail(str(unknown[0]), f"unknown key; expected one of {sorted(KEYS)}")
    for key in ("image", "resolution", "origin"):
        if key not in document:
            raise fail(key, "is required")
    image = document["image"]
    if not isinstance(image, str) or not image:
        raise fail("image", f"must be the image's file name, got {shown(image)}")
    origin = document["origin"]
    if not isinstance(origin, list) or len(origin) != 3 or not all(is_number(v) for v in origin):
        raise fail("origin", f"must be [x, y, yaw], got {shown(origin)}")
    numbers: dict[str, float] = {}
    for key, default, low, high in (("occupied_thresh", 0.65, 0.0, 1.0), ("free_thresh", 0.196, 0.0, 1.0)):
        value = document.get(key, default)
        if not is_number(value) or not low <= value <= high:
            raise fail(key, f"must be a number from {low:g} to {high:g}, got {shown(value)}")
        numbers[key] = float(value)
    if numbers["free_thresh"] > numbers["occupied_thresh"]:
        raise fail("free_thresh", f"{numbers['free_thresh']:g} must not exceed occupied_thresh {numbers['occupied_thresh']:g}")
    negate = document.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise fail("negate", f"must be 0 or 1, got {shown(negate)}")
    mode = document.get("mode", "trinary")
    if mode not in MODES:
        raise fail("mode", f"must be one of {MODES}, got {shown(mode)}")
    image_path = os.path.join(os.path.dirname(name), image)
    if os.path.exists(image_path) and not os.path.isfile(image_path):
        raise fail("image", f"{image!r} is not a regular file")
    try:
        with Image.open(image_path) as picture:
            if picture.width * picture.height > MAX_MAP_PIXELS:
                raise fail("image", f"{image!r} has {picture.width * picture.height:,} pixels, more than {MAX_MAP_PIXELS:,}")
            values = _grey(picture)
    except OSError as err:
        if isinstance(err, UnidentifiedImageError):
            raise fail("image", f"{image!r} is not an image Pillow can read") from None
        raise fail("image", f"cannot read {image!r}: {err.strerror or err}") from None
    occupied = occupancy(values, numbers["free_thresh"], bool(negate), mode)
    try:
        return OccupancyMap(occupied, document["resolution"], tuple(float(v) for v in origin), source=os.path.abspath(name))  # type: ignore[arg-type]
    except ScenarioError as err:
        raise fail(err.path, err.message) from None


def _grey(picture: Any) -> npt.NDArray[np.float64]:
    """Pixel values 0-255, channels averaged as ROS does (an alpha channel is left out)."""
    mode = picture.mode
    if mode in ("I;16", "I;16B", "I"):
        raise ScenarioError("image", f"{mode} images are not supported: save the map as 8-bit grey")
    bands = picture.convert("RGBA" if "A" in mode or mode == "P" else "RGB") if mode not in ("L", "1") else picture.convert("L")
    values = np.asarray(bands, dtype=np.float64)
    if values.ndim == 3:
        values = values[..., :3].mean(axis=2)
    return values


def occupancy(values: npt.NDArray[np.float64], free_thresh: float, negate: bool, mode: str) -> npt.NDArray[np.bool_]:
    """Which cells count as occupied: all but the free ones, below ``free_thresh``; those above
    ``occupied_thresh`` and the unknown ones between the thresholds alike."""
    scale = 100.0 if mode == "raw" else 255.0
    probability = values / scale if mode == "raw" or negate else (255.0 - values) / 255.0
    occupied: npt.NDArray[np.bool_] = ~(probability < free_thresh)
    return occupied


def save_map(grid: OccupancyMap, yaml_path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
    """Writes ``grid`` as a PGM image (occupied black, free white) and its YAML file beside it."""
    from fsto import output

    name = os.fspath(yaml_path)
    stem = os.path.splitext(os.path.basename(name))[0]
    image = f"{stem}.pgm"
    rows, columns = grid.occupied.shape
    pixels = np.where(grid.occupied, 0, 254).astype(np.uint8)
    header = f"P5\n{columns} {rows}\n255\n".encode()
    output.write_bytes(os.path.join(os.path.dirname(name), image), header + pixels.tobytes(), overwrite=overwrite)
    x, y, yaw = grid.origin
    text = (
        f"image: {image}\nresolution: {grid.resolution!r}\norigin: [{x!r}, {y!r}, {yaw!r}]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    output.write_text(name, text, overwrite=overwrite)
