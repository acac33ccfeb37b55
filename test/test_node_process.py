"""The predictor as a user runs it: colcon-built, started from install/, fed over DDS, stopped with SIGINT.
Also the launch file: it compiles and every executable, parameter and config file it names exists."""
import ast
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / "launch" / "sogmp.launch.py"

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    import torch

    from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
    d = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    out = {t: save_model(d / f"{t.replace('+', 'p')}.pt", SOGMP(ModelConfig(model_type=t)), {})
           for t in ("sogmp", "sogmp++")}
    data = out["sogmp++"].read_bytes()
    (d / "corrupt.pt").write_bytes(data[: len(data) // 2])          # a truncated download
    out["corrupt"] = d / "corrupt.pt"
    return out


def start(ws, env, params: dict, tmp_path):
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump({"sogmp_predictor": {"ros__parameters": params}}))
    cmd = f". install/setup.sh && exec install/sogmp_ros/lib/sogmp_ros/predictor --ros-args --params-file {pf}"
    return subprocess.Popen(["sh", "-c", cmd], cwd=ws, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def test_installed_predictor_publishes_and_exits_cleanly_on_sigint(colcon_ws, models, tmp_path):
    import rclpy
    from nav_msgs.msg import OccupancyGrid, Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import LaserScan

    ws, env = colcon_ws
    proc = start(ws, env, {"model_path": str(models["sogmp++"]), "num_samples": 2, "horizon": 2}, tmp_path)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("sogmp_process_test", context=ctx)
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(OccupancyGrid, "prediction/mean", got.append, qos)
    scan_pub = node.create_publisher(LaserScan, "scan", 10)
    odom_pub = node.create_publisher(Odometry, "odom", 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    try:
        deadline = time.monotonic() + 60
        while scan_pub.get_subscription_count() == 0:          # the process is up and discovered
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "predictor did not subscribe to /scan"
            time.sleep(0.1)
        k = 0
        while not got and time.monotonic() < deadline:          # a robot at rest 2 m from a wall ahead
            t = 100.0 + 0.1 * k
            o = Odometry()
            o.header.frame_id = "map_odom"
            o.header.stamp.sec, o.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
            o.pose.pose.orientation.w = 1.0
            odom_pub.publish(o)
            s = LaserScan()
            s.header.stamp = o.header.stamp
            s.angle_min, s.angle_increment, s.range_min, s.range_max = -1.0, 0.01, 0.05, 10.0
            b = -1.0 + 0.01 * np.arange(201)
            s.ranges = (2.0 / np.cos(b)).astype(np.float32).tolist()
            scan_pub.publish(s)
            k += 1
            time.sleep(0.05)
        assert got, "no prediction/mean from the installed predictor"
        m = got[0]
        assert m.header.frame_id == "map_odom" and (m.info.width, m.info.height) == (64, 64)
        assert m.info.origin.position.x == pytest.approx(0.0, abs=1e-6)       # at rest at the origin
        assert m.info.origin.position.y == pytest.approx(-3.2, abs=1e-6)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        spin.join(5)
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"predictor did not stop on SIGINT:\n{err}")
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "Traceback" not in out, err
    assert "sogmp_predictor" in err + out


def test_bad_model_files_exit_nonzero_with_one_clear_line(colcon_ws, models, tmp_path):
    ws, env = colcon_ws
    cases = {"missing": (tmp_path / "missing.pt", "model file not found"),
             "corrupt": (models["corrupt"], "not a readable torch file"),
             "other type": (models["sogmp"], "model type is 'sogmp'")}
    procs = {}
    for name, (path, _) in cases.items():     # start all three, then collect (start-up is the slow part)
        d = tmp_path / name.replace(" ", "_")
        d.mkdir()
        procs[name] = start(ws, env, {"model_path": str(path), "model_type": "sogmp++"}, d)
    for name, (path, phrase) in cases.items():
        out, err = procs[name].communicate(timeout=90)
        lines = [ln for ln in (out + err).splitlines() if ln.strip()]
        assert procs[name].returncode == 1, (name, out, err)
        assert len(lines) == 1, (name, lines)
        assert str(path) in lines[0] and phrase in lines[0] and "expected" in lines[0] and "sogmp++" in lines[0]
        assert "Traceback" not in lines[0]


# ---------------------------------------------------------------- launch file
def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == name]


def _kw(call, key):
    return next((k.value for k in call.keywords if k.arg == key), None)


def _console_scripts():
    setup = ast.parse((REPO / "setup.py").read_text())
    ep = next(k.value for c in _calls(setup, "setup") for k in c.keywords if k.arg == "entry_points")
    scripts = ast.literal_eval(ep)["console_scripts"]
    return {s.split("=")[0].strip() for s in scripts}


def test_launch_file_compiles_and_names_only_things_that_exist():
    src = LAUNCH.read_text()
    compile(src, str(LAUNCH), "exec")
    tree = ast.parse(src)
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    nodes = _calls(tree, "Node")
    executables = {ast.literal_eval(_kw(n, "executable")) for n in nodes}
    assert executables == {"predictor", "planner"} and executables <= _console_scripts()
    assert {ast.literal_eval(_kw(n, "name")) for n in nodes} == {"sogmp_predictor", "sogmp_planner"}
    # config files named by os.path.join(share, "config", NAME) exist and hold those nodes' parameters
    joins = [c for c in ast.walk(tree) if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)
             and c.func.attr == "join"]
    configs = [ast.literal_eval(c.args[-1]) for c in joins if len(c.args) == 3 and ast.literal_eval(c.args[1]) == "config"]
    assert sorted(configs) == ["planner.yaml", "predictor.yaml"]
    node_of = {"predictor.yaml": "sogmp_predictor", "planner.yaml": "sogmp_planner"}
    for name in configs:
        data = yaml.safe_load((REPO / "config" / name).read_text())
        assert "ros__parameters" in data[node_of[name]], name
    # parameters given inline are standard ones or in the node's config file
    predictor_params = set(yaml.safe_load((REPO / "config" / "predictor.yaml").read_text())
                           ["sogmp_predictor"]["ros__parameters"])
    for n in nodes:
        for item in _kw(n, "parameters").elts:
            if isinstance(item, ast.Dict):
                for key in item.keys:
                    k = ast.literal_eval(key)
                    assert k == "use_sim_time" or k in predictor_params, k
    # every LaunchConfiguration is declared
    declared = {ast.literal_eval(c.args[0]) for c in _calls(tree, "DeclareLaunchArgument")}
    used = {ast.literal_eval(c.args[0]) for c in _calls(tree, "LaunchConfiguration")}
    assert used <= declared and {"params_file", "use_planner", "scan_topic", "odom_topic"} <= declared


class _Rec:
    """Stand-in for a launch / launch_ros class: records its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def test_launch_description_builds_with_stub_launch_modules(monkeypatch, tmp_path):
    """launch_ros is not on PyPI: run generate_launch_description() against recording stand-ins."""
    mods = {"launch": ["LaunchDescription"], "launch.actions": ["DeclareLaunchArgument"],
            "launch.conditions": ["IfCondition"], "launch.substitutions": ["LaunchConfiguration"],
            "launch_ros": [], "launch_ros.actions": ["Node"], "launch_ros.parameter_descriptions": ["ParameterValue"]}
    for mod, names in mods.items():
        m = types.ModuleType(mod)
        for n in names:
            setattr(m, n, type(n, (_Rec,), {}))
        monkeypatch.setitem(sys.modules, mod, m)
    import ament_index_python.packages as aip
    monkeypatch.setattr(aip, "get_package_share_directory", lambda pkg: str(tmp_path / "share" / pkg))
    ns = {}
    exec(compile(LAUNCH.read_text(), str(LAUNCH), "exec"), ns)
    ld = ns["generate_launch_description"]()
    entities = ld.args[0]
    args = {e.args[0]: e.kwargs["default_value"] for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert args["params_file"] == str(tmp_path / "share" / "sogmp_ros" / "config" / "predictor.yaml")
    assert args["use_planner"] == "false" and args["scan_topic"] == "scan" and args["odom_topic"] == "odom"
    nodes = {e.kwargs["executable"]: e for e in entities if type(e).__name__ == "Node"}
    pred, plan = nodes["predictor"], nodes["planner"]
    assert pred.kwargs["package"] == "sogmp_ros" and "condition" not in pred.kwargs
    assert plan.kwargs["condition"].args[0].args == ("use_planner",)
    assert [(a, b.args[0]) for a, b in pred.kwargs["remappings"]] == [("scan", "scan_topic"), ("odom", "odom_topic")]
    assert pred.kwargs["parameters"][0].args == ("params_file",)


def test_launch_file_is_installed(colcon_ws):
    ws, _ = colcon_ws
    share = ws / "install" / "sogmp_ros" / "share" / "sogmp_ros"
    assert (share / "launch" / "sogmp.launch.py").read_text() == LAUNCH.read_text()
    assert (share / "config" / "predictor.yaml").is_file() and (share / "config" / "planner.yaml").is_file()
