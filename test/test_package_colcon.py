"""The package builds as a ROS workspace does (colcon, ament_python) and its executables run."""
import os
import subprocess
import sys
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]


def test_colcon_install_layout(colcon_ws):
    ws, _ = colcon_ws
    prefix = ws / "install" / "sogmp_ros"
    for exe in ("predictor", "planner", "sogmp"):
        assert os.access(prefix / "lib" / "sogmp_ros" / exe, os.X_OK), exe
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "sogmp_ros").is_file()
    assert (prefix / "share" / "sogmp_ros" / "package.xml").is_file()
    configs = sorted(p.name for p in (prefix / "share" / "sogmp_ros" / "config").iterdir())
    assert "predictor.yaml" in configs and "planner.yaml" in configs


def test_installed_sogmp_runs_from_install_space(colcon_ws):
    ws, env = colcon_ws
    script = (
        ". install/setup.sh && install/sogmp_ros/lib/sogmp_ros/sogmp --help && "
        "python3 -c 'import sogmp_ros, sys; sys.stdout.write(sogmp_ros.__file__)'"
    )
    env = dict(env, PATH=f"{Path(sys.executable).parent}:{env.get('PATH', '')}")
    proc = subprocess.run(["sh", "-c", script], cwd=ws, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "usage: sogmp" in proc.stdout and "replay" in proc.stdout
    # the code that ran is the installed copy, not the source tree
    assert proc.stdout.strip().splitlines()[-1].startswith(str(ws / "install"))
