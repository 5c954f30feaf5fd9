#!/usr/bin/env bash
# A real `blender` binary as a Debian user has it: Debian trixie's blender package (4.3.x, Python 3.13,
# system numpy 2.x) in a minbase chroot cached outside git (LC_CACHE, default /var/cache/lightcuts).
#
#   tools/blender_cli.sh setup            debootstrap + apt-get install blender (skipped when done)
#   tools/blender_cli.sh setup-x          + Xvfb and xwd (Debian's xvfb, xauth, x11-apps; skipped when done)
#   tools/blender_cli.sh run ARGS...      run `blender ARGS...` inside the chroot (private mounts)
#   tools/blender_cli.sh xrun WxH ARGS... run `blender ARGS...` in a real window: under Xvfb (screen WxH),
#                                         OpenGL by Mesa's llvmpipe (software), in the chroot
#   tools/blender_cli.sh sh CMD           run a shell command inside the chroot
#
# Paths under /work (this checkout, LC_CACHE) are bind-mounted at the same place inside the chroot,
# so the same absolute paths work on both sides. Needs root (debootstrap, chroot, unshare).
set -euo pipefail
CACHE=${LC_CACHE:-/var/cache/lightcuts}
ROOT=$CACHE/trixie-root
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
HERE=$(cd "$(dirname "$0")/.." && pwd)

setup() {
  if [ -f "$ROOT/.lightcuts-ready" ]; then echo "chroot ready: $ROOT"; return; fi
  command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
  mkdir -p "$CACHE"
  if [ ! -x "$ROOT/usr/bin/apt-get" ] || [ ! -f "$ROOT/.debootstrap-done" ]; then
    rm -rf "$ROOT"
    debootstrap --variant=minbase trixie "$ROOT" "$MIRROR"
    touch "$ROOT/.debootstrap-done"
  fi
  in_chroot sh -c 'export DEBIAN_FRONTEND=noninteractive; apt-get update -qq &&
    apt-get install -y -qq --no-install-recommends blender python3-numpy >/dev/null && apt-get clean'
  in_chroot blender --version | head -1
  touch "$ROOT/.lightcuts-ready"
}

# An X server for real windows: Xvfb, with Mesa's software OpenGL (llvmpipe: libgl1-mesa-dri, already
# there as a dependency of blender), xauth for xvfb-run, xwd to read the framebuffer.
setup_x() {
  [ -f "$ROOT/.lightcuts-ready" ] || setup
  if [ -f "$ROOT/.lightcuts-x-ready" ]; then echo "chroot X ready: $ROOT"; return; fi
  in_chroot sh -c 'export DEBIAN_FRONTEND=noninteractive; apt-get update -qq &&
    apt-get install -y -qq --no-install-recommends xvfb xauth x11-apps libgl1-mesa-dri >/dev/null && apt-get clean'
  touch "$ROOT/.lightcuts-x-ready"
}

# Run a command in the chroot in a private mount namespace: the mounts vanish with the process.
# `run` and `sh` exec into unshare, whose --kill-child takes Blender down with it: a farm Worker
# that aborts a task (or is killed) kills the process it started, and the render stops.
EXEC=
in_chroot() {
  local binds=("$HERE")
  case "$CACHE" in "$HERE"/*) ;; *) binds+=("$CACHE");; esac
  $EXEC unshare --mount --fork --kill-child /bin/sh -s -- "$ROOT" "${binds[@]}" -- "$@" <<'SH'
set -e
root=$1; shift
mount --make-rprivate /
mount -t proc proc "$root/proc"
mount --rbind /dev "$root/dev"
mount --rbind /sys "$root/sys"
cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
[ -e "$root/etc/mtab" ] || ln -s ../proc/self/mounts "$root/etc/mtab"
while [ "$1" != "--" ]; do
  case "$1" in "$root"*) ;; *) mkdir -p "$root$1"; mount --bind "$1" "$root$1";; esac
  shift
done
shift
exec chroot "$root" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 \
  ${BLENDER_USER_RESOURCES:+BLENDER_USER_RESOURCES=$BLENDER_USER_RESOURCES} \
  ${LIBGL_ALWAYS_SOFTWARE:+LIBGL_ALWAYS_SOFTWARE=$LIBGL_ALWAYS_SOFTWARE} ${GALLIUM_DRIVER:+GALLIUM_DRIVER=$GALLIUM_DRIVER} \
  "$@"
SH
}

cmd=${1:-setup}; shift || true
case "$cmd" in
  setup) setup ;;
  run) [ -f "$ROOT/.lightcuts-ready" ] || setup; EXEC=exec; in_chroot blender "$@" ;;
  setup-x) setup_x ;;
  xrun) [ -f "$ROOT/.lightcuts-x-ready" ] || setup_x; size=$1; shift
        EXEC=exec LIBGL_ALWAYS_SOFTWARE=1 GALLIUM_DRIVER=llvmpipe \
          in_chroot xvfb-run -a -s "-screen 0 ${size}x24 -nolisten tcp" blender "$@" ;;
  sh) [ -f "$ROOT/.lightcuts-ready" ] || setup; EXEC=exec; in_chroot sh -c "$*" ;;
  *) echo "usage: $0 setup | setup-x | run ARGS... | xrun WxH ARGS... | sh CMD" >&2; exit 2 ;;
esac
