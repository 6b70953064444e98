#!/usr/bin/env bash
# Sets up surfaceflow on a fresh Debian-like machine (Python 3.11, root or sudo):
# the Debian packages (LIGGGHTS 3.8 with OpenMPI; slurm-wlm and munge for the SLURM path and its
# test), a virtual environment in .venv and the
# package installed into it in editable mode with its test extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if ! command -v liggghts >/dev/null 2>&1 || ! command -v mpirun >/dev/null 2>&1 || ! command -v sbatch >/dev/null 2>&1; then
    echo "setup: installing LIGGGHTS 3.8, OpenMPI and a local SLURM (slurm-wlm, munge) from Debian" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq liggghts slurm-wlm munge >/dev/null
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating the virtual environment .venv" >&2
    "$PYTHON" -m venv .venv
fi
echo "setup: installing surfaceflow into .venv" >&2
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test]'
