#!/usr/bin/env bash
# Installs podman (runtime runc) and debootstrap, and makes the base image
# debian:bookworm from this machine's own Debian mirror when it is missing.
# Idempotent; needs root. Used by .ci/run and deploy/smoke-test.sh.
#   deploy/podman-setup.sh            install + base image
#   deploy/podman-setup.sh --mirror   print the mirror URI and exit
set -euo pipefail
cd "$(dirname "$0")/.."
export CONTAINERS_CONF="$PWD/deploy/containers.conf"

# The first Debian URI of the host's apt sources (deb822 or one-line format).
mirror_uri() {
  local uri=""
  shopt -s nullglob
  for f in /etc/apt/sources.list.d/*.sources; do
    uri=$(awk 'tolower($1)=="uris:" {print $2; exit}' "$f")
    # Skip the security archive: debootstrap wants the main one.
    case "$uri" in *security*) uri="";; esac
    [ -n "$uri" ] && break
  done
  if [ -z "$uri" ]; then
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
      [ -f "$f" ] || continue
      uri=$(awk '$1=="deb" && $0 !~ /security/ {for (i=2;i<=NF;i++) if ($i ~ /^[a-z]+:\/\//) {print $i; exit}}' "$f")
      [ -n "$uri" ] && break
    done
  fi
  if [ -z "$uri" ]; then
    echo "podman-setup: no Debian mirror found in /etc/apt/sources.list*" >&2
    return 1
  fi
  echo "${uri%/}"
}

if [ "${1:-}" = "--mirror" ]; then mirror_uri; exit 0; fi

sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
packages=(podman runc debootstrap uidmap)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "podman-setup: installing ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# Podman's own commands (README) need the same settings: install ours as the system
# file when there is none, and say so when another one is there.
if [ ! -f /etc/containers/containers.conf ]; then
  "${sudo_cmd[@]}" install -D -m 644 deploy/containers.conf /etc/containers/containers.conf
elif ! cmp -s deploy/containers.conf /etc/containers/containers.conf; then
  echo "podman-setup: /etc/containers/containers.conf differs from deploy/containers.conf;" \
       "project scripts use CONTAINERS_CONF=deploy/containers.conf" >&2
fi

if podman image exists debian:bookworm; then
  echo "podman-setup: base image debian:bookworm present"
  exit 0
fi

mirror=$(mirror_uri)
echo "podman-setup: building debian:bookworm with debootstrap from $mirror"
root=$(mktemp -d /var/tmp/retarget-bookworm.XXXXXX)
trap '"${sudo_cmd[@]}" rm -rf "$root"' EXIT
"${sudo_cmd[@]}" debootstrap --variant=minbase bookworm "$root/rootfs" "$mirror" > "$root/log" 2>&1 || {
  tail -30 "$root/log"; echo "podman-setup: debootstrap failed" >&2; exit 1; }
# apt in the image uses the host's own sources (the same mirror, plus updates and
# security) and the host's acquire settings (a snapshot mirror needs Check-Valid-Until).
shopt -s nullglob
host_sources=(/etc/apt/sources.list.d/*.sources)
if [ ${#host_sources[@]} -gt 0 ]; then
  "${sudo_cmd[@]}" cp "${host_sources[@]}" "$root/rootfs/etc/apt/sources.list.d/"
  "${sudo_cmd[@]}" rm -f "$root/rootfs/etc/apt/sources.list"
elif [ -f /etc/apt/sources.list ]; then
  "${sudo_cmd[@]}" cp /etc/apt/sources.list "$root/rootfs/etc/apt/sources.list"
fi
apt-config dump | grep -E '^Acquire::(Check-Valid-Until|Check-Date) ' |
  "${sudo_cmd[@]}" tee "$root/rootfs/etc/apt/apt.conf.d/90host-acquire" > /dev/null || true
"${sudo_cmd[@]}" rm -rf "$root"/rootfs/var/cache/apt/archives/*.deb "$root"/rootfs/var/lib/apt/lists/*
"${sudo_cmd[@]}" tar -C "$root/rootfs" -c . | podman import \
  --change 'CMD ["/bin/bash"]' --change 'ENV LANG=C.UTF-8' - debian:bookworm > /dev/null
echo "podman-setup: debian:bookworm imported ($(podman image inspect debian:bookworm --format '{{.Size}}') bytes)"
