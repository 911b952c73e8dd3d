# One image for every zencomp service; compose picks the command.
# Offline builds: put wheels in wheelhouse/ (pip wheel -w wheelhouse '.[cluster,ros2]') and
# the install uses them with no package index.
ARG BASE_IMAGE=python:3.11-slim
# the final stage's base: the same by default; .ci/base-image.sh passes one without pip
ARG RUNTIME_IMAGE=${BASE_IMAGE}

FROM ${BASE_IMAGE} AS build
# untagged after a build: .ci/base-image.sh removes images with this label
LABEL zencomp.stage=build
COPY . /src
# after the install, drop what is never loaded: PyBullet's example assets (pybullet_data and
# pybullet_envs) and its EGL renderer plug-in, the test suites numpy and scipy ship, pip and
# setuptools (nothing is installed into the image's environment after this stage), Dask's
# array, dataframe and bag collections (campaigns use only its scheduler), rosbags' bag
# readers and writers (the ROS 2 bridge uses its message definitions and CDR only, so it is
# installed without the compression and database libraries they need), and what
# only compiling against the packages uses (C headers, static and Cython sources, type stubs,
# numpy's SIMD test module); a library that two packages bundle byte for byte is kept once
RUN python3 -m venv /opt/zencomp \
 && if ls /src/wheelhouse/zencomp-*.whl >/dev/null 2>&1; then \
        /opt/zencomp/bin/pip install --no-cache-dir --no-index --find-links /src/wheelhouse \
            -c /src/constraints.txt 'zencomp[cluster]'; \
    else \
        /opt/zencomp/bin/pip install --no-cache-dir -c /src/constraints.txt '/src[cluster]'; \
    fi \
 && /opt/zencomp/bin/pip install --no-cache-dir --no-deps -c /src/constraints.txt \
        $(ls /src/wheelhouse/zencomp-*.whl >/dev/null 2>&1 && echo --no-index --find-links /src/wheelhouse) \
        rosbags xxhash \
 && cp -r /src/worlds /opt/zencomp/worlds \
 && site=$(/opt/zencomp/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])") \
 && rm -rf "$site/pybullet_data" "$site/pybullet_envs" "$site"/eglRenderer*.so \
 && /opt/zencomp/bin/python -m pip uninstall --yes --quiet pip setuptools \
 && find "$site/scipy" "$site/numpy" "$site/shapely" "$site/dask" "$site/distributed" "$site/tornado" \
        -type d \( -name tests -o -name test \) -prune -exec rm -rf {} + \
 && rm -rf "$site/dask/array" "$site/dask/dataframe" "$site/dask/bag" \
 && rm -rf "$site/rosbags/rosbag1" "$site/rosbags/rosbag2" "$site/rosbags/convert" \
        "$site/rosbags/highlevel" \
 && find "$site" \( -name '*.h' -o -name '*.a' -o -name '*.pxd' -o -name '*.pyx' -o -name '*.pyi' \
        -o -name '_simd.*.so' \) -delete \
 && rm -rf "$site/numpy/_core/include" \
 && for lib in "$site"/scipy.libs/*; do \
        twin="$site/numpy.libs/${lib##*/}"; \
        if [ -f "$twin" ] && cmp -s "$lib" "$twin"; then ln -sf "../numpy.libs/${lib##*/}" "$lib"; fi; \
    done \
 && find /opt/zencomp -name __pycache__ -prune -exec rm -rf {} +
# PyBullet's module ships with its symbol table (134 MB of its 140 MB), as do zenoh's,
# foxglove's and zstandard's: strip them, with binutils fetched for this stage only (a
# build without a package mirror keeps them whole), then check that each still loads and
# works; numpy's and scipy's extension modules are stripped too (3 MB), and shapely's GEOS,
# and lz4's, PyYAML's, msgpack's, psutil's and xxhash's modules (about 10 MB)
RUN site=$(/opt/zencomp/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])") \
 && if command -v strip >/dev/null || (apt-get update -qq \
        && apt-get install -y -qq --no-install-recommends binutils >/dev/null); then \
        strip --strip-unneeded "$site"/pybullet*.so "$site"/zenoh/*.so \
            "$site"/foxglove/*.so "$site"/zstandard/*.so "$site"/shapely.libs/*.so* \
            "$site"/shapely/*.so "$site"/lz4/*.so "$site"/lz4/*/*.so "$site"/yaml/*.so \
            "$site"/msgpack/*.so "$site"/psutil/*.so "$site"/xxhash/*.so; \
        find "$site/numpy" "$site/scipy" -name '*.so' -exec strip --strip-unneeded {} +; \
    else echo "no strip: the shared objects stay whole" >&2; fi \
 && /opt/zencomp/bin/python -B -c "import pybullet as p, zenoh, foxglove, zstandard, cv2, shapely, numpy as np, lz4.frame, yaml, msgpack, psutil, distributed; \
from scipy.optimize import linear_sum_assignment; from scipy.spatial import cKDTree; from scipy import stats; \
p.connect(p.DIRECT); p.stepSimulation(); linear_sum_assignment(np.eye(3)); \
cKDTree(np.eye(3)).query_pairs(1.5); stats.t.ppf(0.975, 9); np.linalg.lstsq(np.eye(3), np.ones(3)); \
from scipy.linalg import solve; solve(np.eye(3), np.ones(3)); cv2.imencode('.png', np.zeros((4, 4), np.uint8)); \
import xxhash; xxhash.xxh3_128_digest(b'')"

# byte-compile what the services import (and only that, about 8 MB): a container then starts
# without compiling numpy, scipy and the rest on each start (the image never writes bytecode)
# (every service with a __main__.py, the ROS 2 bridge's messages included)
RUN /opt/zencomp/bin/python -c "import importlib, pathlib, services; \
from services.core.registry import TASKS; \
[importlib.import_module(f'services.{p.parent.name}.__main__') \
 for p in sorted(pathlib.Path(services.__path__[0]).glob('*/__main__.py'))]; \
[TASKS.get(name) for name in TASKS.names()]; \
import services.cli.main, services.trials.lockstep, services.trials.campaign, services.trials.executors; \
import services.ros2.bridge"

FROM ${RUNTIME_IMAGE}
ENV VIRTUAL_ENV=/opt/zencomp \
    PATH=/opt/zencomp/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    ZENCOMP_WORLDS=/opt/zencomp/worlds \
    ZENOH_MODE=client \
    ZENOH_CONNECT=tcp/router:7447
COPY --from=build /opt/zencomp /opt/zencomp
RUN useradd --create-home --uid 10001 zencomp \
 && mkdir -p /results && chown zencomp /results
USER zencomp
WORKDIR /home/zencomp
# on the bus with a visible liveliness token (ZENCOMP_SERVICE); every 30 s keeps its cost low
HEALTHCHECK --interval=30s --timeout=5s --start-period=15s --retries=3 \
    CMD ["zencomp", "health"]
CMD ["zencomp", "--help"]
