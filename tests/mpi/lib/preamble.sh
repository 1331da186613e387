# Sourced by the tests in tests/mpi/ after their `set` line, with their arguments
# (ROADFUSE_BINARY SOURCE_DIR MPIEXEC): tests/cli/lib/preamble.sh (bin, src, $work, fail), then
# mpiexec (default mpirun) and the Open MPI settings for a test: root allowed, more ranks than
# cores, no binding. It lives in lib/ so that CMake's tests/mpi/*.sh glob does not take it for a test.
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/../../cli/lib/preamble.sh" "$@"
mpiexec="${3:-mpirun}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_hwloc_base_binding_policy=none
