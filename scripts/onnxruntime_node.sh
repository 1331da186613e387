# npm's onnxruntime-node (its bundled linux x64 CPU library), for scripts/check_onnx.sh and
# bench/compare.sh; sourced, not run.
#
#   source scripts/onnxruntime_node.sh
#   ort_node_setup || ...   # installs once, exports NODE_PATH; 1 with a message on stderr
#
# Environment: ORT_DIR (where onnxruntime-node is installed, default
# ~/.cache/roadfuse/onnxruntime-node), ORT_VERSION (default 1.31.1). Needs node and npm (Debian:
# nodejs npm) and the npm registry once.

ort_dir="${ORT_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/roadfuse/onnxruntime-node}"
ort_version="${ORT_VERSION:-1.31.1}"

# Sets ort_runtime ("onnxruntime-node <version>") and exports NODE_PATH; prefix names the caller
# in its messages.
ort_node_setup() {
  local prefix="${1:-onnxruntime_node.sh}"
  if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    echo "$prefix: needs node and npm (apt-get install nodejs npm)" >&2
    return 1
  fi
  # onnxruntime-node carries the CPU binaries; its install script only fetches optional GPU
  # providers from elsewhere, so it is skipped (--ignore-scripts).
  if [ ! -f "$ort_dir/node_modules/onnxruntime-node/package.json" ]; then
    mkdir -p "$ort_dir" || return 1
    echo "$prefix: installing onnxruntime-node@$ort_version into $ort_dir" >&2
    if ! (cd "$ort_dir" && npm install --silent --no-audit --no-fund --ignore-scripts "onnxruntime-node@$ort_version" >/dev/null); then
      echo "$prefix: npm could not install onnxruntime-node@$ort_version (is the npm registry reachable?)" >&2
      return 1
    fi
  fi
  export NODE_PATH="$ort_dir/node_modules"
  if ! node -e "require('onnxruntime-node')" >/dev/null 2>&1; then
    echo "$prefix: onnxruntime-node in $ort_dir does not load" >&2
    return 1
  fi
  ort_runtime="onnxruntime-node $(node -p "require('$ort_dir/node_modules/onnxruntime-node/package.json').version")"
}
