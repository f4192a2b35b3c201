#!/bin/sh
# Renders deploy/k8s with `kubectl kustomize` (no cluster needed) and runs the checker on what a cluster would get.
# usage: check_kustomize.sh KUBECTL PYTHON CHECKER REPO OUT_DIR
set -eu
kubectl=$1 python=$2 checker=$3 repo=$4 out=$5
mkdir -p "$out"
"$kubectl" kustomize "$repo/deploy/k8s" > "$out/kustomized.yaml"
exec "$python" "$checker" "$repo" --kustomized "$out/kustomized.yaml"
