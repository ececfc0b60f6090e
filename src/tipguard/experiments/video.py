"""The run's video with its wheel loads on it.

Each frame of the offscreen rendering gets a panel in its top-left corner:

- one bar per wheel FL, FR, RR, RL, its height the ground-truth normal load N_i [kN] on a
  fixed scale (the run's largest load), with the margin TOF_min drawn across;
- each bar coloured by its margin N_i − TOF_min: green above the warning band
  (≥ ``WARN_BAND_N``), amber inside it, red below the margin, dark red when the wheel
  carries no load;
- the time [s], the supervisor's level (``ok``, ``warn``, ``limit``, ``fault``) and the
  limiting wheel.

The frames are taken every ``frame_every`` control steps from the first one, so frame j
shows step j · frame_every of the log. Pillow (a dependency of matplotlib and imageio)
draws the panel.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tipguard.physics.loads import WHEEL_NAMES

#: Above the margin by at least this much, a wheel's bar is green [N].
WARN_BAND_N = 1500.0
_GREEN, _AMBER, _RED, _DARK_RED = (40, 170, 60), (240, 170, 20), (220, 40, 30), (110, 0, 0)
_MARGIN_COLOUR = (90, 0, 140)
#: Panel geometry [px]: top-left corner, bar size and spacing.
PANEL_ORIGIN = (10, 10)
BAR_WIDTH, BAR_GAP, BAR_HEIGHT = 26, 10, 120
_LEVEL_COLOURS: Mapping[str, tuple[int, int, int]] = {
    "ok": _GREEN, "warn": _AMBER, "limit": _RED, "fault": _DARK_RED,
}


def margin_colour(load_n: float, margin_n: float) -> tuple[int, int, int]:
    """Bar colour of a wheel carrying ``load_n`` [N] against the margin ``margin_n`` [N]."""
    if load_n < 1.0:
        return _DARK_RED
    if load_n < margin_n:
        return _RED
    if load_n < margin_n + WARN_BAND_N:
        return _AMBER
    return _GREEN


def annotate_frame(
    frame: NDArray[np.uint8], loads_n: Sequence[float], margin_n: float, scale_n: float,
    time_s: float, level: str, limiting: str,
) -> NDArray[np.uint8]:
    """The frame with the load panel drawn on it (a new array, same shape).

    Bar i spans ``BAR_HEIGHT`` pixels for ``scale_n`` [N]; the margin line sits at
    ``margin_n`` [N] on the same scale.
    """
    from PIL import Image, ImageDraw, ImageFont  # deferred: only a video needs it

    image = Image.fromarray(np.asarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(image, "RGBA")
    font = ImageFont.load_default(size=13)
    x0, y0 = PANEL_ORIGIN
    left0 = x0 + 44
    width = left0 - x0 + 4 * (BAR_WIDTH + BAR_GAP) + 6
    base = y0 + 44 + BAR_HEIGHT
    draw.rectangle((x0, y0, x0 + width, base + 22), fill=(255, 255, 255, 210))
    draw.text((x0 + 6, y0 + 4), f"t = {time_s:5.2f} s", fill=(0, 0, 0), font=font)
    draw.text((x0 + 6, y0 + 20), f"{level or '-'} · limiting {limiting}",
              fill=_LEVEL_COLOURS.get(level, (0, 0, 0)), font=font)
    scale = max(float(scale_n), 1.0)
    for j, name in enumerate(WHEEL_NAMES):
        left = left0 + j * (BAR_WIDTH + BAR_GAP)
        load = float(loads_n[j])
        top = base - max(2.0, BAR_HEIGHT * min(max(load, 0.0), scale) / scale)
        draw.rectangle((left, top, left + BAR_WIDTH, base), fill=margin_colour(load, margin_n))
        draw.text((left + 4, base + 4), name, fill=(0, 0, 0), font=font)
    y_margin = base - BAR_HEIGHT * min(margin_n, scale) / scale
    draw.line((left0 - 4, y_margin, x0 + width - 2, y_margin), fill=_MARGIN_COLOUR, width=2)
    draw.text((x0 + 6, y_margin - 7), f"{margin_n / 1e3:.1f}", fill=_MARGIN_COLOUR, font=font)
    draw.text((x0 + 6, base - BAR_HEIGHT - 7), f"{scale / 1e3:.0f} kN", fill=(0, 0, 0),
              font=font)
    return np.asarray(image)


def annotated_frames(
    frames: Sequence[NDArray[np.uint8]], log: Mapping[str, NDArray], margin_n: float,
    frame_every: int,
) -> list[NDArray[np.uint8]]:
    """Every frame with the panel of the log step it shows."""
    loads = np.asarray(log["loads"], dtype=float)
    if loads.size == 0:
        return list(frames)
    scale = float(np.max(loads))
    out = []
    for j, frame in enumerate(frames):
        k = min(j * frame_every, loads.shape[0] - 1)
        wheel = int(log["limiting_wheel"][k])
        out.append(annotate_frame(frame, loads[k], margin_n, scale, float(log["time"][k]),
                                  str(log["level"][k]), WHEEL_NAMES[wheel]))
    return out


def write_video(frames: Sequence[NDArray[np.uint8]], path: str | Path, fps: int = 25) -> Path:
    """MP4 through imageio-ffmpeg (libx264)."""
    import imageio.v2 as imageio  # deferred: only a video needs it

    path = Path(path)
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                            macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame, dtype=np.uint8))
    return path
