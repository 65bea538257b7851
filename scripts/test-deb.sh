#!/usr/bin/env bash
# The Debian package, tested as a lab PC would get it, in a throwaway root (never this
# machine's own system): built (scripts/build-deb.sh, the debug binaries), checked by lintian
# (`--fail-on error`, its status checked), its Depends resolved against this machine
# (`apt-get --simulate install`), installed with `dpkg --root` (maintainer scripts run with DPKG_ROOT, as dpkg's
# --force-script-chrootless does); then the files, the user in dialout, the data directory, the
# conffile, the unit enabled and verified, `tricald check` on the simulated bench; an upgrade
# to a rebuilt package keeps a changed conffile and the data; the completions parse (bash -n,
# zsh -n, fish -n); remove keeps the data, purge says what it removes and disables the unit. Part of the README's test command (after `cargo test`).
set -euo pipefail
cd "$(dirname "$0")/.."

fail() { echo "test-deb: FAIL: $*" >&2; exit 1; }
ok() { echo "test-deb: ok: $*"; }
for tool in cargo-deb lintian dpkg systemd-sysusers systemd-tmpfiles systemd-analyze; do
  command -v "$tool" >/dev/null 2>&1 || fail "$tool is missing (bash scripts/install-test-deps.sh installs it)"
done

bash scripts/build-deb.sh --profile dev --deb-version 0.1.0-1 >/dev/null
first=target/debian/trical_0.1.0-1_amd64.deb
[ -f "$first" ] || fail "no package at $first"

lint_status=0
lint="$(lintian --fail-on error --tag-display-limit 0 "$first" 2>&1)" || lint_status=$?
if [ "$lint_status" -ne 0 ]; then
  echo "$lint" >&2
  fail "lintian --fail-on error exited $lint_status"
fi
ok "lintian --fail-on error: no errors ($(grep -c '^W: ' <<<"$lint" || true) warnings)"

# The package's Depends resolved, as apt would on a lab PC: apt's own resolver against this
# machine's packages and package lists, changing nothing (--simulate). (`dpkg --dry-run -i`
# does not look at Depends at all: it passes a package that depends on one nobody has.) The
# throwaway root below has no packages to resolve them against, which is why only its install
# forces them.
deps="$(dpkg-deb -f "$first" Depends)"
simulated="$(apt-get --simulate install "$(realpath "$first")" 2>&1)" \
  || { echo "$simulated" >&2; fail "apt-get --simulate install: Depends ($deps) not resolved"; }
grep -q '^Inst trical ' <<<"$simulated" \
  || { echo "$simulated" >&2; fail "apt-get --simulate install does not install trical"; }
ok "Depends resolved on this machine (apt-get --simulate install): $deps"

root="$(mktemp -d /tmp/trical-deb-root.XXXXXX)"
trap 'rm -rf "$root"' EXIT
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/etc"
touch "$root/var/lib/dpkg/status"
dpkg_root() {
  dpkg --root="$root" --force-script-chrootless --force-depends --log=/dev/null "$@"
}
dpkg_root -i "$first" >/dev/null
ok "installed into $root"

for f in usr/bin/tricald usr/bin/trical usr/lib/systemd/system/tricald.service \
         etc/tricald/tricald.toml etc/tricald/sim-bench.toml \
         usr/share/bash-completion/completions/trical usr/share/zsh/vendor-completions/_trical \
         usr/share/fish/vendor_completions.d/trical.fish \
         usr/share/man/man1/trical.1.gz usr/share/man/man1/tricald.1.gz \
         usr/share/man/man1/trical-run-start.1.gz usr/share/doc/trical/copyright; do
  [ -e "$root/$f" ] || fail "/$f is not installed"
done
ok "the files are in place"

for tool in zsh fish; do
  command -v "$tool" >/dev/null 2>&1 || fail "$tool is missing (bash scripts/install-test-deps.sh installs it)"
done
zsh -n "$root/usr/share/zsh/vendor-completions/_trical" || fail "zsh -n: the zsh completion does not parse"
fish -n "$root/usr/share/fish/vendor_completions.d/trical.fish" || fail "fish -n: the fish completion does not parse"
bash -n "$root/usr/share/bash-completion/completions/trical" || fail "bash -n: the bash completion does not parse"
ok "the completions parse (bash -n, zsh -n, fish -n)"

user_line="$(grep '^tricald:' "$root/etc/passwd")" || fail "no user tricald in /etc/passwd"
uid="$(cut -d: -f3 <<<"$user_line")"
[ "$(cut -d: -f6 <<<"$user_line")" = /var/lib/tricald ] || fail "tricald's home: $user_line"
grep -Eq '^dialout:[^:]*:[0-9]+:(.*,)?tricald(,|$)' "$root/etc/group" || fail "tricald is not in dialout: $(grep '^dialout:' "$root/etc/group" || echo none)"
[ -d "$root/var/lib/tricald" ] || fail "no /var/lib/tricald"
[ "$(stat -c %u "$root/var/lib/tricald")" = "$uid" ] || fail "/var/lib/tricald is not owned by tricald (uid $uid)"
[ "$(stat -c %a "$root/var/lib/tricald")" = 750 ] || fail "/var/lib/tricald mode $(stat -c %a "$root/var/lib/tricald")"
ok "user tricald (uid $uid) in dialout; /var/lib/tricald owned by it, mode 750"

dpkg_root --status trical | grep -A3 '^Conffiles:' | grep -q ' /etc/tricald/tricald.toml ' \
  || fail "/etc/tricald/tricald.toml is not a conffile"
ok "/etc/tricald/tricald.toml is a conffile"

[ -L "$root/etc/systemd/system/multi-user.target.wants/tricald.service" ] \
  || fail "the unit is not enabled"
ok "the unit is enabled (and, installed into a root, not started)"

# The installed unit against this machine's systemd (the throwaway root has no system units to
# resolve its dependencies against), its ExecStart pointed at the installed binary.
units="$(mktemp -d)"
sed "s|^ExecStart=/usr/bin/tricald|ExecStart=$root/usr/bin/tricald|" \
  "$root/usr/lib/systemd/system/tricald.service" > "$units/tricald.service"
grep -q "^ExecStart=$root/usr/bin/tricald --config /etc/tricald/tricald.toml$" "$units/tricald.service" \
  || fail "the installed unit's ExecStart is not /usr/bin/tricald --config /etc/tricald/tricald.toml"
verify="$(systemd-analyze verify --man=no "$units/tricald.service" 2>&1)" \
  || { echo "$verify" >&2; fail "systemd-analyze verify"; }
rm -rf "$units"
ok "systemd-analyze verify of the installed unit"

check="$(cd "$root" && "$root/usr/bin/tricald" --config "$root/etc/tricald/tricald.toml" check 2>&1)" \
  || { echo "$check" >&2; fail "tricald check on the installed configuration"; }
grep -q 'dmm_x' <<<"$check" || { echo "$check" >&2; fail "tricald check names no dmm_x"; }
ok "tricald --config /etc/tricald/tricald.toml check: every instrument of the simulated bench opened"

# An upgrade to a rebuilt package: the lab's change to the conffile and its data stay.
echo '# changed by the lab' >> "$root/etc/tricald/tricald.toml"
mkdir -p "$root/var/lib/tricald/runs/R1"
echo 'a run' > "$root/var/lib/tricald/runs/R1/run.json"
bash scripts/build-deb.sh --profile dev --deb-version 0.1.0-2 >/dev/null
dpkg_root --force-confold -i target/debian/trical_0.1.0-2_amd64.deb >/dev/null
[ "$(dpkg-query --root="$root" -W -f='${Version}' trical)" = 0.1.0-2 ] \
  || fail "the upgrade did not install 0.1.0-2"
tail -n1 "$root/etc/tricald/tricald.toml" | grep -q '^# changed by the lab$' \
  || fail "the upgrade lost the change to the conffile"
[ "$(cat "$root/var/lib/tricald/runs/R1/run.json")" = 'a run' ] || fail "the upgrade lost the data"
ok "upgrade 0.1.0-1 -> 0.1.0-2 kept the changed conffile and the data"

dpkg_root -r trical >/dev/null
[ ! -e "$root/usr/bin/tricald" ] || fail "remove left /usr/bin/tricald"
[ -e "$root/etc/tricald/tricald.toml" ] || fail "remove deleted the conffile"
[ -e "$root/var/lib/tricald/runs/R1/run.json" ] || fail "remove deleted the data"
# The enablement stays with the configuration until a purge (as deb-systemd-helper keeps it); the
# link dangles while the unit file is gone, so it is tested with -L (-e follows the link).
wants="$root/etc/systemd/system/multi-user.target.wants/tricald.service"
[ -L "$wants" ] || fail "remove disabled the unit (no link $wants)"
ok "remove: the binaries gone, the configuration, the enablement and the data kept"
purged="$(dpkg_root -P trical 2>&1)"
grep -q 'removed /etc/tricald' <<<"$purged" || { echo "$purged" >&2; fail "purge does not say what it removes"; }
[ ! -e "$root/etc/tricald" ] || fail "purge left /etc/tricald"
[ -e "$root/var/lib/tricald/runs/R1/run.json" ] || fail "purge deleted the calibration data"
[ ! -L "$wants" ] && [ ! -e "$wants" ] \
  || fail "purge left the unit enabled (/etc/systemd/system/multi-user.target.wants/tricald.service)"
ok "purge: /etc/tricald and the unit's enablement removed, the calibration data kept, and it says so"
echo "test-deb: all checks passed"
