#pragma once
// One process per run folder: train, cv and ablate hold an exclusive lock on <out>/.lock
// (flock) while they run, so that two runs on one --out cannot write over each other. The holder
// writes "pid <pid> on <host>" into the file and empties it when it lets go; the lock itself
// ends with the process, so a killed run leaves no stale lock behind. Under MPI, the rank that
// writes a folder locks it: rank 0 the cv or ablate folder and a data-parallel train run, the
// rank that trains a cell its fold folder.
#include <string>

namespace roadfuse::train {

class RunFolderLock {
 public:
  // Creates `dir` if needed and locks it. Throws at once, naming the folder and the holder's
  // pid and host, when another process holds the lock.
  explicit RunFolderLock(const std::string& dir);
  ~RunFolderLock();
  RunFolderLock(const RunFolderLock&) = delete;
  RunFolderLock& operator=(const RunFolderLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace roadfuse::train
