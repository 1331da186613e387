# Sourced by tests that compare run files byte for byte across runs: the provenance records
# (eval/provenance.h) hold times, the host and the rank count, which differ between runs that
# compute the same numbers. strip_provenance FILE prints FILE without its record:
#   *.safetensors: the header's "provenance" metadata entry (and the header's space padding);
#                  the tensor bytes after the header unchanged
#   *.json:        the top-level "provenance" object (dumped with 2-space indentation)
#   *.md:          the "## Provenance" block at the end
# same_apart_from_provenance A B: A and B are the same bytes once stripped.
strip_provenance() {
  case "$1" in
    *.safetensors)
      local n
      n=$(od -An -tu8 -N8 "$1" | tr -d ' ')
      head -c $((8 + n)) "$1" | tail -c "$n" |
        sed -E 's/"provenance":"([^"\\]|\\.)*",?//; s/,"provenance":"([^"\\]|\\.)*"//; s/ +$//'
      printf '\n-- tensors --\n'
      tail -c +$((9 + n)) "$1" ;;
    *.json) sed '/^  "provenance": {$/,/^  },\{0,1\}$/d' "$1" ;;
    *.md) sed '/^## Provenance$/,$d' "$1" ;;
    *) cat "$1" ;;
  esac
}
same_apart_from_provenance() {
  cmp -s <(strip_provenance "$1") <(strip_provenance "$2")
}
