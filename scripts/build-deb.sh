#!/usr/bin/env bash
# Builds the Debian package of trical (tricald and trical, the systemd unit, the configuration
# as a conffile, shell completions and man pages) with cargo-deb, into target/debian/.
#
#   bash scripts/build-deb.sh                      release build, then the package
#   bash scripts/build-deb.sh --profile dev        the debug binaries (the tests' quick path)
#   bash scripts/build-deb.sh --deb-version 0.1.0-2   another version (the tests' upgrade)
#
# Needs cargo-deb (`cargo install cargo-deb --locked`; scripts/install-test-deps.sh does).
set -euo pipefail
cd "$(dirname "$0")/.."

profile=release
deb_version=()
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="$2"; shift 2 ;;
    --deb-version) deb_version=(--deb-version "$2"); shift 2 ;;
    *) echo "build-deb.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
command -v cargo-deb >/dev/null 2>&1 || {
  echo "build-deb.sh: cargo-deb is missing: cargo install cargo-deb --locked (bash scripts/install-test-deps.sh)" >&2
  exit 1
}

target="${CARGO_TARGET_DIR:-target}"
bins="$target/$([ "$profile" = dev ] && echo debug || echo "$profile")"
cargo build --quiet --profile "$profile" -p tricald -p trical

# What the package installs beside the binaries, generated from the same sources.
# cargo-deb reads these from target/deb-staging (see [package.metadata.deb] in crates/daemon).
stage="$target/deb-staging"
rm -rf "$stage" && mkdir -p "$stage/man" "$stage/completions"
"$bins/trical" generate complete-bash > "$stage/completions/trical"
"$bins/trical" generate complete-zsh > "$stage/completions/_trical"
"$bins/trical" generate complete-fish > "$stage/completions/trical.fish"
"$bins/trical" generate man --out "$stage/man" >/dev/null
"$bins/tricald" generate-man "$stage/man"
gzip -9n "$stage"/man/*.1
# The unit as config/examples/tricald.service has it, at the package's paths.
sed -e 's|/usr/local/bin/tricald|/usr/bin/tricald|' \
    -e 's|file:///usr/local/share/doc/trical/README.md|man:tricald(1)|' \
    config/examples/tricald.service > "$stage/tricald.service"
# The conffile: the simulated bench (so the service starts, and `tricald check` works, before
# the lab describes its own), with a real bench's configuration beside it, commented out.
{
  echo "# /etc/tricald/tricald.toml: the trical daemon's configuration (a conffile: an upgrade"
  echo "# keeps your changes). As installed it runs the built-in simulated bench; describe your"
  echo "# bench below (the commented example is config/examples/lab-three-34401a-nd28x.toml),"
  echo "# remove [sim], then: sudo systemctl restart tricald. The console: http://127.0.0.1:50052/"
  echo
  sed -e 's|^data_dir = "../data".*|data_dir = "/var/lib/tricald"   # the service'"'"'s StateDirectory|' \
      -e '/^# tricald: the default configuration/,/^# Relative paths are relative/d' \
      config/sim.toml
  echo
  echo "# ---- a real bench (three 34401A and an ND 28x readout), to adapt and uncomment ----"
  sed -e 's|^|# |' -e 's|^# $|#|' config/examples/lab-three-34401a-nd28x.toml
} > "$stage/tricald.toml"

cargo deb --quiet -p tricald --no-build --profile "$profile" --strip ${deb_version[@]+"${deb_version[@]}"} \
  --output "$target/debian/"
ls "$target"/debian/*.deb
