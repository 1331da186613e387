#!/usr/bin/env bash
# roadfuse waits passively (OMP_WAIT_POLICY=PASSIVE) unless the variable is set: it sets it and
# starts itself again, so libgomp reads it at load. A user's value is kept (one that OpenMP
# would ignore is replaced by PASSIVE, with a warning), and the restarted
# process gets the same arguments (spaces and all).
# Usage: wait_policy.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

env -u OMP_WAIT_POLICY "$bin" --version > v.log 2>&1 || { cat v.log; fail "--version"; }
grep -qx "OpenMP wait policy: PASSIVE" v.log || { cat v.log; fail "not passive by default"; }
# What libgomp itself took: its last report (the restarted process's) has no spinning at all,
# where a process that only set the variable after libgomp had loaded would still spin 300000.
env -u OMP_WAIT_POLICY OMP_DISPLAY_ENV=verbose "$bin" --version > d.log 2>&1 || { cat d.log; fail "--version, display"; }
[ "$(grep "GOMP_SPINCOUNT" d.log | tail -n 1 | tr -d " '")" = "GOMP_SPINCOUNT=0" ] ||
  { cat d.log; fail "libgomp still spins: it was not restarted with the policy"; }
OMP_WAIT_POLICY=ACTIVE "$bin" --version > a.log 2>&1 || { cat a.log; fail "--version, ACTIVE"; }
grep -qx "OpenMP wait policy: ACTIVE" a.log || { cat a.log; fail "the user's policy was not kept"; }

# A value OpenMP ignores: a warning, and PASSIVE in force (and shown); any case is a policy.
OMP_WAIT_POLICY=garbage "$bin" --version > g.log 2>&1 || { cat g.log; fail "--version, garbage"; }
grep -q "warning: OMP_WAIT_POLICY=garbage is neither ACTIVE nor PASSIVE" g.log || { cat g.log; fail "no warning for garbage"; }
grep -qx "OpenMP wait policy: PASSIVE" g.log || { cat g.log; fail "garbage: PASSIVE not in force"; }
OMP_WAIT_POLICY=garbage OMP_DISPLAY_ENV=verbose "$bin" --version > gd.log 2>&1 || { cat gd.log; fail "--version, garbage, display"; }
[ "$(grep "GOMP_SPINCOUNT" gd.log | tail -n 1 | tr -d " '")" = "GOMP_SPINCOUNT=0" ] ||
  { cat gd.log; fail "garbage: libgomp spins"; }
OMP_WAIT_POLICY=passive "$bin" --version > p.log 2>&1 || { cat p.log; fail "--version, passive"; }
! grep -q warning p.log && grep -qx "OpenMP wait policy: passive" p.log || { cat p.log; fail "lower-case passive"; }

mkdir "with space"
env -u OMP_WAIT_POLICY "$bin" init "$src/configs/demo/early_rgb_adi.json" --set model.base=4 \
  --set model.depth=2 --out "with space/a b.safetensors" > i.log 2>&1 || { cat i.log; fail "init after the restart"; }
[ -s "with space/a b.safetensors" ] || fail "the restarted process lost its arguments"
echo "wait_policy.sh: ok"
