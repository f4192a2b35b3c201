# The unveil server image: builds this checkout (CUDA for sm_80 and sm_90 when the base has nvcc), runs the CPU
# tests, and ships the binary with its libraries, the web client and the examples on a runtime base.
#
#   docker build -f docker/Dockerfile -t unveil:cuda .                         # on a host with the NVIDIA toolkit
#   docker/build-local.sh                                                      # CPU-only, from a local Debian 12 base
#
# The two bases must be the same distribution release (the C runtime is not copied), e.g. the devel and runtime
# flavours of one nvidia/cuda tag, or one local Debian 12 image for both.
ARG BASE_BUILD=nvidia/cuda:13.0.0-devel-ubuntu24.04
ARG BASE_RUNTIME=nvidia/cuda:13.0.0-runtime-ubuntu24.04

FROM ${BASE_BUILD} AS build
# auto: CUDA when nvcc is in the base, on: fail without it, off: CPU backend only.
ARG WITH_CUDA=auto
ARG CUDA_ARCHITECTURES=80;90
ARG BUILD_JOBS=2
# The tests read real data at TEST_DATA_DIR (podman build -v DATA:/src/shared/data:ro); RUN_TESTS=0 skips them.
ARG RUN_TESTS=1
ARG TEST_DATA_DIR=/src/shared/data
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src/unveil
# Packages first, on their own layer, so that a source change does not reinstall them.
COPY scripts/packages.txt scripts/packages.txt
COPY docker/install-packages.sh docker/packages-image.txt docker/
RUN docker/install-packages.sh
COPY . .
RUN WITH_CUDA="$WITH_CUDA" CUDA_ARCHITECTURES="$CUDA_ARCHITECTURES" BUILD_JOBS="$BUILD_JOBS" RUN_TESTS="$RUN_TESTS" \
    TEST_DATA_DIR="$TEST_DATA_DIR" docker/build-stage.sh /opt/unveil

FROM ${BASE_RUNTIME} AS runtime
COPY --from=build /opt/unveil /opt/unveil
# The copied libraries go on the loader's path; a fixed numeric user so that runAsNonRoot can verify it. The
# render proves that every library the binary needs came along.
RUN echo /opt/unveil/lib > /etc/ld.so.conf.d/unveil.conf && ldconfig \
    && (command -v useradd >/dev/null && useradd --system --uid 10001 --user-group --no-create-home \
        --home-dir /nonexistent --shell /usr/sbin/nologin unveil || true) \
    && mkdir -p /data \
    && /opt/unveil/bin/unveil render --volume demo:32 --view /opt/unveil/share/unveil/examples/demo-default.json \
        --out /tmp/unveil-smoke.png && rm /tmp/unveil-smoke.png
ENV PATH=/opt/unveil/bin:$PATH \
    UNVEIL_BIND=0.0.0.0 \
    UNVEIL_PORT=8080 \
    UNVEIL_WEB_DIR=/opt/unveil/share/unveil/web \
    UNVEIL_LOG_FORMAT=json
USER 10001:10001
WORKDIR /opt/unveil
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["/opt/unveil/bin/unveil", "health", "--timeout-ms", "4000"]
ENTRYPOINT ["/opt/unveil/bin/unveil-entrypoint"]
# The entry point adds the UNVEIL_* settings: this is `unveil serve --bind 0.0.0.0 --port 8080 --web-dir ...`.
CMD ["unveil", "serve"]
