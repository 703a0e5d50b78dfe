#!/usr/bin/env bash
# Build graspkit's wheel, install it (not editable) into a fresh venv outside the checkout and use
# it there as a new user would: `graspkit --version`, `graspkit run --help`, a bare `graspkit run`
# (the packaged bean), the README's shortest Python example, the one-line error of `graspkit batch`
# without the batch extra, and `mypy --strict` of examples/typed_example.py against the installed
# package. Exits non-zero on the first failure.
#
#   scripts/check_wheel.sh            # PYTHON=python3.12 scripts/check_wheel.sh for another interpreter
#   KEEP=1 scripts/check_wheel.sh     # keep the temporary directory (printed) for a look afterwards
#
# Dependencies come from the configured package index (pip's cache is reused); a first run
# downloads Open3D and friends and takes a few minutes.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PYTHON="${PYTHON:-python3}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/graspkit-wheel.XXXXXX")"
case "$WORK/" in "$ROOT"/*) echo "check_wheel: the temporary directory $WORK is inside the checkout" >&2; exit 1 ;; esac
if [[ -z "${KEEP:-}" ]]; then trap 'rm -rf "$WORK"' EXIT; else echo "check_wheel: keeping $WORK"; fi

FAILED=()
step() { echo "check_wheel: $*"; }
fail() { echo "check_wheel: FAILED: $*" >&2; exit 1; }  # building and installing: nothing to check after
miss() { echo "check_wheel: FAILED: $*" >&2; FAILED+=("$*"); }  # using it: record, go on with the next check

# 1. the source: exactly the files git knows (tracked or new, not ignored), so no stale build/ leaks in
step "copying the checkout's files to $WORK/src"
mkdir -p "$WORK/src"
(cd "$ROOT" && git ls-files -z --cached --others --exclude-standard \
    | while IFS= read -r -d '' f; do [[ -e "$f" ]] && printf '%s\0' "$f"; done \
    | tar --null -T - -cf -) | tar -xf - -C "$WORK/src"

# 2. the wheel, with the build backend's log: a deprecation warning from setuptools is a failure
step "building the wheel"
"$PYTHON" -m pip wheel -v --no-deps -w "$WORK/dist" "$WORK/src" >"$WORK/build.log" 2>&1 \
    || { tail -30 "$WORK/build.log" >&2; fail "pip wheel"; }
if grep -n "SetuptoolsDeprecationWarning" "$WORK/build.log" >&2; then fail "the build warns (above)"; fi
WHEEL="$(ls "$WORK"/dist/graspkit-*.whl)"
step "built $(basename "$WHEEL")"
"$PYTHON" - "$WHEEL" <<'EOF' || fail "the wheel's contents"
import sys, zipfile
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
missing = [n for n in ("graspkit/py.typed", "graspkit/data/bean.off", "graspkit/__init__.py") if n not in names]
if missing:
    sys.exit(f"missing from the wheel: {', '.join(missing)}")
EOF

# 3. a fresh venv with the wheel and its core dependencies only
step "installing the wheel into a fresh venv"
"$PYTHON" -m venv "$WORK/venv"
VPY="$WORK/venv/bin/python"
"$VPY" -m pip install -q "$WHEEL" || fail "pip install of the wheel"
GK="$WORK/venv/bin/graspkit"

# 4. use it from a directory outside the checkout
mkdir -p "$WORK/use"
cd "$WORK/use"
unset PYTHONPATH

step "graspkit --version"
if version="$("$GK" --version)"; then
    expected_version="$("$VPY" -c 'import importlib.metadata as m; print(m.version("graspkit"))')"
    [[ "$version" == *"$expected_version"* ]] || miss "graspkit --version printed '$version', not $expected_version"
    echo "  $version"
else
    miss "graspkit --version"
fi

step "graspkit run --help"
"$GK" run --help >"$WORK/help.txt" || miss "graspkit run --help"
grep -q -- "--reach" "$WORK/help.txt" || miss "graspkit run --help does not list --reach"

step "graspkit run (bare: the packaged bean)"
"$GK" run --json run.json || miss "graspkit run"
"$VPY" - <<'EOF' || miss "graspkit run's result"
import json, os, sysconfig
doc = json.load(open("run.json"))
path = doc["mesh"]["path"]
site = sysconfig.get_paths()["purelib"]
assert path.startswith(site) and path.endswith(os.path.join("graspkit", "data", "bean.off")), path
g = doc["grasp"]
assert g["force_closed"] and g["reachable"] and g["quality"] > 0, g
print(f"  bean from {path}: Q = {g['quality']:.4f}")
EOF

step "the README's Python example"
"$VPY" -c "import graspkit; r = graspkit.synthesize(); print('  Q =', r.grasp.quality); assert r.grasp.quality > 0" \
    || miss "graspkit.synthesize()"

step "graspkit batch without the batch extra"
if "$VPY" -c "import dask" 2>/dev/null; then miss "dask is importable: the core install should not pull it"; fi
set +e
"$GK" batch "$("$VPY" -c 'import graspkit; print(graspkit.default_mesh())')" --out batch-out 2>"$WORK/batch.err"
code=$?
set -e
expected="graspkit: error: graspkit batch: needs the batch extra: pip install 'graspkit[batch]'"
[[ $code -eq 2 ]] || { cat "$WORK/batch.err" >&2; miss "graspkit batch exited $code, not 2"; }
[[ "$(cat "$WORK/batch.err")" == "$expected" ]] || { cat "$WORK/batch.err" >&2; miss "graspkit batch's message"; }
[[ ! -e batch-out ]] || miss "graspkit batch wrote batch-out"
"$VPY" -c "
import graspkit
try:
    graspkit.batch(['x.off'], out='batch-out')
except ImportError as exc:
    assert isinstance(exc, graspkit.MissingExtra) and 'graspkit[batch]' in str(exc), exc
else:
    raise SystemExit('graspkit.batch ran without Dask')
" || miss "graspkit.batch without the extra"

step "mypy --strict against the installed package"
"$VPY" -m pip install -q "mypy>=1.10" || miss "pip install mypy"
cp "$WORK/src/examples/typed_example.py" typed_example.py
printf 'import graspkit\nreveal_type(graspkit.synthesize)\nreveal_type(graspkit.Run)\n' >reveal.py
"$VPY" -m mypy --strict --no-incremental typed_example.py reveal.py >"$WORK/mypy.txt" 2>&1 \
    || { cat "$WORK/mypy.txt" >&2; miss "mypy --strict"; }
grep "Revealed type" "$WORK/mypy.txt" || true
if grep "Revealed type" "$WORK/mypy.txt" | grep -q '"Any"'; then miss "a top-level name is Any to mypy"; fi
[[ "$(grep -c 'Revealed type' "$WORK/mypy.txt")" -eq 2 ]] || miss "mypy revealed no types"
"$VPY" typed_example.py || miss "examples/typed_example.py"

if [[ ${#FAILED[@]} -gt 0 ]]; then
    printf 'check_wheel: %d check(s) failed:\n' "${#FAILED[@]}" >&2
    printf '  %s\n' "${FAILED[@]}" >&2
    exit 1
fi
step "all passed"
