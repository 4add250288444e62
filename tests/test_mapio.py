
import cv2
import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.mapio import MapFormatError, load_map, save_map

def _grid(seed=0, shape=(23, 37)):
    rng = np.random.default_rng(seed)
    return rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8), size=shape)


def _write(tmp_path, pixels, **fields):
    cv2.imwrite(str(tmp_path / "m.pgm"), np.asarray(pixels, dtype=np.uint8))
    doc = {"image": "m.pgm", "resolution": 0.05, "origin": "[1.0, -2.0, 0.0]", "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(fields)
    lines = [f"{k}: {v}" for k, v in doc.items() if v is not None]
    (tmp_path / "m.yaml").write_text("\n".join(lines) + "\n")
    return tmp_path / "m.yaml"


def test_round_trip(tmp_path):
    grid = _grid()
    meta = GridMeta(0.05, -3.25, 1.5)
    save_map(tmp_path / "a.yaml", grid, meta)
    back, meta2 = load_map(tmp_path / "a.yaml")
    assert back.dtype == np.int8
    assert np.array_equal(back, grid)
    assert meta2 == meta
    text = (tmp_path / "a.yaml").read_text()
    assert "image: a.pgm" in text and "mode: trinary" in text
    assert "occupied_thresh: 0.65" in text and "free_thresh: 0.196" in text


def test_saved_pixels_and_row_flip(tmp_path):
    grid = np.full((4, 5), FREE, dtype=np.int8)
    grid[0, 0] = OCCUPIED  # lower-left cell
    grid[3, 4] = UNKNOWN   # upper-right cell
    save_map(tmp_path / "b.yaml", grid, GridMeta(0.1, 0.0, 0.0), image_name="img.pgm")
    raw = (tmp_path / "img.pgm").read_bytes()
    assert raw.startswith(b"P5")
    pix = cv2.imread(str(tmp_path / "img.pgm"), cv2.IMREAD_UNCHANGED)
    assert pix.shape == (4, 5)
    assert pix[3, 0] == 0      # bottom image row is grid row 0
    assert pix[0, 4] == 205
    assert pix[1, 1] == 254


def test_thresholds_and_negate(tmp_path):
    # p = (255 - pixel) / 255: 0 -> 1.0, 100 -> 0.61, 200 -> 0.216, 210 -> 0.176, 254 -> 0.004
    px = np.array([[0, 100, 200, 210, 254]])
    grid, meta = load_map(_write(tmp_path, px))
    assert grid.tolist() == [[OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE]]
    assert meta == GridMeta(0.05, 1.0, -2.0)
    grid, _ = load_map(_write(tmp_path, px, negate=1))
    # negate: p = pixel / 255
    assert grid.tolist() == [[FREE, UNKNOWN, OCCUPIED, OCCUPIED, OCCUPIED]]
    grid, _ = load_map(_write(tmp_path, px, occupied_thresh=0.5, free_thresh=0.3, mode="scale"))
    assert grid.tolist() == [[OCCUPIED, OCCUPIED, FREE, FREE, FREE]]


@pytest.mark.parametrize("fields, name", [
    ({"resolution": None}, "resolution"),
    ({"resolution": "-1"}, "resolution"),
    ({"origin": "[0.0, 0.0, 0.5]"}, "origin"),
    ({"origin": "[0.0, 0.0]"}, "origin"),
    ({"image": "missing.pgm"}, "image"),
    ({"mode": "raw"}, "mode"),
    ({"occupied_thresh": 1.5}, "occupied_thresh"),
    ({"free_thresh": 0.9}, "free_thresh"),
    ({"negate": 3}, "negate"),
])
def test_errors_name_the_field(tmp_path, fields, name):
    with pytest.raises(MapFormatError, match=rf"m\.yaml: {name}:"):
        load_map(_write(tmp_path, np.full((3, 3), 254), **fields))


def test_not_a_mapping(tmp_path):
    (tmp_path / "x.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(MapFormatError):
        load_map(tmp_path / "x.yaml")


@pytest.mark.parametrize("name, shape", [("aws_small_house", (500, 500)), ("aws_bookstore", (384, 384)),
                                         ("nav2_depot", (307, 604)), ("tb3_sandbox", (384, 384))])
def test_public_maps(shared_maps, name, shape):
    grid, meta = load_map(shared_maps / f"{name}.yaml")
    assert grid.shape == shape
    assert meta.resolution == pytest.approx(0.05)
    assert set(np.unique(grid)) <= {UNKNOWN, FREE, OCCUPIED}
    assert (grid == FREE).sum() > 1000 and (grid == OCCUPIED).sum() > 100
    # The image's bottom row is grid row 0.
    pix = cv2.imread(str(shared_maps / f"{name}.pgm"), cv2.IMREAD_UNCHANGED)
    assert (grid[0] == OCCUPIED).tolist() == (pix[-1] == 0).tolist()


def test_aws_small_house_known_extent(shared_maps):
    grid, meta = load_map(shared_maps / "aws_small_house.yaml")
    rows, cols = np.nonzero(grid != UNKNOWN)
    w = (cols.max() - cols.min() + 1) * meta.resolution
    h = (rows.max() - rows.min() + 1) * meta.resolution
    assert w == pytest.approx(18.9, abs=0.15) and h == pytest.approx(11.3, abs=0.15)
