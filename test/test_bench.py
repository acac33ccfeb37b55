"""`sogmp bench --what node`: the live node fed the demo bag over DDS reports its own latency."""
from sogmp_ros.paths import demo_bag
from sogmp_ros.tools.node_bench import NAMESPACE, bench_node


def test_node_bench_plays_the_demo_bag_into_a_namespaced_node():
    bag = demo_bag()
    assert bag is not None, "data/demo_jackal.bag must ship with the package"
    r = bench_node(bag, "/velodyne_2dscan", "/jackal_velocity_controller/odom", model_type="sogmp",
                   num_samples=2, horizon=1, loops=1)
    assert NAMESPACE.startswith("/") and r["model_type"] == "sogmp" and r["compiled"] is False
    # the 12 s bag at 10 Hz gives ~110 full windows; each is published or dropped while busy
    assert r["windows"] >= 100 and r["published"] >= 1
    assert r["published"] + r["dropped"] <= r["windows"]
    assert 0 < r["compute_ms"] <= r["latency_ms"] + 1e-6
