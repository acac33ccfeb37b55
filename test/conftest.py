"""Test-wide settings: DDS stays on this host and on a domain of its own per test run."""
import os
import random

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if "ROS_DOMAIN_ID" not in os.environ:
    # valid DDS domains on one host: 0..101 (others collide with port ranges); avoid 0, the default
    os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little")).randint(1, 100))
os.environ.setdefault("MPLBACKEND", "Agg")
