#!/usr/bin/env bash
# The Python bindings' CI: build the CLI (the reference the tests compare with) unless
# $GYROFREE_CLI names one already built, install the package from this directory into a fresh
# virtual environment as a user would (`pip install ./crates/python`), and run the pytest suite
# under tests/.
# pytest's exit code 5 ("no tests collected") fails this script like any other non-zero code.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
if [ -z "${GYROFREE_CLI:-}" ]; then
    cargo build --release -q -p gyrofree
    GYROFREE_CLI="$root/target/release/gyrofree"
elif [ ! -x "$GYROFREE_CLI" ]; then
    echo "crates/python/ci.sh: GYROFREE_CLI=$GYROFREE_CLI is not an executable" >&2
    exit 1
fi
venv="$(mktemp -d)/venv"
trap 'rm -rf "$(dirname "$venv")"' EXIT
python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check maturin pytest numpy
# maturin is in the venv already: no second copy in an isolated build environment (its Python
# hook runs the `maturin` program found on PATH).
PATH="$venv/bin:$PATH" "$venv/bin/pip" install -q --disable-pip-version-check --no-build-isolation "$here"
export GYROFREE_CLI
status=0
(cd "$here" && "$venv/bin/python" -m pytest -q tests) || status=$?
if [ "$status" -eq 5 ]; then
    echo "crates/python/ci.sh: pytest collected no tests under crates/python/tests" >&2
    exit 1
fi
exit "$status"
