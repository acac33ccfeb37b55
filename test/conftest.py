"""Test-wide settings: DDS stays on this host and on a domain of its own per test run; the package
built once per session by colcon, as a ROS workspace builds it."""
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if "ROS_DOMAIN_ID" not in os.environ:
    # valid DDS domains on one host: 0..101 (others collide with port ranges); avoid 0, the default
    os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little")).randint(1, 100))
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / "colcon"
IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "out", "__pycache__", "*.egg-info",
                                ".pytest_cache", ".whl", ".gl")


@pytest.fixture(scope="session")
def colcon_ws(tmp_path_factory):
    """(workspace, env): the package copied into a fresh workspace and built with colcon."""
    if not COLCON.exists():
        pytest.fail(f"colcon not found at {COLCON}: install requirements-dev.txt (make venv)")
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(REPO, ws / "src" / "sogmp_ros", ignore=IGNORE)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    env["PATH"] = f"{Path(sys.executable).parent}:{env.get('PATH', '')}"
    proc = subprocess.run([str(COLCON), "build", "--base-paths", "src"], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws, env
