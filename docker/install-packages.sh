#!/usr/bin/env bash
# Installs the image's build packages: scripts/packages.txt with the per-distribution changes of packages-image.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
. /etc/os-release
distro="${ID}-${VERSION_ID}"
case "$distro" in
  debian-12 | ubuntu-24.04) ;;
  *) echo "install-packages.sh: $distro is not a tested distribution; trying Debian 12 names" >&2 ;;
esac
packages=()
while read -r name; do
  [ -z "$name" ] && continue
  replacement="$name"
  while read -r rule_distro rule_name rule_to; do
    if [ "$rule_name" = "$name" ] && { [ "$rule_distro" = "*" ] || [ "$rule_distro" = "$distro" ]; }; then
      replacement="$rule_to"
    fi
  done < <(grep -v '^#' docker/packages-image.txt)
  [ "$replacement" != "-" ] && packages+=("$replacement")
done < <(grep -v '^#' scripts/packages.txt)
# ca-certificates: for mirrors reached over HTTPS.
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends ca-certificates "${packages[@]}"
rm -rf /var/lib/apt/lists/*
