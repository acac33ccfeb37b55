# sogmp_ros on a Jetson Orin (JetPack 6, L4T r36.4) in NVIDIA's jetson-containers ROS 2 Jazzy image.
#
#   docker build -f deploy/jetson/Dockerfile -t sogmp_ros:jetson .
#   docker run --runtime nvidia --network host --rm sogmp_ros:jetson \
#       ros2 launch sogmp_ros sogmp.launch.py params_file:=/ros2_ws/src/sogmp_ros/deploy/jetson/predictor_jetson.yaml
#
# JetPack 6 itself is Ubuntu 22.04 and ROS 2 Jazzy needs 24.04, hence the jetson-containers image
# (Ubuntu 24.04 userland on the L4T r36.4 kernel). NOT built or run on Jetson hardware by this
# project: no Jetson was available. What is certain: the package is pure Python (ament_python) and
# needs only rclpy + common_interfaces from the image, and torch / numpy / scipy / rosbags from pip.
ARG BASE=dustynv/ros:jazzy-ros-base-r36.4.0-cu128-24.04
FROM ${BASE}

# torch: use NVIDIA's CUDA build for JetPack 6 (the jetson-containers pip index, or a dustynv/pytorch
# image as BASE). A plain `pip install torch` would bring a CPU-only aarch64 wheel. Give the index
# with --build-arg TORCH_INDEX=<NVIDIA's JetPack 6 / CUDA 12.8 wheel index>.
ARG TORCH_INDEX=""
RUN if [ -n "$TORCH_INDEX" ]; then pip3 install --no-cache-dir --index-url "$TORCH_INDEX" torch; \
    else python3 -c "import torch" 2>/dev/null || pip3 install --no-cache-dir torch; fi

# Optional engines: onnxruntime-gpu from the same NVIDIA index brings the CUDA and TensorRT execution
# providers (engine: onnxruntime); without it the node uses torch.
ARG WITH_ONNXRUNTIME=0
RUN if [ "$WITH_ONNXRUNTIME" = "1" ] && [ -n "$TORCH_INDEX" ]; then \
      pip3 install --no-cache-dir --index-url "$TORCH_INDEX" onnxruntime-gpu; fi

WORKDIR /ros2_ws
COPY . src/sogmp_ros
RUN pip3 install --no-cache-dir numpy scipy tqdm matplotlib pyyaml rosbags scikit-learn \
 && . /opt/ros/jazzy/setup.sh \
 && colcon build --packages-select sogmp_ros \
 && echo '. /ros2_ws/install/setup.sh' >> /root/.bashrc

# the image's entrypoint sources /opt/ros; source the workspace too
ENTRYPOINT ["/bin/bash", "-c", ". /opt/ros/jazzy/setup.sh && . /ros2_ws/install/setup.sh && exec \"$@\"", "--"]
CMD ["ros2", "run", "sogmp_ros", "predictor", "--ros-args", "--params-file", "/ros2_ws/src/sogmp_ros/deploy/jetson/predictor_jetson.yaml"]
