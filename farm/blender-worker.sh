#!/bin/sh
# The Flamenco Manager's `blender` variable for the project's test farm: the Worker's Blender is
# Debian trixie's `blender` (4.3) in the chroot of `make blender-cli`, run by tools/blender_cli.sh.
# A farm machine would point the variable at its own `blender`; what differs per Worker comes from
# the Worker's environment, as a machine's own Blender set-up would:
#   BLENDER_USER_RESOURCES  the Worker's Blender user directory (the extension is installed there)
#   LC_BLENDER_THREADS      when set, `-t N` (Blender's Performance > Threads for this Worker)
#   LC_CACHE                where the chroot lives (default /var/cache/lightcuts)
here=$(cd "$(dirname "$0")/.." && pwd)
if [ -n "${LC_BLENDER_THREADS:-}" ]; then
  exec "$here/tools/blender_cli.sh" run -t "$LC_BLENDER_THREADS" "$@"
fi
exec "$here/tools/blender_cli.sh" run "$@"
