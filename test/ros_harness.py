"""What the rclpy tests share: a node under test plus a test-side node on one private context,
spun by a SingleThreadedExecutor in a thread, and a polling wait."""
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter


def wait_for(pred, timeout=20.0, step=0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


class NodeHarness:
    """``node_cls(context=..., parameter_overrides=...)`` and ``self.io`` (publishers/subscriptions
    of the test); call ``start()`` once they exist, ``close()`` at the end."""

    def __init__(self, node_cls, io_name: str, args=None, **params):
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=args)
        try:
            self.node = node_cls(context=self.ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        except Exception:
            rclpy.shutdown(context=self.ctx)
            raise
        self.io = rclpy.create_node(io_name, context=self.ctx)
        self.ex = self.thread = None

    def start(self):
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.io)
        self.thread = threading.Thread(target=self.ex.spin, daemon=True)
        self.thread.start()

    def close(self):
        if hasattr(self.node, "close"):
            self.node.close()                      # the predictor's inference thread
        if self.ex is not None:
            self.ex.shutdown()
        if self.thread is not None:               # no callback may run while the nodes are destroyed
            self.thread.join(10)
        self.node.destroy_node()
        self.io.destroy_node()
        rclpy.shutdown(context=self.ctx)
