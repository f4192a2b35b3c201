#!/usr/bin/env bash
# Packs fuzz targets of build-fuzz/ (by default the loaders and track readers) (scripts/fuzz.sh builds them) into .gpu/fuzz.tar.xz
# for bench/gpu/fuzz_beside.sh: stripped of debug information and compressed together (xz -9 keeps what the
# targets share once: about 5 MB for ten), beside the GPU bundle whose libraries they load.
# usage: [FUZZ_TARGETS="a b"] bench/gpu/prepare_fuzz.sh   (after bench/gpu/prepare_all.sh, which makes .gpu/); the
#        targets most in need of CPU time come first
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
dir=${GPU_DIR:-.gpu}
targets=${FUZZ_TARGETS:-"dicom metaimage nifti raw_sidecar nrrd_attached vti nrrd_detached tracks_csv tracks_json tracks_gzip"}
for t in $targets; do cmake --build build-fuzz --target "fuzz_$t" > /dev/null; done
stage=$(mktemp -d)
for t in $targets; do
  cp "build-fuzz/fuzz/fuzz_$t" "$stage/"
  strip --strip-debug "$stage/fuzz_$t"
done
# The libraries the targets load that the GPU bundle may not hold (the HTTP targets' Boost.System), beside them in
# lib/; the C library family comes from the machine.
mkdir -p "$stage/lib"
for t in $targets; do
  ldd "$stage/fuzz_$t" | awk '/=> \// {print $3}' | while read -r lib; do
    case "$(basename "$lib")" in
      libc.so*|libm.so*|libpthread.so*|libdl.so*|librt.so*|ld-linux*|libgcc_s.so*|libstdc++.so*) ;;
      *) cp -L -n "$lib" "$stage/lib/" ;;
    esac
  done
done
# In the list's order: bench/gpu/fuzz_beside.sh gives cores to the targets in the order the archive holds them.
tar -C "$stage" -cf - $(for t in $targets; do echo "fuzz_$t"; done) lib | xz -9 -T1 > "$dir/fuzz.tar.xz"
rm -rf "$stage"
git rev-parse --short HEAD > "$dir/fuzz.commit"
du -h "$dir/fuzz.tar.xz"
