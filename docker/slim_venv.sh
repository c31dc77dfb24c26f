#!/bin/sh
# Remove from the image's virtual environment what the service never runs (build stage of
# docker/Dockerfile; measured on the 1.26 GB image of 2026-12: the venv was 1018 MB of it).
#
#   * pip and setuptools: nothing is installed at run time (~25 MB).
#   * The cmeel prefix of pinocchio's wheels (coal, eigenpy, boost, assimp, urdfdom, ...):
#     C/C++ headers (201 MB, 189 MB of them boost's), CMake and pkg-config files, static
#     libraries, man pages and docs, and its command-line tools (qhull, octomap, assimp, ...).
#   * The packages' own test suites (`tests` directories: numpy, scipy, numba, matplotlib,
#     dask, ...; ~85 MB with their bytecode).
#   * Symbol tables and debug sections of shared libraries (`strip --strip-unneeded`: the
#     dynamic symbols that loading needs stay), except the auditwheel-vendored `*.libs`
#     directories, whose files patchelf rewrote (~70 MB: pinocchio's bindings 47 -> 24 MB,
#     uvloop 14 -> 2 MB, llvmlite 179 -> 160 MB).
#   * Copies of one shared library under its soname aliases (libassimp.so, .so.6, .so.6.0.5:
#     wheels cannot carry symbolic links): one file, the aliases become links.
#
# llvmlite stays: numba needs it to load the kernels' cache and to compile them again on a
# CPU unlike the build machine's.
#
# Usage: slim_venv.sh VENV   (needs binutils' strip)
set -eu

VENV="$1"
SP="$VENV/lib/python3.11/site-packages"
PREFIX="$SP/cmeel.prefix"
[ -d "$SP" ] && [ -d "$PREFIX" ] || { echo "slim_venv.sh: no $SP/cmeel.prefix" >&2; exit 1; }

"$VENV/bin/python" -m pip uninstall --yes --quiet pip setuptools

# The cmeel tools' launchers in the venv's bin run `cmeel.run` on a binary of the prefix.
for tool in "$PREFIX"/bin/*; do
    rm -f "$VENV/bin/$(basename "$tool")"
done
rm -rf "$PREFIX/include" "$PREFIX/bin" "$PREFIX/share/cmake" "$PREFIX/share/doc" \
    "$PREFIX/share/man" "$PREFIX/lib/cmake" "$PREFIX/lib/pkgconfig" "$PREFIX/lib64/cmake" \
    "$PREFIX/lib64/pkgconfig"
find "$SP" -type f -name '*.a' -delete

find "$SP" -type d -name tests -prune -exec rm -rf {} +

find "$SP" -type f \( -name '*.so' -o -name '*.so.*' \) ! -path '*.libs/*' \
    -exec strip --strip-unneeded {} +

# Identical soname aliases in one directory -> relative symbolic links to the longest name.
"$VENV/bin/python" - "$SP" <<'EOF'
import hashlib
import os
import sys
from collections import defaultdict

saved = 0
for root, _dirs, files in os.walk(sys.argv[1]):
    groups: dict[tuple[str, str], list[str]] = defaultdict(list)
    for name in files:
        path = os.path.join(root, name)
        if ".so" not in name or os.path.islink(path):
            continue
        with open(path, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
        groups[(name.split(".so", 1)[0], digest)].append(name)
    for names in groups.values():
        if len(names) < 2:
            continue
        keep = max(names, key=len)
        for name in names:
            if name != keep:
                path = os.path.join(root, name)
                saved += os.path.getsize(path)
                os.remove(path)
                os.symlink(keep, path)
print(f"slim_venv.sh: soname aliases linked, {saved / 1e6:.0f} MB saved")
EOF

du -sh "$VENV"
