# Sourced by the tests in tests/cli/ and tests/mpi/ after their `set` line, with their arguments
# (ROADFUSE_BINARY SOURCE_DIR): sets bin and src, makes a scratch folder $work that is removed on
# exit and the working folder, and defines fail MESSAGE (prints FAIL: MESSAGE, exits 1).
# It lives in lib/ so that CMake's tests/cli/*.sh glob does not take it for a test.
bin="$1"
src="$2"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
fail() { echo "FAIL: $*"; exit 1; }
