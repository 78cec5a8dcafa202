"""Tests of the image obstacles (origami_arm_vs.model.obstacles): signed distances and validation."""
import math

import pytest

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.model.obstacles import CircleObstacle, PolygonObstacle


def test_circle_and_polygon_signed_distance():
    circle = CircleObstacle((10.0, 20.0), 5.0)
    assert circle.distance([[10.0, 20.0], [13.0, 24.0], [10.0, 35.0]]) == pytest.approx([-5.0, 0.0, 10.0])
    # An L-shaped (concave) polygon.
    ell = PolygonObstacle(((0, 0), (10, 0), (10, 4), (4, 4), (4, 10), (0, 10)))
    d = ell.distance([[2, 2], [7, 7], [12, 6], [5, 2], [12, 0], [2, 12], [-3, -4], [4, 4]])
    assert d == pytest.approx([-2.0, 3.0, math.sqrt(8.0), -2.0, 2.0, 2.0, 5.0, 0.0])


@pytest.mark.parametrize("verts", [((0, 0), (10, 10), (10, 0), (0, 10)),   # bow tie
                                   ((0, 0), (10, 0)),                        # too few
                                   ((0, 0), (5, 0), (10, 0)),                # no area
                                   ((0, 0), (10, 0), (10, 10), (10, 10))])   # repeated vertex
def test_bad_polygons_raise(verts):
    with pytest.raises(InvalidInputError):
        PolygonObstacle(verts)


def test_circles_from_flat_parameter_list():
    from origami_arm_vs.errors import ConfigurationError
    from origami_arm_vs.model.obstacles import CircleObstacle, circles_from_flat

    assert circles_from_flat([]) == () and circles_from_flat(None) == ()
    assert circles_from_flat([1.0, 2.0, 3.0, 4, 5, 6]) == (CircleObstacle((1.0, 2.0), 3.0),
                                                           CircleObstacle((4.0, 5.0), 6.0))
    for bad in ([1.0, 2.0], [1.0, 2.0, 0.0], [float("nan"), 1.0, 2.0], ["a", 1.0, 2.0]):
        with pytest.raises(ConfigurationError):
            circles_from_flat(bad)
