"""How long after a SIGINT rclpy's context still reads as up (session 17, the CI failure of session 16).

rclpy shuts contexts down from its own signal thread. This sends SIGINT to itself, catches the KeyboardInterrupt,
prints ``rclpy.ok()`` right then, and the time until it turns False once this thread sleeps. Session 18: which
comes first varies from run to run; in some runs ``rclpy.ok()`` is already False at the KeyboardInterrupt, even
with the main thread holding the GIL (so session 17's "the thread needs the GIL" was not what decides it).

    python docs/experiments/sigint_context.py
"""
import os
import signal
import time

import rclpy

rclpy.init()
try:
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(5.0)
except KeyboardInterrupt:
    up = rclpy.ok()
    t0 = time.perf_counter()
    while rclpy.ok() and time.perf_counter() - t0 < 2.0:
        time.sleep(0.0001)
    print(f"rclpy.ok() right after the KeyboardInterrupt: {up}; False after {1e6 * (time.perf_counter() - t0):.0f} us"
          f" (ok now: {rclpy.ok()})")
