#!/usr/bin/env bash
# A Vulkan device that SAPIEN (the 'sapien' renderer) accepts.
#
#   sudo bash scripts/install-vulkan.sh [PYTHON]     PYTHON: a Python with sapien (default .venv)
#
# 1. If SAPIEN already finds a usable Vulkan device (a GPU driver, or a lavapipe recent enough),
#    it changes nothing and exits 0.
# 2. Otherwise, on Debian 12 (bookworm) only, it installs Mesa's CPU Vulkan driver (lavapipe)
#    from Debian's bookworm-backports suite. Stock bookworm Mesa (22.3) lacks a Vulkan feature
#    SAPIEN requires (descriptorBindingPartiallyBound); the backported Mesa 25 has it. This
#    changes the system:
#      - adds /etc/apt/sources.list.d/cartbench-bookworm-backports.sources (the bookworm-backports
#        suite on the Debian mirror the machine's apt sources already name), unless a
#        bookworm-backports source exists already; backports packages are installed only when
#        asked for (apt's default priority for that suite);
#      - runs apt-get update and installs mesa-vulkan-drivers and libvulkan1 from it, which also
#        upgrades the Mesa libraries they depend on (libgl1-mesa-dri, libegl-mesa0, libglx-mesa0,
#        libgbm1, mesa-libgallium, libdrm*, ...) system-wide; every package installed or
#        upgraded is printed with its old and new version.
#    It then checks again that SAPIEN finds the device and fails (exit 1) if it does not.
# Idempotent: a second run finds the device and changes nothing.
set -euo pipefail
export LC_ALL=C
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${1:-$root/.venv/bin/python}"
sources_file=/etc/apt/sources.list.d/cartbench-bookworm-backports.sources

say() { echo "install-vulkan: $*"; }
die() { echo "install-vulkan: error: $*" >&2; exit 1; }

[ -x "$py" ] || die "expected a Python with sapien at $py but it does not exist; run 'bash scripts/cb.sh setup' first or pass the Python as the first argument"
"$py" -c "import sapien" 2>/dev/null \
  || die "expected the sapien package in $py but it is not installed; run 'bash scripts/cb.sh setup' (it installs the 'sapien' extra)"

# Prints the device SAPIEN renders with and exits 0, or prints why not and exits 1. RenderSystem
# only (never a Scene: a Scene whose render system failed segfaults when collected).
probe() {
  "$py" - <<'EOF' 2>/dev/null
import sys
import warnings

warnings.simplefilter("ignore")
import sapien

try:
    system = sapien.render.RenderSystem()
except RuntimeError as e:
    print(e)
    sys.exit(1)
print(system.device.name)
EOF
}

if device="$(probe)"; then
  say "SAPIEN finds a usable Vulkan device ($device); nothing to install, nothing changed."
  exit 0
fi
say "SAPIEN finds no usable Vulkan device ($device)."

. /etc/os-release
[ "${ID:-}" = debian ] && [ "${VERSION_CODENAME:-}" = bookworm ] \
  || die "this script installs Mesa lavapipe from Debian 12's bookworm-backports only, but this is ${PRETTY_NAME:-an unknown system}; install your GPU's Vulkan driver, or a Mesa lavapipe that supports descriptorBindingPartiallyBound (Mesa 25 does, 22.3 does not)"
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || die "installing system packages needs root; run it as root"
  as_root=(sudo)
else
  as_root=()
fi

say "installing Mesa's lavapipe Vulkan driver from Debian's bookworm-backports; this changes the system: an apt source for that suite and the Mesa packages listed below (system-wide)."
if grep -rqsE '^[^#]*(^|\s)bookworm-backports(\s|$)' /etc/apt/sources.list /etc/apt/sources.list.d/; then
  say "apt already has a bookworm-backports source; no source added."
else
  # The mirror of the machine's own bookworm source (deb822 or one-line format).
  mirror="$(awk '/^URIs:/ {u=$2} /^Suites:.*(^|[ \t])bookworm([ \t]|$)/ {print u; exit}' \
    /etc/apt/sources.list.d/*.sources 2>/dev/null || true)"
  if [ -z "$mirror" ] && [ -f /etc/apt/sources.list ]; then
    mirror="$(awk '$1 == "deb" && $3 == "bookworm" {print $2; exit}' /etc/apt/sources.list)"
  fi
  mirror="${mirror:-http://deb.debian.org/debian}"
  say "adding $sources_file (suite bookworm-backports on $mirror)"
  "${as_root[@]}" tee "$sources_file" >/dev/null <<EOF
# Added by cartbench's scripts/install-vulkan.sh: Mesa's lavapipe Vulkan driver for SAPIEN.
Types: deb
URIs: $mirror
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
fi

export DEBIAN_FRONTEND=noninteractive
say "apt-get update"
"${as_root[@]}" apt-get -o DPkg::Lock::Timeout=900 update -qq
packages=(mesa-vulkan-drivers libvulkan1)
plan="$("${as_root[@]}" apt-get -o DPkg::Lock::Timeout=900 install -s -t bookworm-backports \
  "${packages[@]}" | sed -nE 's/^Inst ([^ ]+) (\[([^]]*)\] )?\(([^ ]+).*/  \1: \3 -> \4/p' \
  | sed -E 's/: +->/: (none) ->/')"
if [ -n "$plan" ]; then
  say "apt-get install -t bookworm-backports ${packages[*]} installs or upgrades (old -> new version):"
  echo "$plan"
  "${as_root[@]}" apt-get -o DPkg::Lock::Timeout=900 install -y -qq -t bookworm-backports \
    "${packages[@]}" >/dev/null
else
  say "${packages[*]} from bookworm-backports are installed already; no package changed."
fi

if device="$(probe)"; then
  say "SAPIEN now renders with $device."
else
  die "SAPIEN still finds no usable Vulkan device after the install ($device)"
fi
