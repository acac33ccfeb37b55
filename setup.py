from glob import glob

from setuptools import find_packages, setup

package_name = "sogmp_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/models", glob("models/*.pt") + glob("models/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/data", glob("data/*.bag")),
    ],
    python_requires=">=3.10",
    # A ROS install brings rclpy and the message packages; torch is not pinned (a Jetson brings its own).
    install_requires=["setuptools", "numpy", "scipy", "torch", "rosbags>=0.10", "tqdm", "matplotlib",
                      "pyyaml", "scikit-learn"],
    extras_require={
        # optional inference engines and `sogmp export` (sogmp_ros/core/engines.py)
        "engines": ["onnx", "onnxruntime", "openvino"],
        "ros": ["ros-jazzy-rclpy", "ros-jazzy-common-interfaces", "ros-jazzy-rmw-fastrtps-cpp"],
        "test": ["pytest", "pytest-timeout", "colcon-core", "colcon-ros", "colcon-python-setup-py",
                 "colcon-package-information"],
    },
    zip_safe=True,
    maintainer="sogmp_ros developers",
    maintainer_email="dev@sogmp-ros.invalid",
    description="Stochastic occupancy grid map prediction (SOGMP / SOGMP++) for ROS 2",
    license="MIT",
    entry_points={
        "console_scripts": [
            "predictor = sogmp_ros.nodes.predictor:main",
            "planner = sogmp_ros.nodes.planner:main",
            "sogmp = sogmp_ros.cli.main:main",
        ],
    },
)
