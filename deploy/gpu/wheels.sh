#!/usr/bin/env bash
# The wheels the GPU image lacks, for its Python 3.12 (device tool README: carry ".whl" and pip install them there):
# rosbags and its compiled needs, for `sogmp extract` / `sogmp replay` in deploy/gpu/train_sogmp_pp.sh. The versions
# are those of the CPU venv that the project's tests ran with (session 32); .whl/ is git-ignored.
set -eu
rm -rf .whl && mkdir -p .whl
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d .whl \
    rosbags==0.11.9 apsw==3.55.0.0 backports.zstd==1.9.0 lz4==4.4.5 ruamel.yaml==0.19.1
ls .whl
