#!/usr/bin/env bash
# Builds the farm image on a machine with Docker but no container registry: a Debian 12 root
# from debootstrap, the runtime libraries installed into it by scripts/setup.sh --runtime (the
# same step deploy/Dockerfile's runtime stage runs), the `farm` binary and the MuJoCo library
# added at the paths the binary's rpath names, then `docker import`. The result is the image
# deploy/Dockerfile builds where a registry exists, under the tag deploy/k8s names.
#
#   deploy/image.sh                      # cargo build --profile dist, then the image farm:0.1.0
#   deploy/image.sh --binary PATH        # an already built farm binary instead (tests/cluster.rs)
#   deploy/image.sh --tag NAME:TAG       # another tag
#   deploy/image.sh --store              # the object store's image farm-store:0.1.0 instead:
#                                        # the same base root with s3s-fs (scripts/setup.sh --cluster)
#   deploy/image.sh --base-only          # only the cached base root (for other images over it)
#
# Needs root (debootstrap, chroot), debootstrap (installed here when missing) and docker. A
# --binary (or the one built here) links against this host's glibc: build it on Debian 12 (or
# older), as the base root is.
# The base root is cached in .cache/image/ and rebuilt only when this script's package list
# changes; the binary layer is made fresh every time. Idempotent.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
tag=""
binary=""
base_only=0
store=0
while [ $# -gt 0 ]; do
  case "$1" in
    --tag) tag="${2:?--tag needs NAME:TAG}"; shift 2 ;;
    --binary) binary="${2:?--binary needs a path}"; shift 2 ;;
    --base-only) base_only=1; shift ;;
    --store) store=1; shift ;;
    *) echo "image: unknown argument $1 (expected --tag NAME:TAG, --binary PATH, --store, --base-only)" >&2; exit 2 ;;
  esac
done
if [ -z "$tag" ]; then
  if [ "$store" = 1 ]; then tag="farm-store:0.1.0"; else tag="farm:0.1.0"; fi
fi
say() { echo "image: $*" >&2; }
[ "$(id -u)" = 0 ] || { say "error: needs root (debootstrap and chroot)"; exit 1; }
command -v docker >/dev/null 2>&1 || { say "error: docker not found"; exit 1; }
if ! command -v debootstrap >/dev/null 2>&1; then
  say "installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap >/dev/null
fi

suite=bookworm
mirror="${FARM_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
# The base root's identity: what goes into it (the suite, the runtime step of setup.sh and
# this recipe's version, bumped when the steps below change). A change to any rebuilds it.
recipe=1
key=$( { echo "$suite $recipe"; sed -n '/^if \[ "$runtime" = 1 \]/,/^fi/p' "$root/scripts/setup.sh"; } \
  | sha256sum | cut -c1-16)
cache="$root/.cache/image"
base="$cache/base-$suite-$key"
started=$(date +%s)

# What debootstrap may leave mounted in a root it did not finish; never followed by rm -rf.
unmount_in() {
  for m in proc sys dev/pts dev; do
    mountpoint -q "$1/$m" 2>/dev/null && umount -l "$1/$m" 2>/dev/null || true
  done
}
if [ ! -f "$base/.farm-base-ok" ]; then
  mkdir -p "$cache"
  # Older base roots, and unfinished ones whose build (tmp-PID) is no longer running.
  for old in "$cache"/base-* "$cache"/tmp-*; do
    [ -e "$old" ] || continue
    pid="${old##*/tmp-}"
    if [ "$pid" != "$old" ] && [ -d "/proc/$pid" ]; then continue; fi
    unmount_in "$old"
    rm -rf --one-file-system "$old"
  done
  tmp="$cache/tmp-$$"
  trap 'unmount_in "$tmp"; rm -rf --one-file-system "$tmp"' EXIT
  mkdir -p "$tmp"
  say "debootstrap $suite (minbase) from $mirror into $tmp"
  debootstrap --variant=minbase "$suite" "$tmp" "$mirror" >"$cache/debootstrap.log" 2>&1 \
    || { say "error: debootstrap failed; see $cache/debootstrap.log"; tail -n 20 "$cache/debootstrap.log" >&2; exit 1; }
  # The runtime libraries, by the same script and flag the Dockerfile's runtime stage uses.
  install -D -m 0755 "$root/scripts/setup.sh" "$tmp/opt/farm/scripts/setup.sh"
  chroot "$tmp" bash /opt/farm/scripts/setup.sh --runtime
  chroot "$tmp" useradd --system --uid 10001 --home-dir /var/lib/farm --create-home farm
  # What an image needs no copy of: apt's caches, docs, man pages, the debootstrap log.
  rm -rf "$tmp"/var/cache/apt/archives/*.deb "$tmp"/var/lib/apt/lists/* \
    "$tmp"/usr/share/doc/* "$tmp"/usr/share/man/* "$tmp"/debootstrap
  touch "$tmp/.farm-base-ok"
  unmount_in "$tmp"
  mv "$tmp" "$base"
  trap - EXIT
  say "base root ready in $(( $(date +%s) - started )) s: $base"
fi
if [ "$base_only" = 1 ]; then
  echo "$base"
  exit 0
fi

layer="$cache/layer-$$"
trap 'rm -rf --one-file-system "$layer"' EXIT
if [ "$store" = 1 ]; then
  # The object store: s3s-fs serves the folder /data over the S3 protocol (SigV4 auth), one
  # bucket per sub-folder; farm-datasets exists from the start (a new named volume copies it).
  s3s="${binary:-$root/.cache/s3s-fs/bin/s3s-fs}"
  [ -x "$s3s" ] || { say "error: no s3s-fs at $s3s; run scripts/setup.sh --cluster first"; exit 1; }
  mkdir -p "$layer/usr/local/bin" "$layer/data/farm-datasets"
  install -m 0755 "$s3s" "$layer/usr/local/bin/s3s-fs"
  chown -R 10001:10001 "$layer/data"
  entry='["/usr/local/bin/s3s-fs"]'
  changes=(--change 'WORKDIR /data' --change 'EXPOSE 9000')
else
  if [ -z "$binary" ]; then
    say "building farm (cargo build --profile dist, the Dockerfile's profile)"
    (cd "$root" && bash scripts/setup.sh --no-browser && cargo build --profile dist --locked --bin farm)
    binary="$root/target/dist/farm"
  fi
  [ -x "$binary" ] || { say "error: $binary is not an executable farm binary"; exit 1; }
  lib="$root/.cache/mujoco/lib"
  ls "$lib"/libmujoco.so.* >/dev/null 2>&1 \
    || { say "error: no MuJoCo library in $lib; run scripts/setup.sh first"; exit 1; }
  # The binary layer: the rpath is $ORIGIN/../../.cache/mujoco/lib, so keep the repository's
  # layout under /opt/farm (the path the manifests in deploy/k8s run).
  mkdir -p "$layer/opt/farm/target/release" "$layer/opt/farm/.cache/mujoco"
  cp -a "$lib" "$layer/opt/farm/.cache/mujoco/lib"
  install -m 0755 "$binary" "$layer/opt/farm/target/release/farm"
  entry='["/opt/farm/target/release/farm"]'
  changes=(--change 'WORKDIR /opt/farm'
    --change 'ENV FARM_COORDINATOR=http://farm-coordinator:7070'
    --change 'ENV PATH=/opt/farm/target/release:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin'
    --change 'EXPOSE 7070 9090'
    --change 'CMD ["--help"]')
fi
say "importing $tag"
tar --numeric-owner -C "$base" --exclude=./.farm-base-ok -c . \
  | tar --numeric-owner -C "$layer" -x
tar --numeric-owner -C "$layer" -c . | docker import \
  --change 'USER 10001' "${changes[@]}" --change "ENTRYPOINT $entry" \
  - "$tag" >/dev/null
size=$(docker image inspect --format '{{.Size}}' "$tag")
say "ok: $tag, $(( size / 1024 / 1024 )) MiB, in $(( $(date +%s) - started )) s"
