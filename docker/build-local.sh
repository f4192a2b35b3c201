#!/usr/bin/env bash
# Builds the image without Docker or a registry: a Debian 12 base made with debootstrap, then podman (chroot).
#
#   docker/build-local.sh [--head] [--check | --check-only]
#
#   --head        build the committed tree (git archive HEAD) instead of the working tree
#   --check       afterwards run the image on the host network and ask it for /api/v1/health
#   --check-only  the check alone, on the image built before
#
# Settings (environment): UNVEIL_IMAGE (default localhost/unveil:cpu), UNVEIL_BASE_DIR (the debootstrap folder,
# kept for the next run; default /var/tmp/unveil-debian-bookworm), UNVEIL_DEBIAN_MIRROR, UNVEIL_BUILD_JOBS (default
# 2), UNVEIL_TEST_DATA (the real test data, default ../shared/data beside the checkout; without it no tests run),
# UNVEIL_CHECK_PORT (default 18080).
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD

use_head=0
check=0
build=1
for arg in "$@"; do
  case "$arg" in
    --head) use_head=1 ;;
    --check) check=1 ;;
    --check-only) check=1 build=0 ;;
    -h | --help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-local.sh: unknown option '$arg'" >&2; exit 2 ;;
  esac
done

image=${UNVEIL_IMAGE:-localhost/unveil:cpu}
base_image=localhost/debian:bookworm
base_dir=${UNVEIL_BASE_DIR:-/var/tmp/unveil-debian-bookworm}
mirror=${UNVEIL_DEBIAN_MIRROR:-http://deb.debian.org/debian}
jobs=${UNVEIL_BUILD_JOBS:-2}
test_data=${UNVEIL_TEST_DATA:-$repo/../shared/data}
check_port=${UNVEIL_CHECK_PORT:-18080}

sudo=""
[ "$(id -u)" = 0 ] || sudo="sudo"
say() { echo "build-local.sh: $*"; }

missing=()
command -v podman >/dev/null || missing+=(podman)
command -v debootstrap >/dev/null || missing+=(debootstrap)
if [ "${#missing[@]}" -gt 0 ]; then
  say "installing ${missing[*]}"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ "$build" = 1 ]; then
  start=$(date +%s)
  # The base: made once, then reused from the folder (and from podman's store when the image is already there).
  if [ ! -d "$base_dir" ]; then
    say "debootstrap --variant=minbase bookworm $base_dir"
    $sudo rm -rf "$base_dir.partial"
    $sudo debootstrap --variant=minbase bookworm "$base_dir.partial" "$mirror"
    # The updates and security suites too, so that the image gets the fixes CI's Debian 12 has.
    security=${mirror%/debian}/debian-security
    printf 'deb %s bookworm main\ndeb %s bookworm-updates main\ndeb %s bookworm-security main\n' \
      "$mirror" "$mirror" "$security" | $sudo tee "$base_dir.partial/etc/apt/sources.list" >/dev/null
    $sudo rm -rf "$base_dir.partial/var/cache/apt/archives/"*.deb
    $sudo mv "$base_dir.partial" "$base_dir"
  fi
  if ! $sudo podman image exists "$base_image"; then
    say "podman import $base_dir as $base_image"
    $sudo tar -C "$base_dir" -c . | $sudo podman import - "$base_image" >/dev/null
  fi
  base_done=$(date +%s)

  context=$repo
  if [ "$use_head" = 1 ]; then
    context=$(mktemp -d /var/tmp/unveil-context.XXXXXX)
    trap '$sudo rm -rf "$context"' EXIT
    git -C "$repo" archive HEAD | tar -x -C "$context"
    say "building the committed tree $(git -C "$repo" rev-parse --short HEAD)"
  fi

  test_args=()
  if [ -d "$test_data" ]; then
    test_args=(-v "$(cd "$test_data" && pwd):/src/shared/data:ro")
  else
    say "no test data at $test_data: the image builds without running the tests"
    test_args=(--build-arg RUN_TESTS=0)
  fi

  # docker format: the OCI format has no HEALTHCHECK. chroot isolation: no container runtime needed for RUN steps.
  say "podman build $image"
  $sudo podman build --isolation=chroot --format docker --pull=never \
    --build-arg BASE_BUILD="$base_image" --build-arg BASE_RUNTIME="$base_image" \
    --build-arg WITH_CUDA=off --build-arg BUILD_JOBS="$jobs" \
    "${test_args[@]}" -f "$context/docker/Dockerfile" -t "$image" "$context"
  done_at=$(date +%s)
  size=$($sudo podman image inspect "$image" --format '{{.Size}}')
  say "base $((base_done - start)) s, image build $((done_at - base_done)) s, $image is $((size / 1000000)) MB"
fi

if [ "$check" = 1 ]; then
  # Asks the server for its health through the command prefix given (inside the image), then from the host.
  probe() {
    for _ in $(seq 1 90); do
      if "$@" unveil health --timeout-ms 1000 >/dev/null 2>&1; then
        say "health (unveil health in the image): $("$@" unveil health)"
        if command -v curl >/dev/null; then
          say "health (curl from the host): $(curl -fsS "http://127.0.0.1:$check_port/api/v1/health")"
        fi
        return 0
      fi
      sleep 1
    done
    return 1
  }
  env_args=(UNVEIL_BIND=127.0.0.1 UNVEIL_PORT="$check_port" UNVEIL_DEMO_SIZE=64 UNVEIL_BACKEND=cpu)
  name=unveil-check-$$
  say "podman run $image (read-only, host network) on 127.0.0.1:$check_port"
  if $sudo podman run -d --rm --name "$name" --network=host --read-only --tmpfs /tmp \
    "${env_args[@]/#/--env=}" "$image" >/dev/null; then
    ok=1
    probe $sudo podman exec "$name" && ok=0
    [ "$ok" = 0 ] || { say "not healthy; its log:"; $sudo podman logs "$name" | tail -20; }
    $sudo podman stop -t 5 "$name" >/dev/null || true
    exit "$ok"
  fi
  # Where containers cannot start (a sandbox that refuses their resource limits), run the image's own files:
  # its file system, mounted read-only, as the root of a chroot, as the image's user, through its entry point.
  say "podman run failed: running the image's file system in a chroot instead"
  root=$($sudo podman image mount "$image")
  env_format='{{range .Config.Env}}{{println .}}{{end}}'
  mapfile -t image_env < <($sudo podman image inspect "$image" --format "$env_format" | grep -v '^$')
  in_root=(env -i "${image_env[@]}" "${env_args[@]}" "$(command -v chroot)" --userspec=10001:10001)
  in_image() { $sudo "${in_root[@]}" "$root" "$@"; }
  (exec $sudo "${in_root[@]}" "$root" /opt/unveil/bin/unveil-entrypoint unveil serve > "/tmp/$name.log" 2>&1) &
  server=$!
  ok=1
  probe in_image && ok=0
  [ "$ok" = 0 ] || { say "not healthy; its log:"; tail -20 "/tmp/$name.log"; }
  $sudo kill "$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
  $sudo podman image unmount "$image" >/dev/null || true
  exit "$ok"
fi
