# Sourced after lib/preamble.sh by the tests that train: the tests' tiny model (base 4, depth 2,
# 32 x 96) on a small synthetic set in $work/ds, its cache in $work/cache.
#   tiny_dataset FRAMES SEED  writes that set (`roadfuse synth`, 208 x 64 frames) to ds
#   "${tiny[@]}"              the --set options of the model; a test adds its own after them
#                             (a later --set of the same key wins)
tiny=(--set data.root="$work/ds" --set data.cache_dir="$work/cache" --set data.height=32
      --set data.width=96 --set model.base=4 --set model.depth=2)
tiny_dataset() {
  "$bin" synth --out ds --frames "$1" --seed "$2" --width 208 --height 64 >/dev/null
}
