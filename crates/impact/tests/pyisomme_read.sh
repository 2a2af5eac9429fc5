#!/bin/sh
# Files written by `gyrofree export iso-mme`, read by pyisomme (an independent ISO-MME reader
# from PyPI). Usage: crates/impact/tests/pyisomme_read.sh [PYTHON]
# PYTHON (default $PYISOMME_PYTHON, else python3) must have pyisomme installed, e.g.
#   python3 -m venv /tmp/venv-iso && /tmp/venv-iso/bin/pip install pyisomme
#   crates/impact/tests/pyisomme_read.sh /tmp/venv-iso/bin/python
# Exit 0 when every check passes, 1 on a failed check, 2 when pyisomme is missing.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
py=${1:-${PYISOMME_PYTHON:-python3}}
if ! "$py" -c "import pyisomme" 2>/dev/null; then
    echo "pyisomme_read.sh: pyisomme is not installed for $py (python3 -m venv V && V/bin/pip install pyisomme)" >&2
    exit 2
fi
# The CLI: $GYROFREE_CLI when set (CI passes the one its test step built), else a debug build.
if [ -n "${GYROFREE_CLI:-}" ]; then
    bin=$GYROFREE_CLI
else
    cargo build --quiet -p gyrofree --manifest-path "$root/Cargo.toml"
    bin="$root/target/debug/gyrofree"
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" demo --impact --out "$tmp/demo" > /dev/null
"$bin" export iso-mme --motion "$tmp/demo/impact_true_motion.csv" --out "$tmp/raw" --test RAW --unfiltered
"$bin" export iso-mme --motion "$tmp/demo/impact_3-2-2-2_motion.csv" --out "$tmp/filt" --test FILT \
    --point -0.01,0,0.02
printf 'name,code\nax,11HEAD000000ACXA\nay,11HEAD000000ACYA\naz,11HEAD000000ACZA\n' > "$tmp/map.csv"
"$bin" import iso-mme "$tmp/filt" --map "$tmp/map.csv" --data "$tmp/filt_ac.csv"
TQDM_DISABLE=1 "$py" "$here/pyisomme_read.py" "$tmp/raw" "$tmp/demo/impact_true_motion.csv" "$tmp/filt" "$tmp/filt_ac.csv"
# The reverse: a test written by pyisomme, imported by gyrofree.
TQDM_DISABLE=1 "$py" "$here/pyisomme_read.py" write "$tmp/py/PY1"
printf 'name,code\nax,11HEAD0000H3ACXA\nay,11HEAD0000H3ACYA\n' > "$tmp/pymap.csv"
"$bin" import iso-mme "$tmp/py/PY1" --map "$tmp/pymap.csv" --data "$tmp/py.csv"
TQDM_DISABLE=1 "$py" "$here/pyisomme_read.py" compare "$tmp/py/PY1" "$tmp/py.csv"
