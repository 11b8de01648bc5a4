"""Attention maps as pictures: upsampling to the input, overlays with contours, labelled tiles and grids.

Pure numpy/OpenCV, no I/O. A map is (h, w) on the feature grid; cell (r, c) covers the input pixels
rows r*s .. (r+1)*s - 1 and columns c*s .. (c+1)*s - 1 for the output stride s (as `Grid.to_cells`).
"""

from __future__ import annotations

import cv2
import numpy as np

CAUSE_BGR = (255, 255, 0)  # cyan outline: the expert's true cause
CONTOUR_MASS = (0.5, 0.9)  # contours around the smallest areas holding this share of the attention


def upsample(alpha: np.ndarray, stride: int) -> np.ndarray:
    """(h, w) -> (h*stride, w*stride) by bilinear expansion with half-pixel centres (each cell's value sits at
    the centre of its pixel block, as the paper's 50x50 -> 400x400), rescaled so the map still sums to 1."""
    h, w = alpha.shape
    up = cv2.resize(alpha.astype(np.float32), (w * stride, h * stride), interpolation=cv2.INTER_LINEAR)
    up = np.maximum(up, 0.0)
    return up / max(float(up.sum()), 1e-30) * float(alpha.sum())


def mass_threshold(m: np.ndarray, share: float) -> float:
    """The value t such that the pixels >= t hold `share` of the map's mass (its highest-density region)."""
    v = np.sort(m.ravel())[::-1]
    c = np.cumsum(v)
    k = int(np.searchsorted(c, share * c[-1]))
    return float(v[min(k, len(v) - 1)])


def jsd(p: np.ndarray, q: np.ndarray) -> float:
    """Jensen-Shannon divergence of two maps (each normalised to sum 1), base 2: 0 = the same, 1 = disjoint."""
    p = p.ravel().astype(np.float64) / max(p.sum(), 1e-30)
    q = q.ravel().astype(np.float64) / max(q.sum(), 1e-30)
    m = 0.5 * (p + q)

    def kl(a: np.ndarray) -> float:
        nz = a > 0
        return float((a[nz] * np.log2(a[nz] / m[nz])).sum())

    return 0.5 * kl(p) + 0.5 * kl(q)


def overlay(rgb: np.ndarray, alpha: np.ndarray, stride: int, cause: np.ndarray | None = None,
            tile_px: int = 192) -> np.ndarray:
    """The attention map over a flattened colour view of the input: a heat colouring that fades where the
    attention is low, white contours around the 50 % and 90 % mass regions, the cause outlined in cyan.
    rgb (H, W, 3) in [0, 1], alpha (h, w), cause (H, W) bool -> (tile_px, tile_px, 3) uint8 RGB."""
    up = upsample(alpha, stride)
    n = rgb.shape[0]
    if up.shape[0] < n:  # a raster size the stride does not divide: the last cells' remainder stays cold
        up = np.pad(up, ((0, n - up.shape[0]), (0, n - up.shape[1])))
    base = cv2.resize((rgb * 255).astype(np.uint8), (tile_px, tile_px), interpolation=cv2.INTER_NEAREST)
    heat = cv2.resize(up, (tile_px, tile_px), interpolation=cv2.INTER_LINEAR)
    rel = heat / max(float(heat.max()), 1e-30)
    colour = cv2.applyColorMap((rel * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]  # BGR -> RGB
    w = (0.75 * np.sqrt(rel))[..., None]
    out = (base * (1 - w) + colour * w).astype(np.uint8)
    out = np.ascontiguousarray(out)
    for share in CONTOUR_MASS:
        mask = (heat >= mass_threshold(heat, share)).astype(np.uint8)
        cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, cs, -1, (255, 255, 255), 1, cv2.LINE_AA)
    if cause is not None and cause.any():
        c = cv2.resize(cause.astype(np.uint8), (tile_px, tile_px), interpolation=cv2.INTER_NEAREST)
        cs, _ = cv2.findContours(c, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, cs, -1, CAUSE_BGR[::-1], 1, cv2.LINE_AA)
    return out


def draw_path(img: np.ndarray, px: np.ndarray, colour: tuple[int, int, int], n_in: int) -> None:
    """Waypoints given as input pixels (column, row) drawn as dots on a tile of another size."""
    s = img.shape[0] / n_in
    for x, y in px:
        cv2.circle(img, (int(round(x * s)), int(round(y * s))), 2, colour, -1, cv2.LINE_AA)


def label(img: np.ndarray, lines: list[str]) -> np.ndarray:
    """The tile with a caption bar above it."""
    bar = np.full((14 * len(lines) + 4, img.shape[1], 3), 255, np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(bar, text, (3, 13 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([bar, img], 0)


def grid(tiles: list[np.ndarray], cols: int, pad: int = 4) -> np.ndarray:
    """Tiles (any heights, the same width) in rows of `cols`, on white."""
    if not tiles:
        raise ValueError("no tiles to arrange")
    cols = max(1, min(cols, len(tiles)))
    h, w = max(t.shape[0] for t in tiles), tiles[0].shape[1]
    rows = -(-len(tiles) // cols)
    out = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        out[pad + r * (h + pad) : pad + r * (h + pad) + t.shape[0], pad + c * (w + pad) : pad + c * (w + pad) + w] = t
    return out


def write_png(path, img: np.ndarray) -> None:
    """An RGB image to PNG (OpenCV writes BGR)."""
    if not cv2.imwrite(str(path), np.ascontiguousarray(img[..., ::-1])):
        raise OSError(f"could not write {path}")
