#!/usr/bin/env bash
# Builds the OCI image without a Docker engine (buildah, chroot isolation, vfs storage, a local
# debian:bookworm base made by debootstrap), then smoke-tests it: starts the server from the
# image's root filesystem, calls it with the image's client, checks the reply, reports the size.
# Needs root and Debian's buildah and debootstrap. usage: docker/build-oci.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export STORAGE_DRIVER=vfs BUILDAH_ISOLATION=chroot
work=${EQUIDIFF_OCI_WORK:-/var/tmp/equidiff-oci}
mkdir -p "$work"
if ! buildah --storage-driver vfs images --format '{{.Name}}' | grep -q 'localhost/debian-bookworm'; then
  echo "making a debian:bookworm base with debootstrap..." >&2
  rm -rf "$work/rootfs"
  debootstrap --variant=minbase bookworm "$work/rootfs" >/dev/null
  tar -C "$work/rootfs" -c . | buildah --storage-driver vfs import - localhost/debian-bookworm:latest >/dev/null 2>&1 || {
    ctr=$(buildah --storage-driver vfs from scratch)
    mnt=$(buildah --storage-driver vfs mount "$ctr")
    cp -a "$work/rootfs/." "$mnt/"
    buildah --storage-driver vfs umount "$ctr" >/dev/null
    buildah --storage-driver vfs commit "$ctr" localhost/debian-bookworm:latest >/dev/null
    buildah --storage-driver vfs rm "$ctr" >/dev/null
  }
fi
echo "building the image..." >&2
buildah --storage-driver vfs bud --isolation chroot --build-arg BASE_IMAGE=localhost/debian-bookworm:latest \
  -f docker/Dockerfile -t localhost/equidiff-serve:latest .
size=$(buildah --storage-driver vfs images --format '{{.Size}}' localhost/equidiff-serve:latest | head -1)
echo "image size: $size" >&2
# Smoke test: run the image's own binaries in its root filesystem.
ctr=$(buildah --storage-driver vfs from localhost/equidiff-serve:latest)
mnt=$(buildah --storage-driver vfs mount "$ctr")
trap 'kill $srv 2>/dev/null || true; buildah --storage-driver vfs umount "$ctr" >/dev/null; buildah --storage-driver vfs rm "$ctr" >/dev/null' EXIT
chroot --userspec=10001 "$mnt" /usr/local/bin/equidiff_server --weights /opt/equidiff/weights/equidiff-us101.safetensors \
  --address 127.0.0.1:50951 --metrics_address 127.0.0.1:9951 &
srv=$!
for i in $(seq 1 50); do chroot "$mnt" /usr/local/bin/equidiff_client health --address 127.0.0.1:50951 >/dev/null 2>&1 && break; sleep 0.2; done
cp examples/scenes/us101-test-0.json "$mnt/tmp/scene.json"
out=$(chroot "$mnt" /usr/local/bin/equidiff_client predict --address 127.0.0.1:50951 --scene /tmp/scene.json \
      --sampler ddim --ddim_steps 10 --samples 8)
echo "$out"
echo "$out" | grep -q "^  5.0 " || { echo "smoke test failed: no 5 s row in the reply" >&2; exit 1; }
echo "smoke test passed; image size $size"
