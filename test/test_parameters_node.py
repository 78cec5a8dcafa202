"""Parameters as a real node process sees them (rclpy + Fast DDS on loopback): a value out of its
range ends the node with one clear line and exit status 2; a running node describes each
parameter with its unit and range, and declares exactly its table."""
import pytest
from rosgraph import Observer, claim_domain, run_to_exit, start_node, stop_group  # noqa: E402

from origami_arm_vs.runtime.node_parameters import node_parameters  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


@pytest.mark.parametrize("overrides, message", [({"eta": 2.0}, "bad parameter eta: it must be in [0, 1]"),
                                                ({"mu": 0.0}, "bad parameter: mu must be > 0"),
                                                ({"gain": 1}, "bad parameter gain: it must be a double")])
def test_a_value_out_of_range_ends_the_node_with_one_line(tmp_path, overrides, message):
    rc, text = run_to_exit("servo_controller", overrides, tmp_path, DOMAIN)
    assert rc == 2 and message in text and "Traceback" not in text, text


def test_a_running_node_describes_its_parameters(tmp_path):
    from rcl_interfaces.srv import DescribeParameters, ListParameters

    table = node_parameters()["servo_controller"]
    log_path = tmp_path / "node.log"
    log = open(log_path, "w")
    proc = start_node("servo_controller", {}, tmp_path, log, DOMAIN)
    obs = Observer(DOMAIN, "parameter_probe")
    try:
        node = obs.node

        def call(srv, name, request):
            client = node.create_client(srv, f"/servo_controller/{name}")
            obs.spin_for(20.0, client.service_is_ready, alive=proc, log=log_path)
            assert client.service_is_ready(), log_path.read_text()
            # The server's reply writer can match the client a moment after the request path does
            # (DDS discovery), and a request sent in between goes unanswered: ask again, bounded.
            for _ in range(4):
                future = client.call_async(request)
                obs.spin_for(5.0, future.done, alive=proc, log=log_path)
                if future.done():
                    return future.result()
                client.remove_pending_request(future)
            raise AssertionError(f"no answer from {name} in 4 requests")

        listed = set(call(ListParameters, "list_parameters", ListParameters.Request()).result.names)
        assert listed - {"use_sim_time", "start_type_description_service"} == {p.name for p in table}
        names = ["gain", "eta", "n_modules"]
        described = {d.name: d for d in call(DescribeParameters, "describe_parameters",
                                             DescribeParameters.Request(names=names)).descriptors}
        assert described["gain"].description.endswith("[1/s]")
        eta = described["eta"].floating_point_range[0]
        assert (eta.from_value, eta.to_value) == (0.0, 1.0)
        n = described["n_modules"].integer_range[0]
        assert (n.from_value, n.to_value) == (1, 16)
    finally:
        obs.close()
        stop_group(proc)
        log.close()
