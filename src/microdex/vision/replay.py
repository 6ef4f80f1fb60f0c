"""Replay a folder of images as a camera (PNG files by default, in name order); a frame is
read when its header names a format of `FORMATS` and a size within any frame's, and when
it is in the folder (a link that leaves it is refused)."""

from __future__ import annotations

import io
import os
import stat
import warnings
from pathlib import Path

import cv2
import numpy as np

from microdex.errors import InputError
from microdex.vision.camera_model import MAX_SIDE_PX
from microdex.vision.frame import Frame, to_grey_uint8

MAX_IMAGE_BYTES = 256 * 2**20
"""Largest image file read (bytes): an 8192 px square frame of 32-bit pixels, uncompressed."""


def _image_bytes(path: Path) -> tuple[bytes, float]:
    """The bytes and modification time of a regular image file (a pipe, device or folder
    is refused without waiting on it)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise InputError("image", str(path), f"cannot be opened ({e.strerror})") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InputError("image", str(path), "is not a regular file")
        if st.st_size > MAX_IMAGE_BYTES:
            raise InputError("image", str(path), f"is larger than {MAX_IMAGE_BYTES} bytes")
        return f.read(MAX_IMAGE_BYTES + 1), st.st_mtime


FORMATS = {"PNG": "PNG", "TIFF": "TIFF", "BMP": "BMP", "JPEG": "JPEG",
           "JPEG2000": "JPEG 2000", "WEBP": "WebP", "AVIF": "AVIF", "GIF": "GIF",
           "PPM": "PNM (PGM, PPM, PBM, PFM)"}
"""The image formats read (Pillow's names: their displayed names): those whose size Pillow
reads from the header and whose pixels OpenCV decodes, each tested with a file written by
the test. Not: OpenEXR (this OpenCV has no reader), Radiance HDR and PAM (OpenCV decodes
them, but no header reader bounds their pixels first), Sun raster (OpenCV decoded its own
8-bit files as black)."""

_READS = "the replay reads " + ", ".join(FORMATS.values()) + " files"


def _check_header(path: Path, data: bytes) -> None:
    """Refuse, from the header alone, an image of a format not read (`FORMATS`) or larger
    than any frame (MAX_SIDE_PX a side)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as img:
                kind, (width, height) = img.format, img.size
    except Image.DecompressionBombError:  # Pillow's own bound, far above ours
        raise InputError("image", str(path), f"has more than {Image.MAX_IMAGE_PIXELS or 0} "
                                             f"pixels: a frame is at most {MAX_SIDE_PX} px a "
                                             "side") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        raise InputError("image", str(path), f"cannot be read as an image: {_READS}") from None
    if kind not in FORMATS:
        raise InputError("image", str(path), f"is a {kind} image: {_READS}")
    if max(width, height) > MAX_SIDE_PX:
        raise InputError("image", str(path), f"is {width}×{height} px: a frame is at most "
                                             f"{MAX_SIDE_PX} px a side")


def inside_folder(folder: Path, path: Path) -> Path:
    """`path`, a file of `folder`, when the file it names (through any links, resolved) is
    in the folder; an InputError naming it when it is a link that leaves the folder."""
    try:
        root, target = _resolved(folder), _resolved(path)
    except (OSError, RuntimeError):  # a loop of links: RuntimeError to 3.12, ELOOP from 3.13
        raise InputError("replay file", path.name, "is a link that leads nowhere (a loop "
                                                   "of links)") from None
    if not target.is_relative_to(root):
        raise InputError("replay file", path.name, f"is a link to {target}, outside the "
                                                   f"replay folder {root}: a replay's files "
                                                   "must be in its folder")
    return path


def _resolved(path: Path) -> Path:
    """`path` through all its links (strictly: a loop raises on every Python); a link to
    nothing, or through a file, resolved as far as it goes (judged by where it leads)."""
    try:
        return path.resolve(strict=True)
    except (FileNotFoundError, NotADirectoryError):
        return path.resolve()


def read_image(path: Path) -> Frame:
    """Read one image file as a grey frame stamped with the file's modification time."""
    data, mtime = _image_bytes(Path(path))
    _check_header(Path(path), data)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError("image", str(path), f"cannot be decoded: {_READS}")
    return Frame(to_grey_uint8(img), mtime)


class ReplayCamera:
    """Returns the `pattern` images of `folder` (default `*.png`; any of `FORMATS`) one per
    snap, sorted by name; then raises."""

    def __init__(self, folder: Path | str, pattern: str = "*.png") -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError("camera", f"replay:{folder}", "is not a folder")
        self.files = [inside_folder(self.folder, p) for p in sorted(self.folder.glob(pattern))]
        if not self.files:
            raise InputError("camera", f"replay:{folder}", f"holds no {pattern} images")
        self._next = 0

    def __len__(self) -> int:
        return len(self.files)

    def snap(self) -> Frame:
        """The next image of the folder."""
        if self._next >= len(self.files):
            raise InputError("camera", f"replay:{self.folder}", "has no more images")
        frame = read_image(self.files[self._next])
        self._next += 1
        return frame

    def rewind(self) -> None:
        """Start again from the first image."""
        self._next = 0
