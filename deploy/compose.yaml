# A farm cluster on one Docker host, each service its own host on the private network `farm`:
# the coordinator with its state volume, the workers (scale them), an S3-compatible object store
# (s3s-fs, image farm-store) the datasets go to, and `farm`, the CLI for an operator's commands.
# The images come from deploy/image.sh (no registry needed); docs/operators.md walks through it,
# and tests/cluster.rs runs these commands (with its own tokens, ports and folders) and injects
# faults:
#
#   export FARM_OPERATOR_TOKEN=$(openssl rand -hex 16) FARM_WORKER_TOKEN=$(openssl rand -hex 16)
#   export FARM_S3_KEY=$(openssl rand -hex 16)
#   docker-compose -p farm -f deploy/compose.yaml up -d --scale worker=3
#   docker-compose -p farm -f deploy/compose.yaml run --rm farm submit /jobs/demo.toml
#   docker-compose -p farm -f deploy/compose.yaml run --rm farm status 1 --watch
#
# Variables (all but the three secrets have defaults): FARM_IMAGE, FARM_STORE_IMAGE, FARM_JOBS
# (a folder of job specs, mounted at /jobs), FARM_S3_DATA (the store's folder: a named volume
# unless an absolute path, which must hold farm-datasets/ and belong to uid 10001),
# FARM_GRPC_PORT, FARM_CONSOLE_PORT, FARM_METRICS_PORT, FARM_S3_PORT (published on the host's
# loopback only).
version: "3.8"

x-s3-env: &s3-env
  AWS_ENDPOINT_URL: http://s3:9000
  # The store is reached over the private network only, so plain HTTP.
  AWS_ALLOW_HTTP: "true"
  AWS_ACCESS_KEY_ID: farm
  AWS_SECRET_ACCESS_KEY: ${FARM_S3_KEY:?export FARM_S3_KEY (the store's secret key)}
  AWS_REGION: us-east-1

services:
  s3:
    image: ${FARM_STORE_IMAGE:-farm-store:0.1.0}
    command:
      - --host=0.0.0.0
      - --port=9000
      - --access-key=farm
      # s3s-fs takes its key as an argument only (visible to `docker inspect` on this host).
      - --secret-key=${FARM_S3_KEY:?export FARM_S3_KEY (the store's secret key)}
      - /data
    volumes:
      - ${FARM_S3_DATA:-s3-data}:/data
    ports:
      - 127.0.0.1:${FARM_S3_PORT:-9000}:9000
    networks: [farm]
    restart: unless-stopped

  farm-coordinator:
    image: ${FARM_IMAGE:-farm:0.1.0}
    # The arguments of deploy/k8s/base/coordinator-statefulset.yaml, with the console served to
    # the host's loopback (published below) and jobs allowed to write to the store's bucket.
    command:
      - coordinator
      - --listen=0.0.0.0:7070
      - --state=/var/lib/farm/state
      - --metrics=0.0.0.0:9090
      - --metrics-public
      - --console=0.0.0.0:8080
      - --console-public
      - --allow-out=s3://farm-datasets
    environment:
      <<: *s3-env
      FARM_OPERATOR_TOKEN: ${FARM_OPERATOR_TOKEN:?export FARM_OPERATOR_TOKEN}
      FARM_WORKER_TOKEN: ${FARM_WORKER_TOKEN:?export FARM_WORKER_TOKEN}
      RUST_LOG: info
    volumes:
      # The image's /var/lib/farm belongs to the farm user (uid 10001); a new named volume
      # copies that ownership.
      - coordinator-state:/var/lib/farm
    ports:
      - 127.0.0.1:${FARM_GRPC_PORT:-7070}:7070
      - 127.0.0.1:${FARM_CONSOLE_PORT:-8080}:8080
      - 127.0.0.1:${FARM_METRICS_PORT:-9090}:9090
    networks: [farm]
    depends_on: [s3]
    restart: unless-stopped
    stop_grace_period: 30s

  worker:
    image: ${FARM_IMAGE:-farm:0.1.0}
    # The arguments of deploy/k8s/base/worker-deployment.yaml; shards are staged in /tmp before
    # they are uploaded, so a worker needs no shared volume.
    command:
      - worker
      - --coordinator=http://farm-coordinator:7070
      - --threads=1
      - --give-up-s=300
    environment:
      <<: *s3-env
      FARM_WORKER_TOKEN: ${FARM_WORKER_TOKEN:?export FARM_WORKER_TOKEN}
      LP_NUM_THREADS: "1"
      RUST_LOG: info
    networks: [farm]
    depends_on: [farm-coordinator]
    restart: unless-stopped
    # SIGTERM hands the worker's lease back (drain); a label task may take a while to reach it.
    stop_grace_period: 60s

  # `docker-compose run --rm farm <command>`: submit, status, cancel, inspect s3://... from
  # inside the network, with the operator token.
  farm:
    image: ${FARM_IMAGE:-farm:0.1.0}
    profiles: [tools]
    environment:
      <<: *s3-env
      FARM_COORDINATOR: http://farm-coordinator:7070
      FARM_OPERATOR_TOKEN: ${FARM_OPERATOR_TOKEN:?export FARM_OPERATOR_TOKEN}
    volumes:
      - ${FARM_JOBS:-./jobs}:/jobs:ro
    networks: [farm]

networks:
  farm:
    driver: bridge

volumes:
  coordinator-state:
  s3-data:
