"""Cube layouts (docs/conventions.md §2.2.1): placement, round trips, seamlessness."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envmap import layouts, projections
from envmap.errors import UnknownNameError, UsageError
from envmap.geometry import angle_between

# (column, row) of each face 0..5 (+X −X +Y −Y +Z −Z), from docs/conventions.md §2.2.1
CELLS = {
    "hcross": {0: (2, 1), 1: (0, 1), 2: (1, 0), 3: (1, 2), 4: (1, 1), 5: (3, 1)},
    "vcross": {0: (2, 1), 1: (0, 1), 2: (1, 0), 3: (1, 2), 4: (1, 1), 5: (1, 3)},
    "hstrip": {f: (f, 0) for f in range(6)},
    "vstrip": {f: (0, f) for f in range(6)},
}
SIZES = {"hcross": (3, 4), "vcross": (4, 3), "hstrip": (1, 6), "vstrip": (6, 1)}  # rows, cols
SINGLE = list(CELLS)


def random_faces(n: int = 5, c: int = 3, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((6, n, n, c)).astype(np.float32)


@pytest.mark.parametrize("name", SINGLE)
def test_round_trip_exact(name):
    faces = random_faces()
    img = layouts.faces_to_image(faces, name)
    rows, cols = SIZES[name]
    assert img.shape == (rows * 5, cols * 5, 3)
    assert img.dtype == faces.dtype
    assert np.array_equal(layouts.image_to_faces(img, name), faces)


def test_faces_layout_is_the_stack():
    faces = random_faces()
    assert np.array_equal(layouts.faces_to_image(faces, "faces", view="gl"), faces)
    assert np.array_equal(layouts.image_to_faces(faces, "faces", view="gl"), faces)


@pytest.mark.parametrize("name", SINGLE)
def test_cell_placement_and_unused_cells(name):
    """Each face (value = face index + 1) lands in its table cell (the literal ``gl``
    view); unused cells are 0."""
    n = 4
    faces = np.broadcast_to(np.arange(1, 7, dtype=np.float32)[:, None, None, None], (6, n, n, 1))
    img = layouts.faces_to_image(faces, name, view="gl")[..., 0]
    rows, cols = SIZES[name]
    want = np.zeros((rows, cols))
    for f, (c, r) in CELLS[name].items():
        want[r, c] = f + 1
    for r in range(rows):
        for c in range(cols):
            assert np.all(img[r * n : (r + 1) * n, c * n : (c + 1) * n] == want[r, c]), (r, c)


@pytest.mark.parametrize("name", SINGLE)
def test_orientation_of_cells(name):
    """In the ``gl`` view faces are copied as stored (s right, t down); only the vcross
    −Z is turned 180°."""
    n = 3
    ramp = np.arange(n * n, dtype=np.float32).reshape(n, n)
    faces = np.stack([ramp + 100 * f for f in range(6)])[..., None]
    img = layouts.faces_to_image(faces, name, view="gl")[..., 0]
    for f, (c, r) in CELLS[name].items():
        cell = img[r * n : (r + 1) * n, c * n : (c + 1) * n]
        expect = faces[f, ..., 0]
        if name == "vcross" and f == 5:
            expect = expect[::-1, ::-1]
        assert np.array_equal(cell, expect), (name, f)


def test_detect_layout():
    assert layouts.detect_layout((96, 128)) == "hcross"
    assert layouts.detect_layout((128, 96, 3)) == "vcross"
    assert layouts.detect_layout((32, 192)) == "hstrip"
    assert layouts.detect_layout((192, 32)) == "vstrip"
    assert layouts.detect_layout((64, 128)) is None  # 2:1 is a lat-long
    assert layouts.detect_layout((64, 64)) is None
    assert layouts.detect_layout((97, 128)) is None  # not a whole number of cells


def test_bad_shapes_raise_usage_error_naming_the_shape():
    with pytest.raises(UsageError, match="130x96"):
        layouts.image_to_faces(np.zeros((96, 130, 3)), "hcross")
    with pytest.raises(UsageError, match=r"\(6, N, N, C\)"):
        layouts.faces_to_image(np.zeros((5, 4, 4, 3)), "hstrip")
    with pytest.raises(UnknownNameError, match="hcross"):
        layouts.get("hcros")


def _edge_angles(layout, n: int = 32):
    """Angles (degrees) between horizontally/vertically adjacent texel centres of a
    layout image, split into pairs inside one face and pairs across a cell edge."""
    dirs, _ = projections.get("cubemap").texel_dirs((6, n, n))
    img = layouts.faces_to_image(dirs, layout)
    cell = layouts.faces_to_image(
        np.broadcast_to(np.arange(1, 7.0)[:, None, None, None], (6, n, n, 1)), layout
    )[..., 0]
    inside, across = [], []
    for a, b, ca, cb in (
        (img[:, :-1], img[:, 1:], cell[:, :-1], cell[:, 1:]),
        (img[:-1], img[1:], cell[:-1], cell[1:]),
    ):
        used = (ca > 0) & (cb > 0)
        ang = np.degrees(angle_between(a[used], b[used]))
        same = (ca == cb)[used]
        inside.append(ang[same])
        across.append(ang[~same])
    return np.concatenate(inside), np.concatenate(across)


@pytest.mark.parametrize("name", ["hcross", "vcross"])
def test_crosses_are_seamless(name):
    """docs/conventions.md §2.2.1: across every internal edge adjacent texel centres are one
    texel apart on the sphere (max 3.58° at N = 32, as inside a face)."""
    inside, across = _edge_angles(name)
    assert across.size > 0
    assert inside.max() == pytest.approx(3.58, abs=0.01)
    assert across.max() <= 3.58 + 0.01
    assert across.min() > 0.5  # neighbours, not the same texel


def test_unrotated_back_face_in_vcross_jumps():
    """Without the 180° turn of −Z the vcross has a seam of ~109° (CONVENTIONS)."""
    vc = layouts.get("vcross")
    cells = tuple(dataclasses.replace(c, rot180=False) for c in vc.cells)
    bad = dataclasses.replace(vc, name="vcross_unrotated", cells=cells)
    _, across = _edge_angles(bad)
    assert across.max() == pytest.approx(109, abs=1.5)


def test_strips_are_not_seamless():
    _, across = _edge_angles("hstrip")
    assert across.max() > 45


@pytest.mark.parametrize("name", [*SINGLE, "faces"])
def test_inside_view_swaps_the_x_slots_and_flips_every_face(name):
    """The default ``inside`` view, written out by hand: slot +X holds face −X and slot
    −X face +X, every face flipped left↔right, then the ``gl`` placement."""
    n = 3
    ramp = np.arange(n * n, dtype=np.float32).reshape(n, n)
    faces = np.stack([ramp + 100 * f for f in range(6)])[..., None]
    by_hand = np.stack([faces[g][:, ::-1] for g in (1, 0, 2, 3, 4, 5)])
    img = layouts.faces_to_image(faces, name)
    assert np.array_equal(img, layouts.faces_to_image(by_hand, name, view="gl"))
    assert np.array_equal(layouts.image_to_faces(img, name), faces)  # and back
