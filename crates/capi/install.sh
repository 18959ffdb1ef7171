#!/usr/bin/env bash
# Install the sinew C library for a C/C++ controller:
#   crates/capi/install.sh PREFIX [debug|release]   (default release)
# builds libsinew_c (shared and static) and installs
#   PREFIX/include/sinew.h, PREFIX/lib/libsinew_c.{so,a},
#   PREFIX/lib/pkgconfig/sinew.pc       (pkg-config --cflags --libs sinew)
#   PREFIX/lib/cmake/sinew/…            (find_package(sinew), sinew::sinew)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
prefix="${1:?usage: install.sh PREFIX [debug|release]}"
profile="${2:-release}"
mkdir -p "$prefix"
prefix="$(cd "$prefix" && pwd)"
if [ "$profile" = release ]; then
  cargo build --quiet --release -p sinew-capi --manifest-path "$root/Cargo.toml"
else
  cargo build --quiet -p sinew-capi --manifest-path "$root/Cargo.toml"
fi
version="$(sed -n 's/^version = "\(.*\)"/\1/p' "$root/Cargo.toml" | head -1)"
target="${CARGO_TARGET_DIR:-$root/target}/$profile"
install -d "$prefix/include" "$prefix/lib/pkgconfig" "$prefix/lib/cmake/sinew"
install -m 644 "$here/include/sinew.h" "$prefix/include/"
install -m 755 "$target/libsinew_c.so" "$prefix/lib/"
install -m 644 "$target/libsinew_c.a" "$prefix/lib/"
sed -e "s|@PREFIX@|$prefix|" -e "s|@VERSION@|$version|" "$here/pkg/sinew.pc.in" > "$prefix/lib/pkgconfig/sinew.pc"
install -m 644 "$here/pkg/sinewConfig.cmake" "$prefix/lib/cmake/sinew/"
sed -e "s|@VERSION@|$version|" "$here/pkg/sinewConfigVersion.cmake.in" > "$prefix/lib/cmake/sinew/sinewConfigVersion.cmake"
echo "installed sinew $version ($profile) into $prefix"
