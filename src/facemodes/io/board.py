"""The calibration board: a ChArUco board or a chessboard, as calibration/board.json describes it
(docs/measurement-files.md); the phantom prints it, calibration detects it."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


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
