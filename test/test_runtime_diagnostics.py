"""The predictor's /diagnostics summary (core/runtime.diagnostic_summary), ROS-free."""
from sogmp_ros.core.runtime import diagnostic_summary

CFG = {"history": 10, "model_type": "sogmp++", "num_samples": 8, "horizon": 6}
QUEUES = {"slot": 0, "pending_scans": 1, "odom_samples": 3, "frames": 4, "latency_samples": 0}


def test_waiting_for_frames_is_a_warning_that_names_the_buffer_and_the_last_warning():
    stats = {"published": 0, "windows": 0, "dropped": 0, "rate_hz": 0.0}
    counts = {"bad_layout": 2, "nonfinite_ranges": 3, "windows": 0}
    ok, message, values = diagnostic_summary(stats, QUEUES, counts, CFG, "scan: LaserScan rejected", "m.pt")
    assert not ok
    assert message == "no prediction yet: 4/10 frames buffered; last warning: scan: LaserScan rejected"
    assert values["warnings"] == 5                      # events (windows, published) are not warnings
    assert values["count.bad_layout"] == 2 and values["count.windows"] == 0
    assert values["latency_ms"] == "nan" and values["frames"] == 4 and values["model"] == "m.pt"


def test_publishing_is_ok_with_rate_latency_and_drops():
    stats = {"published": 30, "windows": 40, "dropped": 10, "rate_hz": 6.25, "latency_ms": 176.04, "compute_ms": 150.0}
    ok, message, values = diagnostic_summary(stats, QUEUES, {"windows": 40, "published": 30}, CFG, "", "m.pt")
    assert ok and message == "predicting at 6.2 Hz"
    assert (values["rate_hz"], values["latency_ms"], values["dropped_windows"], values["warnings"]) == ("6.25", "176.0", 10, 0)
    assert values["last_warning"] == "" and values["horizon"] == 6 and values["num_samples"] == 8
