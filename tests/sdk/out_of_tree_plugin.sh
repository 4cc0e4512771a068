#!/usr/bin/env bash
# usage: out_of_tree_plugin.sh BUILD_DIR CXX_COMPILER
# Installs BUILD_DIR into a scratch prefix, configures and builds plugins/example_corridor as a
# project of its own against that prefix, then runs the installed marl with the plugin: it must
# list the plugin's scenario, pass check-env and train a few episodes with an installed preset.
# Run from the source root (ctest does). Fails on the first step that does not work.
set -euo pipefail
build_dir="$1"
compiler="$2"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
prefix="$scratch/prefix"

step() { echo "== $*"; }
step "install $build_dir into $prefix"
cmake --install "$build_dir" --prefix "$prefix" > "$scratch/install.log"
for installed in bin/marl lib/cmake/marl/marlConfig.cmake lib/cmake/marl/marlTargets.cmake \
                 include/marl/framework/core/plugin.h share/marl/configs/examples/corridor.toml; do
  [[ -e "$prefix/$installed" ]] || { echo "not installed: $installed"; exit 1; }
done
ls "$prefix"/lib/libmarl.so* > /dev/null

step "configure and build plugins/example_corridor against the prefix"
launcher=()
if command -v ccache > /dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S plugins/example_corridor -B "$scratch/plugin" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_COMPILER="$compiler" "${launcher[@]}" -DCMAKE_PREFIX_PATH="$prefix" > "$scratch/configure.log" \
  || { cat "$scratch/configure.log"; exit 1; }
cmake --build "$scratch/plugin" > "$scratch/build.log" 2>&1 || { cat "$scratch/build.log"; exit 1; }
plugin="$scratch/plugin/plugins/libmarl_example_corridor.so"
[[ -f "$plugin" ]] || { echo "the build left no $plugin"; exit 1; }

step "the installed marl loads the plugin"
marl="$prefix/bin/marl"
# The installed binary finds the installed libmarl.so through its RPATH, not the build tree's.
if ldd "$marl" | grep -q "$build_dir"; then echo "installed marl links the build tree"; ldd "$marl"; exit 1; fi
listing="$("$marl" --plugin "$plugin" list scenarios)"
grep -q "corridor — example plugin" <<< "$listing" || { echo "corridor not listed:"; echo "$listing"; exit 1; }
"$marl" --plugin "$plugin" check-env corridor --set agents=3
cd "$scratch"
"$marl" --plugin "$plugin" train "$prefix/share/marl/configs/examples/corridor.toml" \
  --set trainer.episodes=20 --set trainer.eval_every=0 --set trainer.progress=none --out "$scratch/run"
[[ -f "$scratch/run/summary.json" ]] || { echo "no summary.json"; exit 1; }
echo "out-of-tree plugin: built against $prefix, loaded, checked and trained"
