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


def test_soak_runs_the_node_on_a_looping_40hz_stream_and_reports_bounded_memory(tmp_path):
    """`sogmp bench --what soak` in miniature: 0.4 min of the demo bag as a 40 Hz lidar (every scan sent 4
    times 25 ms apart), looped; the report has the fields the soak figures in docs/performance.md come from."""
    import torch

    from sogmp_ros.core.models import SOGMPStudent, save_model
    from sogmp_ros.tools.soak import soak_node
    torch.manual_seed(0)
    path = save_model(tmp_path / "student.pt", SOGMPStudent(), {})
    r = soak_node(demo_bag(), "/velodyne_2dscan", "/jackal_velocity_controller/odom", minutes=0.4, scan_repeat=4,
                  params={"model_type": "sogmp_student", "model_path": str(path), "horizon": 6}, sample_every=5,
                  progress=False)
    assert r["exceptions"] == 0 and r["scan_rate_hz"] == 40.0
    # 24 s of a 12 s bag: 2 loops; 40 scans/s are thinned to 10 frames/s, so ~10 windows/s minus the
    # window refill after the loop's jump back in time
    assert r["messages_sent"] > 24 * 40
    assert 150 <= r["windows"] <= 240, r["windows"]
    assert r["warnings"].get("time_backwards", 0) >= 1, r["warnings"]        # the loop's jump back
    assert r["published"] >= 1 and r["published"] + r["dropped_windows"] <= r["windows"]
    assert r["latency_ms"]["p50"] <= r["latency_ms"]["p99"] <= r["latency_ms"]["max"]
    assert 0 < r["rss_mb"]["start"] <= r["rss_mb"]["max"] and len(r["rss_mb"]["samples"]) >= 3
