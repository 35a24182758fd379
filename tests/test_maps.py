"""crowdenv.maps against known answers, and every committed map against every recorded track."""

from __future__ import annotations

import numpy as np
import pytest

from crowdenv.data import SCENE_RECORDINGS, load_recording
from crowdenv.maps import SceneMap, load_map, parse_map

UNIT = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
SQUARE = SceneMap("square", (UNIT,), (-2.0, -2.0, 3.0, 3.0))


def test_unit_square_distance_and_contains() -> None:
    points = np.array([[0.5, 0.5], [2.0, 0.5], [-1.0, -1.0], [0.5, 0.9], [1.5, 1.5]])
    assert SQUARE.segments.shape == (4, 2, 2)
    np.testing.assert_allclose(SQUARE.distance(points), [0.5, 1.0, np.sqrt(2), 0.1, np.sqrt(0.5)])
    assert SQUARE.contains(points).tolist() == [True, False, False, True, False]


def test_a_ring_inside_another_is_a_hole() -> None:
    outer = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    hole = np.array([[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]])
    m = SceneMap("ring", (outer, hole), (-1.0, -1.0, 5.0, 5.0))
    assert m.contains(np.array([[0.5, 0.5], [2.0, 2.0], [5.0, 2.0]])).tolist() == [True, False, False]


def test_crossings_and_ranges() -> None:
    starts = np.array([[-1.0, 0.5], [-1.0, 2.0], [0.2, 0.2], [3.0, 0.0], [-1.0, 0.0]])
    ends = np.array([[2.0, 0.5], [2.0, 2.0], [0.8, 0.8], [3.0, 0.0], [-0.5, 0.0]])
    # through, above, wholly inside, a standing point far away, collinear with an edge but short of it
    assert SQUARE.crosses(starts, ends).tolist() == [True, False, False, False, False]
    angles = np.array([0.0, np.pi / 2, np.pi])
    np.testing.assert_allclose(SQUARE.ranges(np.array([-1.0, 0.5]), angles, 5.0), [1.0, 5.0, 5.0])
    np.testing.assert_allclose(SQUARE.ranges(np.array([-1.0, 0.5]), angles, 0.5), [0.5, 0.5, 0.5])


def test_occupancy_grid() -> None:
    grid = SQUARE.occupancy(0.5)
    assert grid.occupied.shape == (10, 10)
    assert grid.occupied.sum() == 4  # the four cells whose centres lie in the unit square
    inflated = SQUARE.occupancy(0.5, inflate=0.3)
    assert inflated.occupied.sum() == 12  # the 4 x 4 block around it less its corners (0.35 m > 0.3 m)
    assert grid.cell_of(np.array([[0.25, 0.75]])).tolist() == [[5, 4]]
    with pytest.raises(ValueError, match="resolution"):
        SQUARE.occupancy(0.0)


def test_bad_map_files_are_named() -> None:
    with pytest.raises(ValueError, match="x.yaml: missing key 'polygons'"):
        parse_map("scene: a\nextent: [0, 0, 1, 1]\n", "x.yaml")
    with pytest.raises(ValueError, match=r"polygons\[0\]"):
        parse_map("scene: a\nextent: [0, 0, 1, 1]\npolygons: [[[0, 0], [1, 1]]]\n", "x.yaml")
    with pytest.raises(ValueError, match="no map for scene"):
        load_map("nowhere")


@pytest.mark.parametrize("scene", sorted(SCENE_RECORDINGS))
def test_no_recorded_position_or_step_is_in_an_obstacle(scene: str, real_data: None) -> None:
    m = load_map(scene)
    assert m.scene == scene and len(m.polygons) > 0
    assert m.info["sources"] and m.info["transform"] and m.info["world_to_frame"]
    for name in SCENE_RECORDINGS[scene]:
        rec = load_recording(name)
        order = np.lexsort((rec.steps, rec.ped_ids))
        ids, xy = rec.ped_ids[order], rec.xy[order]
        same = ids[1:] == ids[:-1]
        starts, ends = xy[:-1][same], xy[1:][same]
        for lo in range(0, len(xy), 4000):
            assert not m.contains(xy[lo:lo + 4000]).any(), f"{name}: a recorded position in an obstacle"
        for lo in range(0, len(starts), 4000):
            crossing = m.crosses(starts[lo:lo + 4000], ends[lo:lo + 4000])
            assert not crossing.any(), f"{name}: a recorded step crosses an obstacle boundary"
        x0, y0, x1, y1 = m.extent
        assert (xy >= [x0, y0]).all() and (xy <= [x1, y1]).all()


def test_the_docs_table_is_the_map_files() -> None:
    from pathlib import Path

    from crowdenv.maps import maps_table

    doc = (Path(__file__).parents[1] / "docs" / "environment.md").read_text()
    assert maps_table() in doc, "docs/environment.md: rerun experiments/scene_maps.py to write the table"
