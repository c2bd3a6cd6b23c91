"""trajectories.gif: frames that move, the statuses' colours, the speed-up of long runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image
from test_replay import _record

from swarm.results.animation import write_animation


def test_the_gif_animates_the_run(tmp_path: Path) -> None:
    written = write_animation(tmp_path, _record(), None, mp4=False)
    assert written == [tmp_path / "trajectories.gif"]
    gif = Image.open(written[0])
    assert gif.n_frames == 201  # 20 s at 10 frames per second, the last one included
    frames = []
    for k in (0, 100, 200):
        gif.seek(k)
        frames.append(np.asarray(gif.convert("RGB"), dtype=np.int16))
    assert np.mean(np.any(frames[0] != frames[1], axis=-1)) > 0.001  # the discs moved
    last = frames[2].reshape(-1, 3)
    green = np.array([0x2C, 0xA0, 0x2C])  # a1 arrived, a2 lost (red)
    red = np.array([0xD6, 0x27, 0x28])
    assert np.any(np.all(np.abs(last - green) <= 12, axis=1))
    assert np.any(np.all(np.abs(last - red) <= 12, axis=1))


def test_a_long_run_is_sped_up(tmp_path: Path) -> None:
    (gif,) = write_animation(tmp_path, _record(seconds=120.0), None, mp4=False, max_seconds=10)
    assert Image.open(gif).n_frames <= 10 * 10 + 1
