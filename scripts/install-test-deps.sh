#!/usr/bin/env bash
# Installs what the test suite needs beyond Rust, when it is missing. Safe to run again.
#   - Debian's chromium: the certificate is rendered in headless Chromium
#     (crates/report/tests/chromium.rs);
#   - Debian's postgresql (the server binaries initdb, pg_ctl, postgres): the lab's shared
#     history is tested against a real server, a throwaway cluster each test starts
#     (crates/testkit); no service is enabled or started here;
#   - Debian's systemd (systemd-analyze): the example unit is verified
#     (crates/daemon/tests/binary.rs);
#   - Debian's libxml2-utils (xmllint): every DCC the tests write is validated against the
#     PTB's DCC schema and read back with XPath (crates/report/tests/dcc.rs);
#   - the Python packages pyvisa and pyvisa-py (pip): an independent VISA client reads the
#     simulated 34465A over SOCKET and VXI-11 (crates/sim/tests/pyvisa_client.rs);
#   - the Python packages grpcio and grpcio-tools (pip, for python3): the Python example
#     client (examples/python) is run against the daemon (crates/daemon/tests/binary.rs);
#     prometheus_client: its parser reads the daemon's /metrics (crates/daemon/tests/thermal.rs);
#   - Debian's lintian and cargo-deb 3.8.0 (cargo install): the Debian package is built, linted
#     and installed into a throwaway root (scripts/test-deb.sh); zsh and fish: its completions
#     are parsed (zsh -n, fish -n);
#   - gcc: the LD_PRELOAD shim that fails fsync and write at the system call is built by its
#     test (crates/daemon/tests/syscall_faults.rs);
#   - Debian's man-db (man): the generated man pages are rendered with `man -l`
#     (crates/cli/tests/generate.rs);
#   - Node.js and npm (Debian's nodejs, npm when missing), then `npm ci` in crates/console/web
#     (esbuild, buf, protoc-gen-es, connect-web, Playwright from package-lock.json): the
#     browser console is rebuilt and compared with the committed bundle
#     (crates/console/tests/bundle.rs) and driven in Debian's chromium by Playwright
#     (crates/cli/tests/console.rs, crates/daemon/tests/console.rs);
#   - grpcurl (go install, into Go's bin directory; Debian's golang-go first when there is no
#     Go): the CLI's --json is compared with what grpcurl prints (crates/cli/tests/operator.rs).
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
if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 && ! command -v initdb >/dev/null 2>&1; then
  missing+=(postgresql)
fi

command -v xmllint >/dev/null 2>&1 || missing+=(libxml2-utils)
command -v systemd-analyze >/dev/null 2>&1 || missing+=(systemd)
command -v man >/dev/null 2>&1 || missing+=(man-db)
command -v lintian >/dev/null 2>&1 || missing+=(lintian)
command -v zsh >/dev/null 2>&1 || missing+=(zsh)
command -v fish >/dev/null 2>&1 || missing+=(fish)
command -v gcc >/dev/null 2>&1 || missing+=(gcc)
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)

if ! python3 -c "import grpc, grpc_tools" >/dev/null 2>&1; then
  echo "== installing the Python packages for the tests: grpcio grpcio-tools"
  python3 -m pip install --quiet --disable-pip-version-check "grpcio==1.68.1" "grpcio-tools==1.68.1"
fi

if ! python3 -c "import prometheus_client" >/dev/null 2>&1; then
  echo "== installing the Python package for the tests: prometheus_client"
  python3 -m pip install --quiet --disable-pip-version-check "prometheus_client==0.21.1"
fi

if ! python3 -c "import pyvisa, pyvisa_py" >/dev/null 2>&1; then
  echo "== installing the Python packages for the tests: pyvisa pyvisa-py"
  python3 -m pip install --quiet --disable-pip-version-check "pyvisa==1.16.2" "pyvisa-py==0.8.1"
fi

grpcurl_present() {
  command -v grpcurl >/dev/null 2>&1 || [ -x "${HOME}/go/bin/grpcurl" ]
}
grpcurl_present || command -v go >/dev/null 2>&1 || missing+=(golang-go)

if [ "${#missing[@]}" -eq 0 ]; then
  echo "== Debian packages for the tests present (chromium, postgresql, xmllint, systemd-analyze, node)"
else
  echo "== installing Debian packages for the tests: ${missing[*]}"
  as_root apt-get update -qq
  as_root apt-get install -y -qq "${missing[@]}"
fi

if ! command -v cargo-deb >/dev/null 2>&1; then
  echo "== installing cargo-deb 3.8.0 (cargo install), which builds the Debian package"
  cargo install --quiet --locked cargo-deb --version 3.8.0
fi

console_web="$(cd "$(dirname "$0")/.." && pwd)/crates/console/web"
if ! (cd "$console_web" && npm ls --depth=0 >/dev/null 2>&1); then
  echo "== installing the console's build and browser-test packages (npm ci in ${console_web})"
  (cd "$console_web" && npm ci --no-audit --no-fund --loglevel=error)
fi

if ! grpcurl_present; then
  echo "== installing grpcurl v1.9.3 (go install, into ${HOME}/go/bin)"
  GOBIN="${HOME}/go/bin" go install github.com/fullstorydev/grpcurl/cmd/grpcurl@v1.9.3
fi
