"""``trajectories.gif`` (and ``trajectories.mp4``): the run as an animation for slides and issues.

Drawn with matplotlib on an Agg canvas (no display): the map, the planned paths dashed, trails of
the last seconds, the discs coloured by status, red crosses where contacts began, and the
simulated time. The static picture is drawn once and only the moving artists are redrawn on it
per frame (blitting: several times faster than matplotlib's ``FuncAnimation`` writers, which
redraw the map every frame); Pillow writes the GIF, and ffmpeg the MP4 when ``imageio-ffmpeg``
(the ``video`` extra, which ships an ffmpeg binary) is installed, else the MP4 is skipped. A run
longer than ``max_seconds`` of animation is sped up (the title says by how much), so the GIF
stays small.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.grid import OccupancyGrid
from swarm.results.record import RunRecord
from swarm.results.replay import replay_data
from swarm.results.style import CONTACT_COLOUR, STATUS_COLOURS

__all__ = ["TRAJECTORIES_GIF", "TRAJECTORIES_MP4", "mp4_available", "write_animation"]

TRAJECTORIES_GIF = "trajectories.gif"
TRAJECTORIES_MP4 = "trajectories.mp4"


def mp4_available() -> bool:
    """Whether ``imageio-ffmpeg`` is installed (MP4 is written then)."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def _decode(agent: dict[str, Any], scale: float) -> tuple[np.ndarray, np.ndarray]:
    xs = np.cumsum(np.asarray(agent["x"], dtype=np.float64)) / scale
    ys = np.cumsum(np.asarray(agent["y"], dtype=np.float64)) / scale
    return xs, ys


def write_animation(
    out: Path,
    record: RunRecord,
    grid: OccupancyGrid | None,
    *,
    fps: int = 10,
    max_seconds: float = 20.0,
    trail: float = 5.0,
    dpi: int = 72,
    mp4: bool | None = None,
) -> list[Path]:
    """Write ``out/trajectories.gif`` (and ``out/trajectories.mp4`` when ``mp4``, by default
    when imageio-ffmpeg is installed); returns the files written."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from PIL import Image

    out = Path(out)
    data = replay_data(record, grid, min_dt=1.0 / fps)
    dt = float(data["dt"])  # type: ignore[arg-type]
    frames = int(data["frames"])  # type: ignore[call-overload]
    t0 = float(data["t0"])  # type: ignore[arg-type]
    scale = float(data["scale"])  # type: ignore[arg-type]
    agents: list[dict[str, Any]] = data["agents"]  # type: ignore[assignment]
    step = max(1, int(np.ceil((frames - 1) / (fps * max_seconds))))  # run frames per GIF frame
    shown = list(range(0, frames, step))
    if shown and shown[-1] != frames - 1:
        shown.append(frames - 1)
    speedup = step * dt * fps
    tracks = [_decode(a, scale) for a in agents]
    bounds: list[float] = data["bounds"]  # type: ignore[assignment]
    bx0, by0, bx1, by1 = bounds
    w, h = bx1 - bx0, by1 - by0
    fig = Figure(figsize=(6.0, max(2.0, 6.0 * h / max(w, 1e-6)) + 0.4), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.88))
    ax.set_xlim(bx0, bx1)
    ax.set_ylim(by0, by1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if grid is not None:
        cmap = ListedColormap(["white", "black"])
        ax.imshow(grid.occupied.astype(np.uint8), cmap=cmap, vmin=0, vmax=1, origin="lower",
                  extent=grid.extent, interpolation="nearest")  # fmt: skip
    for a in agents:
        if a.get("path"):
            p = np.asarray(a["path"])
            ax.plot(p[:, 0], p[:, 1], "--", lw=0.8, color="#1f77b4", alpha=0.45)
        if a.get("goal"):
            ax.plot(*a["goal"], marker="x", ms=5, color="#1f77b4", alpha=0.7)
    trails = LineCollection([], linewidths=1.2, colors="#495057", alpha=0.7)
    ax.add_collection(trails)
    radii = np.array([2.0 * float(a["r"]) for a in agents])
    discs = EllipseCollection(radii, radii, np.zeros(len(agents)), units="xy",
                              offsets=np.zeros((len(agents), 2)), offset_transform=ax.transData,
                              edgecolors="#212529", linewidths=0.6)  # fmt: skip
    ax.add_collection(discs)
    (marks,) = ax.plot([], [], "x", color=CONTACT_COLOUR, ms=7, mew=2)
    contacts = np.asarray([c[:3] for c in data["contacts"]], dtype=np.float64).reshape(-1, 3)  # type: ignore[attr-defined]
    title = fig.suptitle("", fontsize=10)
    trail_frames = max(1, round(trail / dt))
    name = f"{record.scenario} · {record.controller}"
    faster = f" · {speedup:.0f}x" if speedup > 1.5 else ""

    def status_at(a: dict[str, Any], t: float) -> str:
        s = "running"
        for ts, st in a["status"]:
            if t + 1e-9 >= ts:
                s = st
        return str(s)

    def update(f: int) -> tuple[Any, ...]:
        t = t0 + f * dt
        pos, colours, sizes, segs = [], [], [], []
        for a, (xs, ys) in zip(agents, tracks, strict=True):
            k = f - int(a["first"])
            if k < 0 or len(xs) == 0:
                continue
            k = min(k, len(xs) - 1)
            pos.append((xs[k], ys[k]))
            colours.append(STATUS_COLOURS.get(status_at(a, t), "#7f7f7f"))
            sizes.append(2.0 * float(a["r"]))
            j = max(0, k - trail_frames)
            if k > j:
                segs.append(np.column_stack([xs[j : k + 1], ys[j : k + 1]]))
        discs.set_offsets(np.asarray(pos).reshape(-1, 2))
        discs.set_widths(sizes)  # diameters [m]
        discs.set_heights(sizes)
        discs.set_angles(np.zeros(len(sizes)))
        discs.set_facecolor(colours)
        trails.set_segments(segs)
        seen = contacts[contacts[:, 0] <= t + 1e-9]
        marks.set_data(seen[:, 1], seen[:, 2])
        title.set_text(f"{name} · t = {t:5.1f} s{faster}")
        return discs, trails, marks, title

    animated = (discs, trails, marks, title)
    for artist in animated:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)  # type: ignore[attr-defined]
    if mp4 is None:
        mp4 = mp4_available()
    written: list[Path] = []
    video = None
    if mp4:
        import imageio_ffmpeg

        width, height = canvas.get_width_height()
        mp4_path = out / TRAJECTORIES_MP4
        video = imageio_ffmpeg.write_frames(str(mp4_path), (width, height), fps=fps,
                                            macro_block_size=1, quality=7)  # fmt: skip
        video.send(None)
    images: list[Image.Image] = []
    for f in shown:
        canvas.restore_region(background)  # type: ignore[attr-defined]
        for artist in update(f):
            fig.draw_artist(artist)
        rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[attr-defined]
        rgb = np.ascontiguousarray(rgba[..., :3])
        frame_img = Image.fromarray(rgb)
        if not images:  # one palette for every frame: the first frame's, plus every status
            own = frame_img.quantize(colors=48, method=Image.Quantize.MEDIANCUT)
            colours = list(own.getpalette() or [])[: 3 * 48]
            for col in [*STATUS_COLOURS.values(), CONTACT_COLOUR]:
                colours += [int(col[j : j + 2], 16) for j in (1, 3, 5)]
            palette = Image.new("P", (1, 1))
            palette.putpalette(colours + colours[:3] * (256 - len(colours) // 3))
        images.append(frame_img.quantize(palette=palette, dither=Image.Dither.NONE))
        if video is not None:
            video.send(rgb.tobytes())
    gif = out / TRAJECTORIES_GIF
    duration = [round(1000 / fps)] * len(images)
    duration[-1] = 2000  # hold the last frame
    images[0].save(gif, save_all=True, append_images=images[1:], duration=duration, loop=0,
                   optimize=False, disposal=1)  # fmt: skip
    written.append(gif)
    if video is not None:
        video.close()
        written.append(mp4_path)
    return written
