#pragma once
// One writer per folder: an advisory lock (flock) on <folder>/.lock, held while a process trains
// into a run folder, writes an evaluation into it or runs a sweep in its folder. A second
// process is refused at once, with an error naming the folder and the holder's PID; the kernel
// drops the lock when its holder exits, however it dies, so a lock left by a dead process is no
// obstacle (the file stays, with its last holder's PID, and is taken over).

#include <filesystem>
#include <string>

namespace marl {

class FolderLock {
 public:
  // Takes the lock of `folder` (created if missing) for `purpose` ("training", "a sweep", ...),
  // or throws marl::Error "<folder> is in use: <purpose of the holder> by PID <pid> ...".
  // Locks of the same folder taken twice in one process conflict too (each is its own open file).
  FolderLock(const std::filesystem::path& folder, const std::string& purpose);
  ~FolderLock();
  FolderLock(FolderLock&& other) noexcept;
  FolderLock& operator=(FolderLock&& other) noexcept;
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

  // The lock file's name inside a locked folder (".lock"), for code that lists run folders.
  static constexpr const char* kFileName = ".lock";

 private:
  int fd_ = -1;
};

}  // namespace marl
