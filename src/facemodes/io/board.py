"""The calibration board: a ChArUco board or a chessboard, and the file that describes it, calibration/board.json
(docs/measurement-files.md, docs/phantom.md); the phantom prints it and writes the file, calibration reads it and
detects the board."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .atomic import replacing
from .format import Description, Format


@dataclass(frozen=True)
class Board:
    """A ChArUco board (squares_x x squares_y squares, sizes in mm, OpenCV dictionary) or a chessboard
    (inner corners)."""

    kind: str = "charuco"
    squares_x: int = 9
    squares_y: int = 7
    square_mm: float = 20.0
    marker_mm: float = 15.0
    dictionary: str = "DICT_5X5_100"

    def opencv(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_mm, self.marker_mm, d)

    def corners_mm(self) -> np.ndarray:
        """The board's inner chessboard corners (n, 3) in board coordinates, in OpenCV's order."""
        if self.kind == "charuco":
            return self.opencv().getChessboardCorners().astype(float)
        i, j = np.meshgrid(np.arange(1, self.squares_x), np.arange(1, self.squares_y))
        return np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square_mm

    @property
    def margin_mm(self) -> float:
        """The white margin printed around the pattern (detectors want a quiet zone at the edge)."""
        return self.square_mm

    def image(self, px_per_mm: float) -> np.ndarray:
        """The printed board, margin included; pixel (0, 0) starts at board coordinates (-margin, -margin)."""
        size = (int(round(self.squares_x * self.square_mm * px_per_mm)),
                int(round(self.squares_y * self.square_mm * px_per_mm)))
        if self.kind == "charuco":
            pattern = self.opencv().generateImage(size, marginSize=0, borderBits=1)
        else:
            i, j = np.meshgrid(np.arange(size[0]), np.arange(size[1]))
            squares = ((i / px_per_mm // self.square_mm) + (j / px_per_mm // self.square_mm)) % 2
            pattern = (255 * (1 - squares)).astype(np.uint8)
        return np.pad(pattern, int(round(self.margin_mm * px_per_mm)), constant_values=255)

    def spec(self) -> dict:
        d = dict(type=self.kind, squares_x=self.squares_x, squares_y=self.squares_y, square_mm=self.square_mm)
        if self.kind == "charuco":
            d.update(marker_mm=self.marker_mm, dictionary=self.dictionary)
        else:
            d.update(inner_corners_x=self.squares_x - 1, inner_corners_y=self.squares_y - 1)
        return d


class BoardFileError(ValueError):
    """A board file that cannot be read as a board; the message names the file."""


BOARD_KINDS = ("charuco", "chessboard")


def write_board_json(path, board: Board) -> None:
    """The board's description (Board.spec) as JSON; atomic."""
    with replacing(path) as tmp:
        tmp.write_text(json.dumps(board.spec(), indent=2) + "\n")


def read_board_json(path) -> Board:
    """The board a board.json describes (as write_board_json writes it). Whether a detector can find it is the
    calibration's check (facemodes.measure.calibrate.check_board)."""
    try:
        d = json.loads(Path(path).read_text())
        if d["type"] == "charuco":
            return Board("charuco", int(d["squares_x"]), int(d["squares_y"]), float(d["square_mm"]),
                         float(d["marker_mm"]), str(d["dictionary"]))
        if d["type"] == "chessboard":
            return Board("chessboard", int(d["squares_x"]), int(d["squares_y"]), float(d["square_mm"]))
        raise KeyError(f"type {d['type']!r}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BoardFileError(f"{path}: not a usable board description ({exc})") from exc
    except RecursionError:  # json's parser recurses once per level of nesting
        raise BoardFileError(f"{path}: not a usable board description (JSON nested too deep to read)") from None


# ---------------------------------------------------------------- what `facemodes info` says of it


def _is_board(path) -> bool:
    data = json.loads(Path(path).read_text())
    return isinstance(data, dict) and data.get("type") in BOARD_KINDS and "squares_x" in data


def _describe_board(path) -> Description:
    b = read_board_json(path)
    if b.kind == "charuco":
        what = f"ChArUco board, {b.squares_x} x {b.squares_y} squares of {b.square_mm:g} mm, markers " \
               f"{b.marker_mm:g} mm from {b.dictionary}"
    else:
        what = f"chessboard, {b.squares_x - 1} x {b.squares_y - 1} inner corners, squares of {b.square_mm:g} mm"
    return [what, f"{len(b.corners_mm())} inner corners"], {}


def _describe_views(folder) -> Description:
    from .images import IMAGE_SUFFIXES

    folder = Path(folder)
    lines, _ = _describe_board(folder / "board.json")
    sides = {side: {p.stem for p in (folder / side).glob("*") if p.suffix.lower() in IMAGE_SUFFIXES}
             for side in ("left", "right")}
    pairs = sides["left"] & sides["right"]
    alone = sorted(sides["left"] ^ sides["right"])
    return lines + [f"{len(pairs)} view pairs (left/, right/)"
                    + (f"; without a partner: {', '.join(alone[:5])}" if alone else "")], {}


# A calibration folder (DIR/calibration, docs/measurement-files.md): its board and its views, paired by name.
FORMATS = (Format("calibration-board", "calibration board", _describe_board, suffixes=(".json",), test=_is_board),
           Format("calibration-folder", "calibration views", _describe_views, marker="board.json"))
