#!/usr/bin/env bash
# Issue 10 §4: one command on a GPU machine, one table (benchmarks/gpu_table.py): the batch for
# 1,024, 16,384 and 131,072 conditions on the GPU, the gradient benchmark, and the CyRK loops on
# all of the machine's CPU cores beside them; within 8 minutes (the run is cut at 470 s).
#
#   bash benchmarks/gpu.sh            # on the GPU machine, from the repository root
#   bash benchmarks/gpu.sh --dry-run  # the same steps on CPU with tiny sizes (a check here)
#
# The machine's Python must already have jax (a CUDA build), diffrax, equinox, optax,
# optimistix and numba: the package is used from this checkout (PYTHONPATH, no pip install,
# so the `jax<0.11` pin of pyproject.toml does not block jax 0.11) and nothing is fetched.
# CyRK comes as a wheel for that Python (cp312, x86_64) in $CYRK_WHEELS (default
# benchmarks/wheels/, ignored by git), fetched beforehand on a machine with a registry:
#   pip download --only-binary=:all: --python-version 3.12 --platform manylinux_2_28_x86_64 \
#       --no-deps "CyRK==0.20.0" -d benchmarks/wheels        # glibc >= 2.28
#   pip download --only-binary=:all: --python-version 3.12 --platform manylinux2014_x86_64 \
#       --no-deps "CyRK==0.12.1" -d benchmarks/wheels        # fallback, glibc >= 2.17
# It is installed with `pip install --no-index --no-deps --target` into a temporary folder
# (the newest wheel that imports is used). Without CyRK (or numba) the table says so and
# leaves out the CyRK rows. CYRK_FROM_WHEEL=1 installs the wheel even where CyRK imports (a check).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
python="${PYTHON:-python3}"
wheels="${CYRK_WHEELS:-$here/wheels}"
extra=()
if [[ "${1:-}" == "--dry-run" ]]; then extra=(--dry-run); fi

export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
"$python" -c "import jax, diffrax, equinox, optax, optimistix" || {
  echo "gpu.sh: $python lacks jax, diffrax, equinox, optax or optimistix" >&2
  exit 2
}

if [[ -n "${CYRK_FROM_WHEEL:-}" ]] || ! "$python" -c "import CyRK" 2>/dev/null; then
  site="$(mktemp -d)"
  trap 'rm -rf "$site"' EXIT
  found=0
  for wheel in $(ls -r "$wheels"/[cC]y[rR][kK]-*.whl 2>/dev/null); do
    rm -rf "${site:?}"/*
    if "$python" -m pip install --quiet --no-index --no-deps --target "$site" "$wheel" >/dev/null 2>&1 &&
      PYTHONPATH="$site:$PYTHONPATH" "$python" -c "import CyRK.nb" 2>/dev/null; then
      export PYTHONPATH="$site:$PYTHONPATH"
      echo "gpu.sh: CyRK from $(basename "$wheel")"
      found=1
      break
    fi
  done
  [[ $found == 1 ]] || echo "gpu.sh: no CyRK wheel for this Python imports (looked in $wheels); CyRK rows left out"
fi

cd "$root"
if [[ ${#extra[@]} == 0 ]]; then
  timeout 470 "$python" "$here/gpu_table.py"
else
  "$python" "$here/gpu_table.py" "${extra[@]}" # no time limit on a loaded CPU
fi
