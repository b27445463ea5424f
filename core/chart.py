# SPDX-License-Identifier: GPL-3.0-or-later
"""Small PNG charts without matplotlib: the analysis figures (the paper's Fig. 3).

Blender ships no matplotlib and the extension must not bundle it, and
rendering a chart through Blender would tie the command line to a scene and
a render engine (seconds per picture in software GL). So this module is a
tiny rasteriser on a numpy RGB array (rectangles, lines, discs and a 5x7
bitmap font drawn here), saved by :mod:`core.png`. It runs
the same in Blender's Python, in the venv and in a plain Python with numpy.

Two charts:

* :func:`distance_bar_chart`: distances of every model to a reference
  (Fig. 3a), as horizontal bars with the names beside them.
* :func:`beta_scatter_chart`: the models at their first β coordinates
  (Fig. 3b), β1 against β2 and, with three or more components, β1 against β3,
  each point labelled and coloured by group.
"""

import numpy as np

from .png import write_png

__all__ = [
    "Canvas",
    "distance_bar_chart",
    "beta_scatter_chart",
    "analysis_charts",
    "PALETTE",
]

# Colour-blind-safe qualitative palette (Okabe & Ito), then greys.
PALETTE = np.array([
    (0, 114, 178), (230, 159, 0), (0, 158, 115), (204, 121, 167), (86, 180, 233),
    (213, 94, 0), (240, 228, 66), (0, 0, 0), (120, 120, 120),
], dtype=np.uint8)
WHITE, BLACK, GREY, LIGHT = (255, 255, 255), (0, 0, 0), (110, 110, 110), (225, 225, 225)

# 5x7 glyphs drawn for this module: seven rows of five cells ('#' inked) above
# the baseline, and two more for the descenders of g, j, p, q, y.
_GLYPH_ROWS = {
    " ": ".....|.....|.....|.....|.....|.....|.....",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
    "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####",
    "3": "####.|....#|....#|.###.|....#|....#|####.",
    "4": "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.",
    "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "6": "..##.|.#...|#....|####.|#...#|#...#|.###.",
    "7": "#####|....#|...#.|..#..|.#...|.#...|.#...",
    "8": ".###.|#...#|#...#|.###.|#...#|#...#|.###.",
    "9": ".###.|#...#|#...#|.####|....#|...#.|.##..",
    "A": ".###.|#...#|#...#|#####|#...#|#...#|#...#",
    "B": "####.|#...#|#...#|####.|#...#|#...#|####.",
    "C": ".###.|#...#|#....|#....|#....|#...#|.###.",
    "D": "###..|#..#.|#...#|#...#|#...#|#..#.|###..",
    "E": "#####|#....|#....|####.|#....|#....|#####",
    "F": "#####|#....|#....|####.|#....|#....|#....",
    "G": ".###.|#...#|#....|#.###|#...#|#...#|.####",
    "H": "#...#|#...#|#...#|#####|#...#|#...#|#...#",
    "I": ".###.|..#..|..#..|..#..|..#..|..#..|.###.",
    "J": "..###|...#.|...#.|...#.|...#.|#..#.|.##..",
    "K": "#...#|#..#.|#.#..|##...|#.#..|#..#.|#...#",
    "L": "#....|#....|#....|#....|#....|#....|#####",
    "M": "#...#|##.##|#.#.#|#.#.#|#...#|#...#|#...#",
    "N": "#...#|#...#|##..#|#.#.#|#..##|#...#|#...#",
    "O": ".###.|#...#|#...#|#...#|#...#|#...#|.###.",
    "P": "####.|#...#|#...#|####.|#....|#....|#....",
    "Q": ".###.|#...#|#...#|#...#|#.#.#|#..#.|.##.#",
    "R": "####.|#...#|#...#|####.|#.#..|#..#.|#...#",
    "S": ".####|#....|#....|.###.|....#|....#|####.",
    "T": "#####|..#..|..#..|..#..|..#..|..#..|..#..",
    "U": "#...#|#...#|#...#|#...#|#...#|#...#|.###.",
    "V": "#...#|#...#|#...#|#...#|#...#|.#.#.|..#..",
    "W": "#...#|#...#|#...#|#.#.#|#.#.#|#.#.#|.#.#.",
    "X": "#...#|#...#|.#.#.|..#..|.#.#.|#...#|#...#",
    "Y": "#...#|#...#|.#.#.|..#..|..#..|..#..|..#..",
    "Z": "#####|....#|...#.|..#..|.#...|#....|#####",
    "a": ".....|.....|.###.|....#|.####|#...#|.####",
    "b": "#....|#....|#.##.|##..#|#...#|#...#|####.",
    "c": ".....|.....|.###.|#....|#....|#...#|.###.",
    "d": "....#|....#|.##.#|#..##|#...#|#...#|.####",
    "e": ".....|.....|.###.|#...#|#####|#....|.###.",
    "f": "..##.|.#..#|.#...|###..|.#...|.#...|.#...",
    "g": ".....|.....|.####|#...#|#...#|#...#|.####|....#|.###.",
    "h": "#....|#....|#.##.|##..#|#...#|#...#|#...#",
    "i": "..#..|.....|.##..|..#..|..#..|..#..|.###.",
    "j": "...#.|.....|..##.|...#.|...#.|...#.|...#.|#..#.|.##..",
    "k": "#....|#....|#..#.|#.#..|##...|#.#..|#..#.",
    "l": ".##..|..#..|..#..|..#..|..#..|..#..|.###.",
    "m": ".....|.....|##.#.|#.#.#|#.#.#|#...#|#...#",
    "n": ".....|.....|#.##.|##..#|#...#|#...#|#...#",
    "o": ".....|.....|.###.|#...#|#...#|#...#|.###.",
    "p": ".....|.....|####.|#...#|#...#|#...#|####.|#....|#....",
    "q": ".....|.....|.####|#...#|#...#|#...#|.####|....#|....#",
    "r": ".....|.....|#.##.|##..#|#....|#....|#....",
    "s": ".....|.....|.###.|#....|.###.|....#|####.",
    "t": ".#...|.#...|###..|.#...|.#...|.#..#|..##.",
    "u": ".....|.....|#...#|#...#|#...#|#..##|.##.#",
    "v": ".....|.....|#...#|#...#|#...#|.#.#.|..#..",
    "w": ".....|.....|#...#|#...#|#.#.#|#.#.#|.#.#.",
    "x": ".....|.....|#...#|.#.#.|..#..|.#.#.|#...#",
    "y": ".....|.....|#...#|#...#|#...#|#...#|.####|....#|.###.",
    "z": ".....|.....|#####|...#.|..#..|.#...|#####",
    ".": ".....|.....|.....|.....|.....|.##..|.##..",
    ",": ".....|.....|.....|.....|.##..|..#..|.#...",
    ":": ".....|.##..|.##..|.....|.##..|.##..|.....",
    "-": ".....|.....|.....|#####|.....|.....|.....",
    "+": ".....|..#..|..#..|#####|..#..|..#..|.....",
    "_": ".....|.....|.....|.....|.....|.....|#####",
    "=": ".....|.....|#####|.....|#####|.....|.....",
    "/": "....#|....#|...#.|..#..|.#...|#....|#....",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
    ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "[": ".###.|.#...|.#...|.#...|.#...|.#...|.###.",
    "]": ".###.|...#.|...#.|...#.|...#.|...#.|.###.",
    "%": "##..#|##..#|...#.|..#..|.#...|#..##|#..##",
    "#": ".#.#.|.#.#.|#####|.#.#.|#####|.#.#.|.#.#.",
    "'": "..#..|..#..|.#...|.....|.....|.....|.....",
    "!": "..#..|..#..|..#..|..#..|..#..|.....|..#..",
    "?": ".###.|#...#|....#|...#.|..#..|.....|..#..",
    "*": ".....|#.#.#|.###.|#####|.###.|#.#.#|.....",
    "&": ".##..|#..#.|#.#..|.#...|#.#.#|#..#.|.##.#",
    "@": ".###.|#...#|#.###|#.#.#|#.###|#....|.###.",
    "<": "...#.|..#..|.#...|#....|.#...|..#..|...#.",
    ">": ".#...|..#..|...#.|....#|...#.|..#..|.#...",
    "|": "..#..|..#..|..#..|..#..|..#..|..#..|..#..",
    "~": ".....|.....|.#...|#.#.#|...#.|.....|.....",
}


def _glyph_array(rows):
    cells = [r[:5].ljust(5, ".") for r in rows.split("|")]
    # Seven rows down to the baseline; g, j, p, q, y add two below it.
    cells += ["....."] * (GLYPH_H - len(cells))
    return np.array([[c == "#" for c in r] for r in cells], dtype=bool)


GLYPH_W, GLYPH_H, GLYPH_ADVANCE = 5, 9, 6
_GLYPHS = {ch: _glyph_array(rows) for ch, rows in _GLYPH_ROWS.items()}
_UNKNOWN = _GLYPHS["?"]


class Canvas:
    """An RGB picture to draw on; (0, 0) is the top-left pixel.

    Parameters
    ----------
    width, height : int
    background : (3,) ints
    """

    def __init__(self, width, height, background=WHITE):
        self.pixels = np.empty((int(height), int(width), 3), dtype=np.uint8)
        self.pixels[:] = background

    @property
    def width(self):
        return self.pixels.shape[1]

    @property
    def height(self):
        return self.pixels.shape[0]

    def rect(self, x0, y0, x1, y1, colour):
        """Fill the pixels x0 <= x < x1, y0 <= y < y1 (clipped)."""
        x0, x1 = sorted((int(round(x0)), int(round(x1))))
        y0, y1 = sorted((int(round(y0)), int(round(y1))))
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, self.width), min(y1, self.height)
        if x0 < x1 and y0 < y1:
            self.pixels[y0:y1, x0:x1] = colour

    def line(self, x0, y0, x1, y1, colour, width=1):
        """A straight line of about ``width`` pixels."""
        steps = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        t = np.linspace(0.0, 1.0, steps + 1)
        xs = np.round(x0 + (x1 - x0) * t).astype(int)
        ys = np.round(y0 + (y1 - y0) * t).astype(int)
        half = (int(width) - 1) // 2
        for dx in range(-half, int(width) - half):
            for dy in range(-half, int(width) - half):
                self._plot(xs + dx, ys + dy, colour)

    def dashed_hline(self, x0, x1, y, colour, dash=4):
        xs = np.arange(int(x0), int(x1))
        xs = xs[(xs // dash) % 2 == 0]
        self._plot(xs, np.full(len(xs), int(y)), colour)

    def dashed_vline(self, x, y0, y1, colour, dash=4):
        ys = np.arange(int(y0), int(y1))
        ys = ys[(ys // dash) % 2 == 0]
        self._plot(np.full(len(ys), int(x)), ys, colour)

    def _plot(self, xs, ys, colour):
        keep = (xs >= 0) & (xs < self.width) & (ys >= 0) & (ys < self.height)
        self.pixels[ys[keep], xs[keep]] = colour

    def disc(self, cx, cy, radius, colour, outline=None):
        """A filled circle, optionally with a one-pixel outline."""
        r = float(radius)
        x0, x1 = int(np.floor(cx - r - 1)), int(np.ceil(cx + r + 1))
        y0, y1 = int(np.floor(cy - r - 1)), int(np.ceil(cy + r + 1))
        ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
        d2 = (xs - cx) ** 2 + (ys - cy) ** 2
        inside = d2 <= r * r
        self._plot(xs[inside], ys[inside], colour)
        if outline is not None:
            ring = inside & (d2 >= (r - 1) ** 2)
            self._plot(xs[ring], ys[ring], outline)

    @staticmethod
    def text_width(text, scale=1):
        return max(len(text) * GLYPH_ADVANCE - 1, 0) * scale

    @staticmethod
    def text_height(scale=1):
        return GLYPH_H * scale

    def text(self, x, y, text, colour=BLACK, scale=1, anchor="left"):
        """Draw ``text`` with its top at ``y``; ``anchor`` left, centre or right of ``x``."""
        scale = int(scale)
        w = self.text_width(text, scale)
        if anchor == "centre":
            x -= w / 2
        elif anchor == "right":
            x -= w
        x, y = int(round(x)), int(round(y))
        for i, ch in enumerate(text):
            glyph = _GLYPHS.get(ch, _UNKNOWN)
            if scale > 1:
                glyph = np.kron(glyph, np.ones((scale, scale), dtype=bool))
            gy, gx = np.nonzero(glyph)
            self._plot(gx + x + i * GLYPH_ADVANCE * scale, gy + y, colour)

    def save(self, path):
        write_png(path, self.pixels)


def _nice_step(span, target=5):
    """A round tick step (1, 2 or 5 times a power of ten) giving about ``target`` ticks."""
    if not span > 0:
        return 1.0
    raw = span / target
    power = 10.0 ** np.floor(np.log10(raw))
    for m in (1, 2, 5, 10):
        if m * power >= raw:
            return m * power
    return 10 * power


def _format(value, step):
    if step >= 1 or value == 0:
        return f"{value:.0f}" if abs(value) < 1e6 else f"{value:.2g}"
    decimals = min(int(np.ceil(-np.log10(step))), 6)
    return f"{value:.{decimals}f}"


def _colour_of(groups, i):
    if groups is None:
        return tuple(PALETTE[0])
    return tuple(PALETTE[(int(groups[i]) - 1) % len(PALETTE)])


def distance_bar_chart(path, names, distances, reference, groups=None, title=None,
                       sort=True, width=720):
    """The paper's Fig. 3a: every model's distance to a reference model.

    Parameters
    ----------
    path : str
        PNG to write.
    names : list of str
    distances : (s,) float array
        ``D[reference]``.
    reference : str
        Name of the reference model (its own bar is 0).
    groups : (s,) int array, optional
        Colours the bars by group.
    title : str, optional
    sort : bool
        Nearest first; otherwise in the order given.
    width : int
        Picture width in pixels; the height follows the number of models.

    Returns
    -------
    Canvas
    """
    distances = np.asarray(distances, dtype=np.float64)
    order = np.argsort(distances, kind="stable") if sort else np.arange(len(names))
    scale = 2
    row_h, top, bottom = 26, 56, 44
    label_w = max(Canvas.text_width(n, scale) for n in names) + 24
    value_w = Canvas.text_width("0.0000e+00", 1) + 16
    height = top + row_h * len(names) + bottom
    canvas = Canvas(max(width, label_w + value_w + 200), height)
    x0, x1 = label_w, canvas.width - value_w
    canvas.text(canvas.width / 2, 14, title or f"distance to {reference}", BLACK, 2, "centre")
    top_value = float(distances.max()) if distances.size and distances.max() > 0 else 1.0
    step = _nice_step(top_value)
    axis_top = step * np.ceil(top_value / step - 1e-9)
    span = axis_top if axis_top > 0 else 1.0
    y_axis = top + row_h * len(names) + 4
    tick = 0.0
    while tick <= axis_top + 1e-9 * span:
        x = x0 + (x1 - x0) * tick / span
        canvas.dashed_vline(x, top - 4, y_axis, LIGHT)
        canvas.line(x, y_axis, x, y_axis + 4, GREY)
        canvas.text(x, y_axis + 8, _format(tick, step), GREY, 1, "centre")
        tick += step
    canvas.line(x0, top - 4, x0, y_axis, BLACK)
    canvas.line(x0, y_axis, x1, y_axis, BLACK)
    canvas.text((x0 + x1) / 2, y_axis + 24, "||beta_i - beta_ref|| (eq. 11)", GREY, 1, "centre")
    for row, i in enumerate(order):
        y = top + row * row_h
        colour = _colour_of(groups, i)
        name = names[i]
        label_colour = BLACK if name != reference else GREY
        canvas.text(x0 - 10, y + (row_h - 14) / 2, name, label_colour, scale, "right")  # caps centred
        length = (x1 - x0) * distances[i] / span
        canvas.rect(x0 + 1, y + 4, x0 + 1 + max(length, 1 if distances[i] > 0 else 0),
                    y + row_h - 4, colour)
        canvas.text(x0 + length + 6, y + (row_h - 7) / 2, f"{distances[i]:.4g}", BLACK, 1)
    canvas.save(path)
    return canvas


def _panel(canvas, box, xs, ys, names, groups, x_label, y_label):
    """One scatter panel inside box = (left, top, right, bottom)."""
    left, top, right, bottom = box
    pad = 0.08

    def limits(v):
        lo, hi = float(np.min(v)), float(np.max(v))
        if hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1.0):
            lo, hi = lo - 1.0, hi + 1.0
        margin = (hi - lo) * pad
        return lo - margin, hi + margin

    (xlo, xhi), (ylo, yhi) = limits(xs), limits(ys)

    def px(v):
        return left + (right - left) * (v - xlo) / (xhi - xlo)

    def py(v):
        return bottom - (bottom - top) * (v - ylo) / (yhi - ylo)

    canvas.rect(left, top, right, bottom, (250, 250, 250))
    for lo, hi, vertical in ((xlo, xhi, True), (ylo, yhi, False)):
        step = _nice_step(hi - lo)
        tick = step * np.ceil(lo / step)
        while tick <= hi:
            if vertical:
                x = px(tick)
                canvas.dashed_vline(x, top, bottom, LIGHT)
                canvas.text(x, bottom + 6, _format(tick, step), GREY, 1, "centre")
            else:
                y = py(tick)
                canvas.dashed_hline(left, right, y, LIGHT)
                canvas.text(left - 6, y - 3, _format(tick, step), GREY, 1, "right")
            tick += step
    if xlo < 0 < xhi:
        canvas.line(px(0), top, px(0), bottom, (190, 190, 190))
    if ylo < 0 < yhi:
        canvas.line(left, py(0), right, py(0), (190, 190, 190))
    canvas.line(left, top, right, top, BLACK)
    canvas.line(left, bottom, right, bottom, BLACK)
    canvas.line(left, top, left, bottom, BLACK)
    canvas.line(right, top, right, bottom, BLACK)
    canvas.text((left + right) / 2, bottom + 22, x_label, BLACK, 2, "centre")
    # The y label goes above the axis (no rotated text in a 5x7 font).
    canvas.text(left, top - 20, y_label, BLACK, 2, "left")
    for i in range(len(xs)):
        canvas.disc(px(xs[i]), py(ys[i]), 6, _colour_of(groups, i), BLACK)
    _place_labels(canvas, [(px(xs[i]), py(ys[i])) for i in range(len(xs))], names, box)


def _place_labels(canvas, points, names, box, scale=2):
    """Label each point beside it, picking for each (in order) the side that
    overlaps least with the labels and points already placed and stays inside
    the panel."""
    left, top, right, bottom = box
    h = Canvas.text_height(scale)
    taken = [(x - 7, y - 7, x + 7, y + 7) for x, y in points]

    def overlap(a, b):
        return max(0, min(a[2], b[2]) - max(a[0], b[0])) * max(0, min(a[3], b[3]) - max(a[1], b[1]))

    for (x, y), name in zip(points, names):
        w = Canvas.text_width(name, scale)
        candidates = [(x + 10, y - h / 2), (x - 10 - w, y - h / 2), (x - w / 2, y - 10 - h),
                      (x - w / 2, y + 10), (x + 8, y - 8 - h), (x - 8 - w, y - 8 - h),
                      (x + 8, y + 8), (x - 8 - w, y + 8)]
        best, best_cost = None, None
        for k, (lx, ly) in enumerate(candidates):
            rect = (lx, ly, lx + w, ly + h)
            outside = (max(0, left - lx) + max(0, lx + w - right)) * h \
                + (max(0, top - ly) + max(0, ly + h - bottom)) * w
            cost = 4 * outside + sum(overlap(rect, t) for t in taken) + 0.01 * k
            if best_cost is None or cost < best_cost:
                best, best_cost = rect, cost
        taken.append(best)
        canvas.text(best[0], best[1], name, BLACK, scale, "left")


def beta_scatter_chart(path, beta, names, groups=None, explained_ratio=None, title=None,
                       panel_size=460):
    """The paper's Fig. 3b: the models at their first β coordinates.

    Parameters
    ----------
    path : str
    beta : (s, n) float array
    names : list of str
    groups : (s,) int array, optional
        Colours the points by group.
    explained_ratio : (n,) float array, optional
        Shown in the axis labels.
    title : str, optional
    panel_size : int
        Side of each square panel, pixels.

    Returns
    -------
    Canvas
    """
    beta = np.asarray(beta, dtype=np.float64)
    if beta.ndim != 2 or len(beta) != len(names):
        raise ValueError(f"beta of shape {beta.shape} for {len(names)} names")
    n = beta.shape[1]
    cols = np.zeros((len(beta), 3))
    cols[:, :min(n, 3)] = beta[:, :3]

    def label(k):
        if explained_ratio is not None and k < len(explained_ratio):
            return f"beta{k + 1} ({100 * explained_ratio[k]:.1f}%)"
        return f"beta{k + 1}"

    pairs = [(0, 1)] + ([(0, 2)] if n >= 3 else [])
    margin_l, margin_r, margin_t, margin_b, gap = 70, 30, 80, 60, 90
    width = margin_l + len(pairs) * panel_size + (len(pairs) - 1) * gap + margin_r
    height = margin_t + panel_size + margin_b
    canvas = Canvas(width, height)
    canvas.text(width / 2, 12, title or "models in PCA space (first beta components)",
                BLACK, 2, "centre")
    for p, (a, b) in enumerate(pairs):
        left = margin_l + p * (panel_size + gap)
        _panel(canvas, (left, margin_t, left + panel_size, margin_t + panel_size),
               cols[:, a], cols[:, b], names, groups, label(a),
               label(b) if b < n else "beta2 (none: 1 component)")
    canvas.save(path)
    return canvas


def analysis_charts(directory, analysis, reference=0):
    """Both figures of a :class:`core.analysis.Analysis` into ``directory``.

    Returns
    -------
    dict
        ``{"distance_bars.png": path, "beta_scatter.png": path}``
    """
    import os

    ref = analysis.index(reference)
    names = analysis.names
    k = analysis.beta.shape[1]
    paths = {"distance_bars.png": os.path.join(directory, "distance_bars.png"),
             "beta_scatter.png": os.path.join(directory, "beta_scatter.png")}
    distance_bar_chart(paths["distance_bars.png"], names, analysis.distances[ref], names[ref],
                       analysis.groups,
                       title=f"distance to {names[ref]} ({analysis.descriptor}, {k} components)")
    beta_scatter_chart(paths["beta_scatter.png"], analysis.beta, names, analysis.groups,
                       analysis.pca.explained_ratio,
                       title=f"models in PCA space ({analysis.descriptor} descriptor)")
    return paths
