"""The gallery's layout: panel sizes, titles fitted to their panels (wrapped or cut), the camera framing
and where the colour bar goes."""

from __future__ import annotations

import math

import numpy as np


_TITLE_PX = (9, 18)  # title font sizes in pixels: the smallest still legible, the largest ever useful


TITLE_PAD = 4  # pixels between a subplot's top edge and its title, and again under the title


_BAR_ROOM = (0.07, 20)  # height kept for a colour bar: a fraction of the subplot plus pixels for labels


# trame floats its toolbar over the widget, 20 px from the top and left, 36 px tall and about 15
# controls of 40 px wide: the widget keeps a strip of this height free above the plot, is at least
# this wide and has at least this much plot height per row (a 300 px frame cut the toolbar off).
_TOOLBAR_PX = 72


_WIDGET_MIN_W = 680


_WIDGET_ROW_PX = 400


def widget_size(size: tuple[int, int], nrows: int) -> tuple[tuple[int, int], int]:
    """``((width, height), toolbar strip)`` in pixels of the interactive widget for a ``size`` picture
    of ``nrows`` rows: room for trame's toolbar above a plot at least 400 px tall per row."""
    width = max(int(size[0]), _WIDGET_MIN_W)
    return (width, max(int(size[1]), _WIDGET_ROW_PX * nrows) + _TOOLBAR_PX), _TOOLBAR_PX


def _title_font_range(cell_w: float, cell_h: float) -> tuple[int, int]:
    """``(smallest, largest)`` title font size in pixels for a ``cell_w`` x ``cell_h`` subplot."""
    lo, hi = _TITLE_PX
    # The largest size puts about 18 average characters across a subplot, and a line of title
    # takes at most a 14th of its height.
    return lo, max(lo, int(min(hi, max(11.0, 0.055 * cell_w), cell_h / 14)))


def _title_width(cell_w: float) -> float:
    """Pixels a title may use in a subplot ``cell_w`` wide: a margin on both sides keeps neighbouring
    titles apart."""
    return cell_w - 2 * max(3.0, 0.03 * cell_w)


def _ellipsize(text: str, fits) -> str:
    # Longest prefix that fits with "..." (ASCII: VTK's embedded fonts have no U+2026).
    for k in range(len(text) - 1, 0, -1):
        cand = text[:k].rstrip() + "..."
        if fits(cand):
            return cand
    return "..."


def _layout_title(title: str, width: float, measure, min_px: int, max_px: int) -> tuple[list[str], int]:
    """Lines and font size of a title that fits ``width`` pixels.

    Parameters
    ----------
    title : str
        The title; ``"\\n"`` forces line breaks, other whitespace runs count as one space.
    width : float
        Pixels available for the widest line.
    measure : callable
        ``measure(line, px) -> float``: width in pixels of one line of text at font size ``px``,
        from the renderer that will draw it.
    min_px, max_px : int
        Range of font sizes in pixels.

    Returns
    -------
    lines : list of str
        One line if it fits at 80 % of ``max_px`` or more, or if two lines would not be larger;
        else two lines cut at the most balanced space or punctuation; as a last resort, at
        ``min_px``, the lines that fit with the last one cut short by "...". Empty for no title.
    px : int
        Font size in pixels, the largest in ``[min_px, max_px]`` at which ``lines`` fit.
    """
    lines = [" ".join(line.split()) for line in title.splitlines()]
    lines = [line for line in lines if line]
    if not lines:
        return [], max_px

    def fits(ls, px):
        return all(measure(line, px) <= width for line in ls)

    sizes = range(max_px, min_px - 1, -1)
    if len(lines) > 1:  # the caller's own line breaks: only the size is free
        px = next((px for px in sizes if fits(lines, px)), None)
        if px is not None:
            return lines, px
        return [
            ln if fits([ln], min_px) else _ellipsize(ln, lambda c: fits([c], min_px)) for ln in lines
        ], min_px
    text = lines[0]
    one = next((px for px in sizes if fits([text], px)), None)
    if one is not None and one >= max(min_px, round(0.8 * max_px)):
        return [text], one
    # Cut after a space (dropped) or after punctuation (kept), e.g. "walk_fast" -> "walk_" "fast".
    cuts = []
    for i, c in enumerate(text[:-1]):
        if c == " " or c in ",;:/-_+|)":
            a, b = text[: i + (c != " ")].rstrip(), text[i + 1 :].lstrip()
            if a and b:
                cuts.append((a, b))
    if cuts:
        # The most balanced cut: widths grow in proportion to the font size, so one size ranks them.
        best = min(cuts, key=lambda ab: max(measure(ab[0], max_px), measure(ab[1], max_px)))
        two = next((px for px in sizes if fits(best, px)), None)
        if two is not None and (one is None or two > one):
            return list(best), two
    if one is not None:
        return [text], one
    # Last resort at the smallest size: the longest first line that fits, the rest cut short.
    firsts = [ab for ab in cuts if fits([ab[0]], min_px)]
    if firsts:
        a, b = firsts[-1]
        return [a, _ellipsize(b, lambda c: fits([c], min_px))], min_px
    return [_ellipsize(text, lambda c: fits([c], min_px))], min_px


def plan_panels(items, titles, frame, cell_w, cell_h, measure, bar_at):
    """Per subplot: title lines, font size (px), the fractions of the subplot height kept free at
    the top (title) and bottom (colour bar) and the (2, 3) bounds the camera frames.

    With ``frame="shared"`` every subplot gets the gallery's bounds and the largest top and bottom
    room, so that all cameras, hence all scales, are the same."""
    lo, hi = _title_font_range(cell_w, cell_h)
    plans = []
    for k, (it, title) in enumerate(zip(items, titles)):
        lines, px = _layout_title(str(title or ""), _title_width(cell_w), measure, lo, hi)
        top = (2 * TITLE_PAD + 1.25 * px * len(lines)) / cell_h if lines else 0.0
        bottom = (_BAR_ROOM[0] + _BAR_ROOM[1] / cell_h) if k == bar_at else 0.0
        pts = it["v"] if it["xyz"] is None else np.concatenate([it["v"], it["xyz"]])
        plans.append(
            dict(lines=lines, px=px, top=top, bottom=bottom, bounds=np.array([pts.min(0), pts.max(0)]))
        )
    if frame == "shared":
        allb = np.stack([p["bounds"] for p in plans])
        common = dict(
            top=max(p["top"] for p in plans),
            bottom=max(p["bottom"] for p in plans),
            bounds=np.array([allb[:, 0].min(0), allb[:, 1].max(0)]),
        )
        for p in plans:
            p.update(common)
    return plans


def bar_index(items) -> int | None:
    # The gallery's float colours share one range, so one colour bar, in the first subplot using it.
    return next((k for k, it in enumerate(items) if it["s"] is not None and not is_labels(it["s"])), None)


def fit_camera(bounds, direction, aspect, top=0.0, bottom=0.0, view_angle=30.0, margin=1.12):
    """Perspective camera along ``direction`` that frames the (2, 3) box ``bounds`` in a viewport of
    width / height ``aspect``, between the fractions ``top`` and ``bottom`` of its height kept free.

    Returns the focal point (3,), the distance, the up vector (3,) and the y of VTK's window centre
    that moves the picture into the free band."""
    centre = bounds.mean(0)
    up = np.array([0.0, 1.0, 0.0]) if abs(direction[1]) < 0.99 else np.array([0.0, 0.0, -1.0])
    right = np.cross(up, direction)
    right /= np.linalg.norm(right)
    up = np.cross(direction, right)
    corners = (
        np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        - centre
    )
    ty = math.tan(math.radians(view_angle) / 2)  # VTK's view angle is the vertical one
    room = max(1.0 - top - bottom, 0.2)
    # A corner at depth z towards the camera fits if |x| <= (d - z) ty aspect and |y| <= (d - z) ty
    # room: the free band spans 2 room of the viewport's [-1, 1] height.
    d = corners @ direction + np.maximum(
        np.abs(corners @ right) / (ty * aspect), np.abs(corners @ up) / (ty * room)
    )
    # The band is centred at bottom - top in [-1, 1]; VTK's window centre shifts the other way.
    return centre, max(float(d.max()) * margin, 1e-3), tuple(up), top - bottom


def is_labels(values: np.ndarray) -> bool:
    return values.dtype == bool or np.issubdtype(values.dtype, np.integer)
