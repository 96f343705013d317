#!/usr/bin/env bash
# Print the path of a CPython 3.12 interpreter, or fail naming what was tried.
# ROS 2 Jazzy wheels (rclpy & co.) are built for CPython 3.12 only.
set -euo pipefail

tried=()

is_py312() {
    # A pyenv shim can exist on PATH yet fail to run, so actually run it.
    local v
    v="$("$1" -c 'import sys, platform; print(platform.python_implementation(), "%d.%d" % sys.version_info[:2])' 2>/dev/null)" || return 1
    [ "$v" = "CPython 3.12" ]
}

if cand="$(command -v python3.12 2>/dev/null)"; then
    tried+=("python3.12 on PATH ($cand)")
    if is_py312 "$cand"; then
        echo "$cand"
        exit 0
    fi
else
    tried+=("python3.12 on PATH (not found)")
fi

pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
shopt -s nullglob
for cand in "$pyenv_root"/versions/3.12.*/bin/python3; do
    tried+=("$cand")
    if is_py312 "$cand"; then
        echo "$cand"
        exit 0
    fi
done
shopt -u nullglob
[ ${#tried[@]} -gt 1 ] || tried+=("$pyenv_root/versions/3.12.*/bin/python3 (no match)")

{
    echo "error: no CPython 3.12 interpreter found (ROS 2 Jazzy wheels need exactly 3.12)."
    echo "Looked for:"
    for t in "${tried[@]}"; do echo "  - $t"; done
    echo "Install CPython 3.12 (e.g. 'pyenv install 3.12') or put python3.12 on PATH."
} >&2
exit 1
