"""load_map for every format, exact cells and orientation; every error names the file; the
bundled maps load and have the properties maps/SOURCE.md promises."""

from __future__ import annotations

import hashlib
import importlib.util
import re
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image
from scipy import ndimage

from swarm import load_map
from swarm.core.grid import MapError, OccupancyGrid
from swarm.core.maps import save_map_png

MAPS = Path(__file__).resolve().parent.parent / "maps"


def _png(path: Path, pixels: NDArray[np.uint8], mode: str | None = None) -> Path:
    Image.fromarray(pixels, mode=mode).save(path)
    return path


def _yaml(path: Path, body: str) -> Path:
    path.write_text(body, encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------ images
def test_png_orientation_top_left_pixel_is_last_row(tmp_path: Path) -> None:
    px = np.full((2, 3), 255, dtype=np.uint8)  # image rows: 2, columns: 3
    px[0, 0] = 0  # top-left
    px[1, 2] = 0  # bottom-right
    g = load_map(_png(tmp_path / "m.png", px))
    expected = np.zeros((2, 3), dtype=bool)
    expected[1, 0] = True  # occupied[H-1, 0]
    expected[0, 2] = True
    assert np.array_equal(g.occupied, expected)
    assert g.resolution == 1.0
    assert g.origin == (0.0, 0.0)
    assert g.source == str(tmp_path / "m.png")
    assert not bool(g.is_free([0.5, 1.5]))  # the top-left square in the world frame
    assert bool(g.is_free([0.5, 0.5]))


def test_png_threshold_is_half_intensity(tmp_path: Path) -> None:
    px = np.array([[0, 127, 128, 255]], dtype=np.uint8)
    g = load_map(_png(tmp_path / "t.png", px))
    assert g.occupied[0].tolist() == [True, True, False, False]


def test_png_resolution_and_origin(tmp_path: Path) -> None:
    px = np.full((4, 5), 255, dtype=np.uint8)
    px[0, 4] = 0
    g = load_map(_png(tmp_path / "m.png", px), resolution=0.1, origin=(2.0, -1.0))
    assert g.resolution == 0.1
    assert g.origin == (2.0, -1.0)
    assert g.extent == pytest.approx((2.0, 2.5, -1.0, -0.6))
    assert not bool(g.is_free([2.45, -0.65]))  # top-right pixel
    assert bool(g.is_free([2.05, -0.95]))


def test_rgb_uses_channel_mean(tmp_path: Path) -> None:
    px = np.array([[[255, 0, 0], [255, 255, 0], [0, 0, 0], [255, 255, 255]]], dtype=np.uint8)
    g = load_map(_png(tmp_path / "c.png", px))
    # red: mean 85 -> occupied; yellow: 170 -> free
    assert g.occupied[0].tolist() == [True, False, True, False]


def test_alpha_transparent_is_free(tmp_path: Path) -> None:
    px = np.zeros((1, 4, 4), dtype=np.uint8)  # all black
    px[0, :, 3] = [255, 0, 200, 60]  # opaque, transparent, mostly opaque, mostly transparent
    g = load_map(_png(tmp_path / "a.png", px, "RGBA"))
    assert g.occupied[0].tolist() == [True, False, True, False]
    la = np.stack([np.zeros((1, 2), np.uint8), np.array([[255, 0]], np.uint8)], axis=-1)
    assert load_map(_png(tmp_path / "la.png", la, "LA")).occupied[0].tolist() == [True, False]


def test_palette_with_transparency(tmp_path: Path) -> None:
    img = Image.new("P", (3, 1))
    img.putpalette([0, 0, 0, 255, 255, 255] + [0] * 762)
    img.putpixel((0, 0), 0)
    img.putpixel((1, 0), 1)
    img.putpixel((2, 0), 0)
    path = tmp_path / "p.png"
    img.save(path, transparency=bytes([255, 255] + [255] * 254))  # index 0 opaque, 1 opaque
    assert load_map(path).occupied[0].tolist() == [True, False, True]
    img.save(path, transparency=0)  # index 0 (black) fully transparent -> free
    assert load_map(path).occupied[0].tolist() == [False, False, False]


def test_sixteen_bit_and_one_bit_and_pgm(tmp_path: Path) -> None:
    px16 = np.array([[0, 30000, 40000, 65535]], dtype=np.uint16)
    img = Image.fromarray(px16)
    assert img.mode.startswith("I;16")
    img.save(tmp_path / "d.png")
    assert load_map(tmp_path / "d.png").occupied[0].tolist() == [True, True, False, False]
    bw = Image.new("1", (2, 1), 1)
    bw.putpixel((1, 0), 0)
    bw.save(tmp_path / "b.pbm")
    assert load_map(tmp_path / "b.pbm").occupied[0].tolist() == [False, True]
    px = np.array([[0, 255], [255, 255]], dtype=np.uint8)
    Image.fromarray(px).save(tmp_path / "g.pgm")
    assert load_map(tmp_path / "g.pgm").occupied.tolist() == [[False, False], [True, False]]


def test_save_map_png_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    occ = rng.random((7, 9)) < 0.3
    occ[0, 0] = False
    save_map_png(OccupancyGrid(occ), tmp_path / "r.png")
    back = load_map(tmp_path / "r.png")
    assert np.array_equal(back.occupied, occ)
    # top image row = top of the map
    top = np.asarray(Image.open(tmp_path / "r.png"))[0]
    assert np.array_equal(top == 0, occ[-1])


# ---------------------------------------------------------------------------------- ROS yaml
def _gray_row(tmp_path: Path, values: list[int], name: str = "img.png") -> Path:
    return _png(tmp_path / name, np.array([values], dtype=np.uint8))


def test_yaml_thresholds_and_unknown_is_occupied(tmp_path: Path) -> None:
    # p = (255 - v) / 255: v=255 -> 0, v=200 -> 0.216, v=100 -> 0.608, v=0 -> 1
    _gray_row(tmp_path, [255, 200, 100, 0])
    y = _yaml(
        tmp_path / "m.yaml",
        "image: img.png\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.9\nfree_thresh: 0.3\n",
    )
    g = load_map(y)
    # free (p < 0.3), free, unknown (-> occupied), occupied (p > 0.9)
    assert g.occupied[0].tolist() == [False, False, True, True]
    assert g.resolution == 0.5
    assert g.origin == (1.0, 2.0)
    assert g.source == str(y)


def test_yaml_threshold_is_strict(tmp_path: Path) -> None:
    # v=51 -> p = 204/255 = 0.8 exactly: not > 0.8 and not < 0.8 -> unknown -> occupied
    # v=52 -> p = 0.796 < 0.8 -> free (free_thresh = occupied_thresh = 0.8 leaves no unknown band)
    _gray_row(tmp_path, [51, 52, 255])
    y = _yaml(
        tmp_path / "m.yaml",
        "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n"
        "occupied_thresh: 0.8\nfree_thresh: 0.8\n",
    )
    assert load_map(y).occupied[0].tolist() == [True, False, False]


def test_yaml_negate(tmp_path: Path) -> None:
    # negate: p = v / 255: v=20 -> 0.078 free, v=200 -> 0.784 unknown, v=250 -> 0.98 occupied
    _gray_row(tmp_path, [20, 200, 250])
    body = (
        "image: img.png\nresolution: 1.0\norigin: [0, 0, 0]\n"
        "occupied_thresh: 0.9\nfree_thresh: 0.5\n"
    )
    y = _yaml(tmp_path / "n.yaml", body + "negate: 1\n")
    assert load_map(y).occupied[0].tolist() == [False, True, True]
    y = _yaml(tmp_path / "p.yaml", body + "negate: false\n")
    assert load_map(y).occupied[0].tolist() == [True, False, False]


def test_yaml_defaults_and_orientation(tmp_path: Path) -> None:
    px = np.full((3, 2), 255, dtype=np.uint8)
    px[0, 0] = 0
    _png(tmp_path / "img.png", px)
    g = load_map(_yaml(tmp_path / "m.yml", "image: img.png\nresolution: 0.1\norigin: [0, 0, 0]\n"))
    expected = np.zeros((3, 2), dtype=bool)
    expected[2, 0] = True
    assert np.array_equal(g.occupied, expected)


def test_yaml_alpha_trinary_and_scale(tmp_path: Path) -> None:
    # white pixels: opaque, fully transparent
    px = np.full((1, 2, 4), 255, dtype=np.uint8)
    px[0, 1, 3] = 0
    _png(tmp_path / "img.png", px, "RGBA")
    head = "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n"
    # trinary averages alpha in: (255*3 + 0)/4 = 191.25 -> p = 0.25 -> unknown -> occupied
    assert load_map(_yaml(tmp_path / "t.yaml", head)).occupied[0].tolist() == [False, True]
    # scale: colour only, but a non-opaque pixel is unknown -> occupied
    y = _yaml(tmp_path / "s.yaml", head + "mode: scale\n")
    assert load_map(y).occupied[0].tolist() == [False, True]


def test_yaml_scale_and_raw_modes(tmp_path: Path) -> None:
    _gray_row(tmp_path, [255, 150, 0])  # p = 0, 0.41 (between thresholds), 1
    head = "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n"
    y = _yaml(tmp_path / "s.yaml", head + "mode: scale\n")
    assert load_map(y).occupied[0].tolist() == [False, True, True]
    # raw: the shade is the occupancy in percent; > 100 is unknown
    _gray_row(tmp_path, [0, 10, 19, 20, 100, 255], "raw.png")
    y = _yaml(tmp_path / "r.yaml", "image: raw.png\nresolution: 1\norigin: [0, 0, 0]\nmode: raw\n")
    assert load_map(y).occupied[0].tolist() == [False, False, False, True, True, True]


def test_yaml_image_relative_to_yaml_and_absolute(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    _gray_row(tmp_path / "sub", [0, 255])
    y = _yaml(tmp_path / "sub" / "m.yaml", "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n")
    assert load_map(y).occupied[0].tolist() == [True, False]
    absolute = tmp_path / "sub" / "img.png"
    y2 = _yaml(tmp_path / "a.yaml", f"image: {absolute}\nresolution: 1\norigin: [0, 0, 0]\n")
    assert load_map(y2).occupied[0].tolist() == [True, False]


# ------------------------------------------------------------------------------ MovingAI .map
def _movingai(path: Path, rows: list[str], newline: str = "\n", header: str | None = None) -> Path:
    h, w = len(rows), len(rows[0]) if rows else 0
    head = header if header is not None else f"type octile\nheight {h}\nwidth {w}\nmap\n"
    path.write_bytes((head + "\n".join(rows) + "\n").replace("\n", newline).encode("ascii"))
    return path


def test_movingai_cells_and_corner_convention(tmp_path: Path) -> None:
    rows = ["@..T", ".G.S", "..W.", "O..."]
    g = load_map(_movingai(tmp_path / "m.map", rows))
    h = len(rows)
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            assert g.occupied[h - 1 - r, c] == (ch not in ".GS"), (c, r, ch)
            # cell (c, r) is the square [c, c+1] x [H-r-1, H-r]
            assert bool(g.is_free([c + 0.5, h - r - 0.5])) == (ch in ".GS")
    # MovingAI corner (x, y) is the world point (x, H - y): corner (1, 1) touches free cells
    assert np.allclose(g.corner_to_world([1, h - 1]), [1.0, h - 1.0])
    assert g.resolution == 1.0


def test_movingai_crlf_resolution_origin(tmp_path: Path) -> None:
    rows = [".@", ".."]
    lf = load_map(_movingai(tmp_path / "lf.map", rows))
    crlf = load_map(_movingai(tmp_path / "crlf.map", rows, "\r\n"), resolution=0.5, origin=(1, 1))
    assert np.array_equal(lf.occupied, crlf.occupied)
    assert crlf.resolution == 0.5
    assert crlf.origin == (1.0, 1.0)
    assert lf.occupied.tolist() == [[False, False], [False, True]]


def test_movingai_width_height_in_either_order(tmp_path: Path) -> None:
    p = _movingai(
        tmp_path / "m.map", ["...", ".@."], header="type octile\nwidth 3\nheight 2\nmap\n"
    )
    assert load_map(p).occupied.shape == (2, 3)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("", "empty file"),
        ("type tile\nheight 1\nwidth 1\nmap\n.\n", r"m\.map:1: type: expected `type octile`"),
        ("type octile\nheight x\nwidth 1\nmap\n.\n", r"m\.map:2: height: must be a positive"),
        ("type octile\nheight 0\nwidth 1\nmap\n", r"m\.map:2: height"),
        ("type octile\nheight 1\nlength 1\nmap\n.\n", r"m\.map:3: expected `height H`"),
        ("type octile\nheight 1\nheight 1\nmap\n.\n", r"m\.map:3:"),
        ("type octile\nheight 1\nwidth 1\nmaps\n.\n", r"m\.map:4: expected `map`"),
        ("type octile\nheight 1\n", r"m\.map:3: file ends before the header"),
        ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", r"only 2 map rows"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n.\n", r"m\.map:6: map row 1 has 1 characters"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", r"m\.map:6: height: .*more map rows"),
        (
            "type octile\nheight 1\nwidth 3\nmap\n.x.\n",
            r"m\.map:5: unknown terrain .*'x'.*column 1",
        ),
        ("type octile\nheight 1\nwidth 2\nmap\n@T\n", r"no free cell"),
    ],
)
def test_movingai_errors_name_file_and_line(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "m.map"
    path.write_text(content, encoding="ascii")
    with pytest.raises(MapError, match=match) as info:
        load_map(path)
    assert str(path) in str(info.value)


def test_movingai_non_ascii(tmp_path: Path) -> None:
    path = tmp_path / "m.map"
    path.write_bytes(b"type octile\nheight 1\nwidth 1\nmap\n\xc3\xa9\n")
    with pytest.raises(MapError, match=r"m\.map:5: non-ASCII"):
        load_map(path)


# ------------------------------------------------------------------------------------ errors
@pytest.mark.parametrize("name", ["missing.png", "missing.map", "missing.yaml", "missing.pgm"])
def test_missing_file(tmp_path: Path, name: str) -> None:
    with pytest.raises(MapError, match="no such file") as info:
        load_map(tmp_path / name)
    assert str(tmp_path / name) in str(info.value)


def test_directory_instead_of_file(tmp_path: Path) -> None:
    for name in ("dir.png", "dir.map", "dir.yaml"):
        (tmp_path / name).mkdir()
        with pytest.raises(MapError, match="directory") as info:
            load_map(tmp_path / name)
        assert name in str(info.value)


def test_unknown_suffix_lists_supported(tmp_path: Path) -> None:
    path = tmp_path / "m.txt"
    path.write_text("x")
    with pytest.raises(MapError, match=r"unknown map suffix '\.txt'") as info:
        load_map(path)
    for suffix in (".map", ".yaml", ".png", ".pgm"):
        assert suffix in str(info.value)
    assert str(path) in str(info.value)


def test_corrupt_and_truncated_image(tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"this is not a png at all")
    with pytest.raises(MapError, match=r"bad\.png"):
        load_map(bad)
    good = _png(
        tmp_path / "good.png", np.random.default_rng(0).integers(0, 256, (64, 64), np.uint8)
    )
    cut = tmp_path / "cut.png"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(MapError, match=r"cut\.png.*corrupt"):
        load_map(cut)


def test_image_without_free_cell(tmp_path: Path) -> None:
    path = _png(tmp_path / "black.png", np.zeros((3, 3), dtype=np.uint8))
    with pytest.raises(MapError, match=r"black\.png: the map has no free cell"):
        load_map(path)


@pytest.mark.parametrize("resolution", [0.0, -0.1, float("nan"), float("inf"), True, "0.1"])
def test_bad_resolution_argument(tmp_path: Path, resolution: object) -> None:
    path = _png(tmp_path / "m.png", np.full((2, 2), 255, np.uint8))
    with pytest.raises(MapError, match=r"m\.png: resolution: must be a positive number"):
        load_map(path, resolution=resolution)  # type: ignore[arg-type]
    with pytest.raises(MapError, match=r"m\.map: resolution"):
        load_map(_movingai(tmp_path / "m.map", [".."]), resolution=resolution)  # type: ignore[arg-type]


@pytest.mark.parametrize("origin", [(0.0,), (0.0, 1.0, 2.0), (float("nan"), 0.0), ("a", 0), 3.0])
def test_bad_origin_argument(tmp_path: Path, origin: object) -> None:
    path = _png(tmp_path / "m.png", np.full((2, 2), 255, np.uint8))
    with pytest.raises(MapError, match=r"m\.png: origin: must be two finite numbers"):
        load_map(path, origin=origin)  # type: ignore[arg-type]


def test_yaml_refuses_resolution_and_origin_arguments(tmp_path: Path) -> None:
    _gray_row(tmp_path, [255])
    y = _yaml(tmp_path / "m.yaml", "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(
        MapError, match=r"m\.yaml: resolution: the yaml has its own resolution; remove `resolution`"
    ):
        load_map(y, resolution=0.1)
    with pytest.raises(
        MapError, match=r"m\.yaml: origin: the yaml has its own origin; remove `origin`"
    ):
        load_map(y, origin=(0.0, 0.0))


_OK = {"image": "img.png", "resolution": "1.0", "origin": "[0, 0, 0]"}


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ({"resolutoin": "1.0"}, r"resolutoin: unknown key \(did you mean 'resolution'\?\)"),
        (
            {"occupied_threshold": "0.6"},
            r"occupied_threshold: unknown key \(did you mean 'occupied_thresh'\?\)",
        ),
        ({"zzz": "1"}, r"zzz: unknown key \(known keys: image, resolution"),
        ({"image": None}, r"image: missing required key"),
        ({"origin": None}, r"origin: missing required key"),
        ({"resolution": None}, r"resolution: missing required key"),
        ({"resolution": "0"}, r"resolution: must be a positive number"),
        ({"resolution": "-0.05"}, r"resolution: must be a positive number"),
        ({"resolution": "fast"}, r"resolution: must be a positive number"),
        ({"image": "''"}, r"image: must be a file name"),
        ({"image": "[a, b]"}, r"image: must be a file name"),
        ({"origin": "[0, 0]"}, r"origin: must be \[x, y, yaw\]"),
        ({"origin": "[0, 0, .nan]"}, r"origin: must be \[x, y, yaw\]"),
        ({"origin": "[0, 0, 0.5]"}, r"origin: yaw 0.5 rad: rotated maps are not supported"),
        ({"negate": "2"}, r"negate: must be 0 or 1"),
        ({"occupied_thresh": "1.5"}, r"occupied_thresh: must be a number in \[0, 1\]"),
        ({"free_thresh": "high"}, r"free_thresh: must be a number in \[0, 1\]"),
        (
            {"free_thresh": "0.8", "occupied_thresh": "0.6"},
            r"free_thresh: free_thresh 0.8 is above",
        ),
        ({"mode": "trinay"}, r"mode: unknown mode 'trinay' \(did you mean 'trinary'\?\)"),
        ({"image": "nothere.png"}, r"nothere\.png \(image of .*m\.yaml\): no such file"),
    ],
)
def test_yaml_bad_fields(tmp_path: Path, override: dict[str, str | None], match: str) -> None:
    _gray_row(tmp_path, [0, 255])
    fields = {**_OK, **override}
    body = "".join(f"{k}: {v}\n" for k, v in fields.items() if v is not None)
    y = _yaml(tmp_path / "m.yaml", body)
    with pytest.raises(MapError, match=match) as info:
        load_map(y)
    assert str(y) in str(info.value)


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("", r"m\.yaml: empty map yaml"),
        ("- image\n- resolution\n", r"m\.yaml: a map yaml must be a mapping"),
        ("image: img.png\nresolution: [1\n", r"m\.yaml:\d+: invalid YAML"),
    ],
)
def test_yaml_bad_documents(tmp_path: Path, body: str, match: str) -> None:
    with pytest.raises(MapError, match=match):
        load_map(_yaml(tmp_path / "m.yaml", body))


def test_yaml_image_corrupt_and_all_occupied(tmp_path: Path) -> None:
    (tmp_path / "img.png").write_bytes(b"garbage")
    y = _yaml(tmp_path / "m.yaml", "image: img.png\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"img\.png \(image of .*m\.yaml\)"):
        load_map(y)
    _gray_row(tmp_path, [0, 0])
    with pytest.raises(MapError, match=r"m\.yaml: the map has no free cell"):
        load_map(y)


def test_map_error_is_input_error() -> None:
    from swarm.core.errors import InputError

    assert issubclass(MapError, InputError)


# ------------------------------------------------------------------------------ bundled maps
def _make_maps() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_maps", MAPS / "make_maps.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SYNTHETIC = ["paper_fig2.png", "open.png", "corridor.png", "doorway.png", "crossing.png"]
MOVINGAI = {
    "warehouse-10-20-10-2-1.map": (161, 63),
    "room-32-32-4.map": (32, 32),
    "den312d.map": (65, 81),
    "empty-32-32.map": (32, 32),
}


@pytest.mark.parametrize("name", SYNTHETIC)
def test_synthetic_map_matches_generator(name: str) -> None:
    grid = load_map(MAPS / name, resolution=0.1)
    expected = _make_maps().MAPS[name]()
    assert np.array_equal(grid.occupied, expected)
    # an outer wall 0.2 m thick on every map
    assert grid.occupied[:2].all() and grid.occupied[-2:].all()
    assert grid.occupied[:, :2].all() and grid.occupied[:, -2:].all()


@pytest.mark.parametrize(("name", "size"), list(MOVINGAI.items()))
def test_movingai_bundled_maps_load(name: str, size: tuple[int, int]) -> None:
    grid = load_map(MAPS / name)
    assert (grid.width, grid.height) == size
    assert 0.0 < grid.free_fraction <= 1.0


def test_movingai_files_match_source_md_hashes() -> None:
    table = (MAPS / "SOURCE.md").read_text(encoding="utf-8")
    rows = re.findall(r"\| `([^`/]+\.(?:map|scen))` \|.*\| (\d+) \| `([0-9a-f]{64})` \|", table)
    assert {Path(r[0]).name for r in rows} == set(MOVINGAI) | {
        "warehouse-10-20-10-2-1-random-1.scen",
        "room-32-32-4-random-1.scen",
        "den312d.map.scen",
    }
    for rel, size, digest in rows:
        data = (MAPS / rel).read_bytes()
        assert len(data) == int(size), rel
        assert hashlib.sha256(data).hexdigest() == digest, rel


def test_movingai_scen_start_goal_cells_are_free() -> None:
    """The .scen files use (column, row) from the upper-left: both ends are free cells."""
    for scen, mapname in [
        ("den312d.map.scen", "den312d.map"),
        ("room-32-32-4-random-1.scen", "room-32-32-4.map"),
        ("warehouse-10-20-10-2-1-random-1.scen", "warehouse-10-20-10-2-1.map"),
    ]:
        grid = load_map(MAPS / mapname)
        lines = [ln for ln in (MAPS / scen).read_text().splitlines()[1:] if ln]
        cols = np.array([ln.split()[4:8] for ln in lines], dtype=np.int64)
        h = grid.height
        for c, r in ((cols[:, 0], cols[:, 1]), (cols[:, 2], cols[:, 3])):
            assert not grid.occupied[h - 1 - r, c].any(), scen
        assert int(lines[0].split()[2]) == grid.width


def test_corridor_yaml_equals_png() -> None:
    y = load_map(MAPS / "corridor.yaml")
    p = load_map(MAPS / "corridor.png", resolution=0.1)
    assert np.array_equal(y.occupied, p.occupied)
    assert (y.resolution, y.origin) == (0.1, (0.0, 0.0))


def _components(grid: OccupancyGrid) -> int:
    _, n = ndimage.label(~grid.occupied)
    return int(n)


PAPER_FIG2_AGENTS = [  # copied from maps/SOURCE.md
    ((1.0, 9.0), (19.0, 11.0)),
    ((10.0, 1.0), (10.0, 19.0)),
    ((19.0, 9.0), (1.0, 11.0)),
]


def test_paper_fig2_agents_see_their_goals_and_meet_at_the_centre() -> None:
    grid = load_map(MAPS / "paper_fig2.png", resolution=0.1)
    inflated = grid.inflate(0.3)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    for start, goal in PAPER_FIG2_AGENTS:
        s, g = np.array(start), np.array(goal)
        segment = s + t * (g - s)
        assert inflated.is_free(segment).all(), (start, goal)
        # the segment passes through (10, 10) ...
        u, v = g - s, np.array([10.0, 10.0]) - s
        d = abs(u[0] * v[1] - u[1] * v[0]) / np.linalg.norm(u)
        assert d < 1e-9
        # ... about 9 m from the start, so equal-speed agents get there together
        assert 9.0 <= np.linalg.norm(np.array([10.0, 10.0]) - s) <= 9.06
    # the central square is open
    assert grid.is_free(
        np.stack(np.meshgrid(np.arange(6.05, 14, 0.1), [10.0]), -1).reshape(-1, 2)
    ).all()
    assert _components(inflated) == 1


def test_doorway_fits_exactly_one_robot() -> None:
    grid = load_map(MAPS / "doorway.png", resolution=0.1)
    assert _components(grid) == 1
    assert _components(grid.inflate(0.3)) == 1  # a 0.3 m robot passes the 0.9 m door
    assert _components(grid.inflate(0.46)) == 2  # a 0.46 m robot (0.92 m wide) does not
    door = ~grid.occupied[:, 82:84]  # the wall column x in [8.2, 8.4]
    assert door.all(axis=1).sum() == 9  # 0.9 m
    assert np.flatnonzero(door.all(axis=1)).tolist() == list(range(38, 47))


def test_corridor_lets_two_robots_pass() -> None:
    grid = load_map(MAPS / "corridor.png", resolution=0.1)
    assert (grid.width * 0.1, grid.height * 0.1) == pytest.approx((20.4, 2.4))
    band = ~grid.inflate(0.3).occupied[:, 100]
    # free band for robot centres [m]: two 0.3 m robots side by side need centres 0.6 m apart
    assert band.sum() * 0.1 >= 0.6


def test_open_and_crossing_connected() -> None:
    open_ = load_map(MAPS / "open.png", resolution=0.1)
    assert open_.occupied[2:-2, 2:-2].sum() == 0
    crossing = load_map(MAPS / "crossing.png", resolution=0.1)
    assert _components(crossing.inflate(0.3)) == 1
    assert crossing.is_free([[10.0, 10.0], [1.0, 10.0], [10.0, 19.0]]).all()
    assert not crossing.is_free([5.0, 5.0])
