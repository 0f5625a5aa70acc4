#!/usr/bin/env bash
# Makes, on a machine that cannot pull from a container registry, local
# stand-ins for the two public base images deploy/Dockerfile names:
#
#   localhost/latentpick-base/debian:bookworm-slim   for docker.io/library/debian:bookworm-slim
#   localhost/latentpick-base/rust:bookworm          for docker.io/library/rust:1.95-slim-bookworm
#
#   bash deploy/base-images.sh            # needs root, buildah and debootstrap
#
# The Debian image is a debootstrap of bookworm (minbase) with ca-certificates,
# stripped of documentation, man pages, locales and apt lists, as the official
# slim image is. The Rust image adds gcc and libc6-dev, as the official one
# does, and this machine's own Rust toolchain (no rustup server is reachable
# here), installed where the official image keeps cargo (/usr/local/cargo/bin
# on PATH). Both carry the CA certificates this machine
# trusts, so builds inside them reach the package registries through this
# network's egress proxy; an image built on an ordinary network needs none
# of this. Run again with FORCE=1 to rebuild.
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "base-images.sh needs root (debootstrap, buildah)" >&2; exit 1; }
command -v buildah >/dev/null && command -v debootstrap >/dev/null ||
  { echo "install buildah and debootstrap (apt-get install buildah debootstrap)" >&2; exit 1; }

DEBIAN_IMAGE=localhost/latentpick-base/debian:bookworm-slim
RUST_IMAGE=localhost/latentpick-base/rust:bookworm
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
WORK="${WORK:-/var/tmp/latentpick-base}"
export BUILDAH_ISOLATION=chroot

have_image() { [ -z "${FORCE:-}" ] && buildah inspect --type image "$1" >/dev/null 2>&1; }

trusted_cas() {
  # The certificates this machine adds to Debian's bundle (for example an
  # egress proxy's CA); the image's own ca-certificates package has the rest.
  ls /usr/local/share/ca-certificates/*.crt 2>/dev/null || true
}

if have_image "$DEBIAN_IMAGE"; then
  echo "$DEBIAN_IMAGE already built"
else
  mkdir -p "$WORK"
  rootfs="$WORK/rootfs"
  rm -rf "$rootfs"
  debootstrap --variant=minbase --include=ca-certificates bookworm "$rootfs" "$MIRROR"
  for ca in $(trusted_cas); do cp "$ca" "$rootfs/usr/local/share/ca-certificates/"; done
  chroot "$rootfs" update-ca-certificates --fresh >/dev/null
  cat >"$rootfs/etc/apt/sources.list" <<EOF
deb $MIRROR bookworm main
deb $MIRROR bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
EOF
  # What the official slim image leaves out.
  cat >"$rootfs/etc/dpkg/dpkg.cfg.d/docker-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-exclude /usr/share/lintian/*
EOF
  find "$rootfs/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete
  rm -rf "$rootfs"/usr/share/{man,info,locale,lintian}/* "$rootfs"/var/lib/apt/lists/* \
    "$rootfs"/var/cache/apt/*.bin "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/log/*.log
  ctr=$(buildah from scratch)
  mnt=$(buildah mount "$ctr")
  cp -a "$rootfs"/. "$mnt"/
  buildah umount "$ctr"
  buildah config --env PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin --cmd bash "$ctr"
  buildah commit --rm "$ctr" "$DEBIAN_IMAGE"
  rm -rf "$rootfs"
fi

if have_image "$RUST_IMAGE"; then
  echo "$RUST_IMAGE already built"
else
  toolchain="$(rustc --print sysroot)"
  ctr=$(buildah from "$DEBIAN_IMAGE")
  buildah run "$ctr" -- sh -c 'apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends gcc libc6-dev >/dev/null && rm -rf /var/lib/apt/lists/*'
  mnt=$(buildah mount "$ctr")
  mkdir -p "$mnt/usr/local/cargo"
  # bin/ (cargo, rustc, ...), lib/ (librustc_driver, the std rlibs), libexec/;
  # not share/ (docs, 0.8 GB).
  cp -a "$toolchain"/bin "$toolchain"/lib "$toolchain"/libexec "$mnt/usr/local/cargo/"
  buildah umount "$ctr"
  buildah config --env CARGO_HOME=/usr/local/cargo \
    --env PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin "$ctr"
  buildah run "$ctr" -- cargo --version
  buildah commit --rm "$ctr" "$RUST_IMAGE"
fi
buildah images --format '{{.Name}}:{{.Tag}} {{.Size}}' | grep latentpick-base
