#!/usr/bin/env bash
# Installs what the test suite needs beyond Rust, when it is missing. Safe to run again.
#   - Debian's chromium: the certificate is rendered in headless Chromium
#     (crates/report/tests/chromium.rs).
# Runs apt-get as root (directly, or through sudo).
set -euo pipefail

as_root() {
  if [ "$(id -u)" -eq 0 ]; then
    env DEBIAN_FRONTEND=noninteractive "$@"
  else
    sudo env DEBIAN_FRONTEND=noninteractive "$@"
  fi
}

missing=()
command -v chromium >/dev/null 2>&1 || missing+=(chromium)

if [ "${#missing[@]}" -eq 0 ]; then
  echo "== test dependencies present (chromium)"
  exit 0
fi
echo "== installing Debian packages for the tests: ${missing[*]}"
as_root apt-get update -qq
as_root apt-get install -y -qq "${missing[@]}"
