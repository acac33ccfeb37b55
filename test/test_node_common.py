"""nodes/common.run_node: how a node executable ends."""
import os
import signal
import threading
import time

import pytest
import rclpy

from sogmp_ros.nodes.common import run_node


def _node_whose_timer(action):
    def make():
        node = rclpy.create_node("sogmp_test_run_node")

        def tick():
            action()
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        node.create_timer(0.01, tick)
        return node
    return make


def test_an_rclpy_error_after_sigint_shut_the_context_down_is_a_clean_exit():
    # what SIGINT does: rclpy's handler shuts the context down while a take()/publish() is in flight,
    # which then fails with an unrelated-looking RuntimeError out of executor.spin()
    assert run_node(_node_whose_timer(lambda: rclpy.shutdown()), "sogmp_test_run_node") == 0
    assert not rclpy.ok()


def test_an_error_a_moment_before_the_context_goes_down_is_a_clean_exit():
    # the race of the CI failure, made deterministic: a SIGINT broke a message conversion (pybind11 turned
    # the KeyboardInterrupt into this RuntimeError) and rclpy shut the context down a moment later, from
    # its own thread. An immediate check of rclpy.ok() sees a live context and re-raises (the old code).
    def make():
        node = rclpy.create_node("sogmp_test_run_node")

        def tick():
            threading.Timer(0.1, rclpy.shutdown).start()
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        node.create_timer(0.01, tick)
        return node
    assert run_node(make, "sogmp_test_run_node") == 0
    assert not rclpy.ok()


def test_a_real_sigint_that_breaks_a_callback_is_a_clean_exit():
    # the same with a real SIGINT: whether rclpy's thread or the KeyboardInterrupt comes first varies
    # from run to run (measured: both orders occur), and in the full suite the KeyboardInterrupt does not
    # always reach the callback at all (the process's signal handlers differ); either way the node exits 0
    from rclpy.signals import uninstall_signal_handlers
    # rclpy's handlers as a fresh node process has them: an earlier test's shutdown of its own context
    # leaves them installed (rclpy uninstalls them only with the default context), and a SIGINT then
    # may never reach the callback as a KeyboardInterrupt (seen with test_nav2 before this test)
    uninstall_signal_handlers()

    def make():
        node = rclpy.create_node("sogmp_test_run_node")

        def tick():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5.0)
            except KeyboardInterrupt:
                raise RuntimeError("Unable to convert call argument '0' to Python object") from None
        node.create_timer(0.01, tick)
        return node
    assert run_node(make, "sogmp_test_run_node") == 0
    assert not rclpy.ok()


def test_the_same_error_with_the_context_up_is_a_bug_and_propagates():
    with pytest.raises(RuntimeError, match="Unable to convert"):
        run_node(_node_whose_timer(lambda: None), "sogmp_test_run_node")
    assert not rclpy.ok()                    # and the context is still shut down cleanly


def test_step_times_from_map_load_time_or_the_configured_dt():
    import numpy as np
    from sogmp_ros.nodes.common import step_times
    t, ok = step_times(100.0, [100.1, 100.2, 100.3], 0.1)      # the predictor's stamp + k dt
    assert ok and np.allclose(t, [100.1, 100.2, 100.3])
    t, ok = step_times(100.0, [100.2, 100.4, 100.6], 0.1)      # a 5 Hz predictor: its times, flagged
    assert not ok and np.allclose(t, [100.2, 100.4, 100.6])
    t, ok = step_times(100.0, [100.1, 100.2, 100.35], 0.1)     # one spacing off by half a step
    assert not ok
    for unset in ([100.0] * 3, [0.0] * 3, [100.1, 100.0, 100.3]):   # not set (or not all): stamp + k dt
        t, ok = step_times(100.0, unset, 0.1)
        assert ok and np.allclose(t, [100.1, 100.2, 100.3])
