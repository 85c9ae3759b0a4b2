# The farm image: one `farm` binary (coordinator, worker, local, submit, ...) with OSMesa, the
# Mesa EGL libraries and MuJoCo, each installed by scripts/setup.sh — the script CI runs.
# Build from the repository root:  docker build -f deploy/Dockerfile -t farm:0.1.0 .
# Without a registry, deploy/image.sh builds the same image (same runtime step, layout, user,
# entry point) from a debootstrap root; tests/cluster.rs runs that one.

# The toolchain CI builds and tests with.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
# Full set-up (C toolchain, GL headers, MuJoCo from the PyPI wheel into .cache/mujoco/lib, venv),
# less the browser the console's tests drive. The `dist` profile is release with whole-program LTO:
# the same labels, labelled faster (docs/benchmarks.md "Code generation").
RUN bash scripts/setup.sh --no-browser && cargo build --profile dist --locked --bin farm

FROM debian:bookworm-slim AS runtime
WORKDIR /opt/farm
COPY scripts/setup.sh scripts/setup.sh
# Runtime set-up only: libosmesa6, libegl1, libegl-mesa0 (no compiler, no Python).
RUN bash scripts/setup.sh --runtime
# The binary's rpath is $ORIGIN/../../.cache/mujoco/lib: keep the repository's layout (and the
# path the manifests in deploy/k8s run).
COPY --from=build /src/.cache/mujoco/lib /opt/farm/.cache/mujoco/lib
COPY --from=build /src/target/dist/farm /opt/farm/target/release/farm
RUN useradd --system --uid 10001 --home-dir /var/lib/farm --create-home farm
USER 10001
ENV FARM_COORDINATOR=http://farm-coordinator:7070
EXPOSE 7070 9090
ENTRYPOINT ["/opt/farm/target/release/farm"]
CMD ["--help"]
