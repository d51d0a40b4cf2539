# zennav: one image for every service of the stack (docker-compose.yml runs one container per
# service, as `zennav up` runs one process per service).
#
# The image installs from a wheelhouse built on the host, never from an index, so it builds
# without internet (behind a proxy pip cannot verify, or on a robot):
#
#   .venv/bin/pip wheel --wheel-dir build/wheelhouse '.[viz]'  # the project and every dependency
#   docker build -t zennav:latest .                         # base: python:3.11-slim
#   docker build --build-arg BASE_IMAGE=zennav-base:bookworm -t zennav:latest .
#
# BASE_IMAGE needs python3 (>= 3.11, the wheels are cp311) with the venv module and glibc
# >= 2.28 (manylinux wheels); `make compose-test` makes one from a debootstrapped Debian
# bookworm (scripts/compose_test.sh).
ARG BASE_IMAGE=python:3.11-slim

# Stage 1: the venv, from the wheelhouse (its 150 MB of wheels stay out of the final image).
FROM ${BASE_IMAGE} AS venv
COPY build/wheelhouse/ /tmp/wheelhouse/
RUN python3 -c 'import sys; assert sys.version_info >= (3, 11), sys.version' \
    && python3 -m venv /opt/zennav/venv \
    && PIP_DISABLE_PIP_VERSION_CHECK=1 /opt/zennav/venv/bin/pip install --no-cache-dir \
        --no-index --find-links /tmp/wheelhouse 'zennav[viz]'

# Stage 2: the image.
FROM ${BASE_IMAGE}
ENV PYTHONUNBUFFERED=1 \
    MPLBACKEND=Agg \
    PATH=/opt/zennav/venv/bin:$PATH
COPY --from=venv /opt/zennav/venv/ /opt/zennav/venv/

# The stack configs (configs/compose.yaml: explicit loopback endpoints for containers) and the
# scenario they name (../zennav/scenarios/, relative to the config file).
COPY configs/ /opt/zennav/configs/
COPY zennav/scenarios/ /opt/zennav/zennav/scenarios/
COPY maps/ /opt/zennav/maps/
# The default stack config (configs/stack.yaml, which `zennav up` and `zennav simulate` read
# beside the installed packages, as in a checkout) is the copied one.
RUN ln -s /opt/zennav/configs \
    "$(python -c 'import pathlib, zennav; print(pathlib.Path(zennav.__file__).resolve().parents[1])')/configs"

# Compile the numba kernels once, into the image (cached beside the installed sources), so a
# container is ready in seconds instead of compiling them on start.
RUN cd / && zennav simulate /opt/zennav/zennav/scenarios/paper_fusion.yaml --json

WORKDIR /
CMD ["zennav", "--help"]
