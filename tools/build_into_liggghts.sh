#!/usr/bin/env bash
# Builds LIGGGHTS with this project's styles (fix lbm/fluid, fix lbm/couple)
# compiled in through LIGGGHTS's own FixStyle mechanism.
#
#   tools/build_into_liggghts.sh [LIGGGHTS_DIR]
#
# Without LIGGGHTS_DIR: fetches the LIGGGHTS 3.8.0 source (the upstream tarball
# of Debian's source package, checked by its SHA-256) into
# build/liggghts-src/. With it: uses that tree (its top folder, holding src/).
# Copies liggghts_lbm/{lbm_,coupling_,fix_lbm_}* into src/, then configures
# tools/liggghts_tree/CMakeLists.txt and builds the executable
# $LBM_TREE_BUILD_DIR/liggghts (default build/liggghts-tree/liggghts).
# A file of the same name already in src/ that this script did not put there
# (it keeps their list in src/.liggghts_lbm_files) is never overwritten.
# Environment: LBM_TREE_BUILD_DIR, LBM_NATIVE=ON|OFF, LIGGGHTS_WITH_VTK=ON|OFF.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${LBM_TREE_BUILD_DIR:-$REPO/build/liggghts-tree}"
TARBALL_URL="http://deb.debian.org/debian/pool/main/l/liggghts/liggghts_3.8.0+repack1.orig.tar.xz"
# Checksums-Sha256 of liggghts_3.8.0+repack1-9.dsc (Debian bookworm)
TARBALL_SHA256="c18721d9a870c5170f03b91e4f1ffe13335c66ed1f0ff2c64ebd3be91c37867a"

die() { echo "build_into_liggghts: $*" >&2; exit 1; }

if [[ $# -gt 1 || ${1:-} == -h || ${1:-} == --help ]]; then
  sed -n '2,16p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  [[ $# -gt 1 ]] && exit 2 || exit 0
fi

if [[ $# -eq 1 ]]; then
  TREE="$(cd "$1" && pwd)" || die "no such folder: $1"
else
  TREE="$REPO/build/liggghts-src/LIGGGHTS-PUBLIC-3.8.0"
  if [[ ! -f "$TREE/src/lammps.h" ]]; then
    mkdir -p "$REPO/build/liggghts-src"
    archive="$REPO/build/liggghts-src/$(basename "$TARBALL_URL")"
    if [[ ! -f "$archive" ]]; then
      echo "fetching $TARBALL_URL"
      curl -fsSL -o "$archive.part" "$TARBALL_URL" || die "could not fetch $TARBALL_URL"
      mv "$archive.part" "$archive"
    fi
    echo "$TARBALL_SHA256  $archive" | sha256sum -c --quiet - \
      || die "$archive does not have the SHA-256 of Debian's liggghts_3.8.0+repack1.orig.tar.xz"
    tar -xJf "$archive" -C "$REPO/build/liggghts-src"
  fi
fi
SRC="$TREE/src"
[[ -f "$SRC/lammps.h" && -f "$SRC/fix_multisphere.h" ]] \
  || die "$TREE is not a LIGGGHTS 3.x tree (no src/lammps.h or src/fix_multisphere.h)"

# Refuse to replace a file this script did not write (before touching anything).
manifest="$SRC/.liggghts_lbm_files"
mapfile -t ours < <(cd "$REPO/liggghts_lbm" && ls lbm_*.h lbm_*.cpp coupling_*.h coupling_*.cpp fix_lbm_*.h fix_lbm_*.cpp)
for f in "${ours[@]}"; do
  if [[ -e "$SRC/$f" ]] && ! grep -qxF "$f" "$manifest" 2>/dev/null && ! cmp -s "$REPO/liggghts_lbm/$f" "$SRC/$f"; then
    die "$SRC/$f exists and was not written by this script; move it away first"
  fi
done

# Two lines of LIGGGHTS 3.8.0 that GCC 11 and later reject in every C++11+
# mode, rewritten to their standard equivalent, and the null screen written to
# while reading a template file with comments under -screen none (a segfault):
# only where found verbatim; the original file is kept as *.before_liggghts_lbm.
python3 - "$SRC" <<'PY'
import pathlib, sys
src = pathlib.Path(sys.argv[1])
fixes = {
    "utils.h": ("return static_cast< std::ostringstream & >(( std::ostringstream() << std::dec << a ) ).str();",
                "std::ostringstream oss; oss << std::dec << a; return oss.str();"),
    "finish.cpp": ("if (neighbor->lists[m]->numneigh > 0) {",
                   "if (neighbor->lists[m]->numneigh != NULL) {"),
    "input_multisphere.cpp": ('if (me == 0) fprintf(screen,"Note: Skipping empty line or comment line in clump file\\n");',
                              'if (me == 0 && screen) fprintf(screen,"Note: Skipping empty line or comment line in clump file\\n");'),
}
for name, (old, new) in fixes.items():
    path = src / name
    text = path.read_text() if path.exists() else ""
    if old in text:
        backup = path.with_name(name + ".before_liggghts_lbm")
        if not backup.exists():
            backup.write_text(text)
        path.write_text(text.replace(old, new))
        print(f"fixed: {path} (original kept as {backup.name})")
PY

# Copy the styles. Files of an earlier copy that the project no longer has
# would still be compiled: remove them.
touch "$manifest"
while read -r f; do
  [[ -n "$f" && ! -e "$REPO/liggghts_lbm/$f" ]] && rm -f "$SRC/$f"
done < "$manifest"
for f in "${ours[@]}"; do
  cmp -s "$REPO/liggghts_lbm/$f" "$SRC/$f" || cp "$REPO/liggghts_lbm/$f" "$SRC/$f"
done
printf '%s\n' "${ours[@]}" > "$manifest"
echo "copied ${#ours[@]} files into $SRC"

cmake -S "$REPO/tools/liggghts_tree" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release \
  -DLIGGGHTS_SRC="$SRC" -DLBM_NATIVE="${LBM_NATIVE:-ON}" \
  -DLIGGGHTS_WITH_VTK="${LIGGGHTS_WITH_VTK:-ON}" >/dev/null
cmake --build "$BUILD" -j"$(nproc)"
echo "built $BUILD/liggghts"
