#!/usr/bin/env bash
# Build flamenco-manager and flamenco-worker from the shared Flamenco source tarball into LC_CACHE
# (skipped when built). The Go modules come from the Go module proxy; the module and build caches
# live under LC_CACHE too, so a second build (and CI with a kept LC_CACHE) is offline and quick.
#
#   farm/build_flamenco.sh [TARBALL]     -> $LC_CACHE/flamenco/bin/flamenco-{manager,worker}
set -euo pipefail
CACHE=${LC_CACHE:-/var/cache/lightcuts}
# What the tarball is (its SOURCE.md): stamped into the binaries as Flamenco's own build does.
VERSION=${FLAMENCO_VERSION:-3.9-beta1}
GITHASH=${FLAMENCO_GITHASH:-cf286e71}
TARBALL=${1:-${FLAMENCO_SRC:-/work/shared/vendor/flamenco/flamenco-src.tar.gz}}
[ -f "$TARBALL" ] || { echo "Flamenco source $TARBALL not found (set FLAMENCO_SRC=...)" >&2; exit 1; }
DIR=$CACHE/flamenco
BIN=$DIR/bin
SUM=$(sha256sum "$TARBALL" | cut -c1-16)
if [ -x "$BIN/flamenco-manager" ] && [ -x "$BIN/flamenco-worker" ] && [ "$(cat "$BIN/.source" 2>/dev/null)" = "$SUM" ]; then
  echo "flamenco built: $BIN"; exit 0
fi
command -v go >/dev/null || { echo "go not found (Go 1.26 or later is needed to build Flamenco)" >&2; exit 1; }
rm -rf "$DIR/src" "$BIN"
mkdir -p "$DIR/src" "$BIN"
tar xzf "$TARBALL" -C "$DIR/src"
export GOMODCACHE=$DIR/go/mod GOCACHE=$DIR/go/build GOTOOLCHAIN=local GOFLAGS=-trimpath
cd "$DIR/src"
t0=$(date +%s)
app=projects.blender.org/studio/flamenco/internal/appinfo
ldflags="-X $app.ApplicationVersion=$VERSION -X $app.ApplicationGitHash=$GITHASH -X $app.ReleaseCycle=beta"
go build -ldflags "$ldflags" -o "$BIN/flamenco-manager" ./cmd/flamenco-manager
go build -ldflags "$ldflags" -o "$BIN/flamenco-worker" ./cmd/flamenco-worker
echo "$SUM" > "$BIN/.source"
echo "flamenco built in $(( $(date +%s) - t0 )) s: $BIN"
