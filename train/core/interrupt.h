#pragma once
// SIGINT/SIGTERM become a flag the training loop polls between steps, so an interrupted run
// writes a checkpoint and exits cleanly instead of dying mid-write.

namespace roadfuse::train {

// Installs the handlers (idempotent). A second signal while the first is handled kills at once.
void install_interrupt_handlers();
bool interrupt_requested();
int interrupt_signal();  // the signal number received, 0 if none
void clear_interrupt();  // for tests
// Records `signal` as if it had arrived here: under MPI, rank 0 takes on the interrupt another
// rank saw, so that it exits as interrupted too.
void note_interrupt(int signal);

}  // namespace roadfuse::train
