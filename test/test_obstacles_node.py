"""The shared obstacle_circles_px parameter as users set it (real processes): arm_simulator draws the
obstacles into its camera images; a malformed list ends the node with one clear line."""

import pytest


from rosgraph import Observer, claim_domain, run_to_exit, start_node, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


def start(node, overrides: dict, tmp, log):
    """One node with config/params.yaml plus ``overrides``, on this module\'s domain."""
    return start_node(node, overrides, tmp, log, DOMAIN)


def test_obstacles_are_rendered(tmp_path):
    from sensor_msgs.msg import Image

    from origami_arm_vs.vision.image import ImageFields, to_array
    from origami_arm_vs.nodes.common import SENSOR_QOS
    from origami_arm_vs.sim.render import OBSTACLE_COLOUR

    log_path = tmp_path / "sim.log"
    log = open(log_path, "w")
    obs = Observer(DOMAIN, "obstacle_probe")
    images = []
    obs.node.create_subscription(Image, "camera/image_raw", images.append, SENSOR_QOS)
    sim = start("arm_simulator", {"auto_tip_click": False, "obstacle_circles_px": [200.0, 150.0, 30.0,
                                                                                   1100.0, 600.0, 20.0]},
                tmp_path, log)
    try:
        obs.spin_for(30.0, lambda: len(images) >= 2)
    finally:
        stop_group(sim)
        obs.close()
        log.close()
    assert images, log_path.read_text()
    m = images[-1]
    img = to_array(ImageFields(m.height, m.width, m.encoding, m.is_bigendian, m.step, bytes(m.data)))
    for (u, v, r) in ((200, 150, 30), (1100, 600, 20)):
        assert tuple(img[v, u]) == tuple(OBSTACLE_COLOUR)                  # inside
        assert tuple(img[v, u + r + 3]) != tuple(OBSTACLE_COLOUR)          # just outside
    assert tuple(img[400, 100]) != tuple(OBSTACLE_COLOUR)


@pytest.mark.parametrize("value, message", [([1.0, 2.0], "u, v, r triples"),
                                            ([300.0, 200.0, -5.0], "radius must be > 0"),
                                            ([300, 200, 5], "list of floats")])
def test_bad_obstacles_end_the_node_with_one_line(tmp_path, value, message):

    rc, text = run_to_exit("reference_generator", {"obstacle_circles_px": value}, tmp_path, DOMAIN)
    assert rc == 2 and message in text and "Traceback" not in text, text
