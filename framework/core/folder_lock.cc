#include "framework/core/folder_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "framework/core/error.h"

namespace marl {

FolderLock::FolderLock(const std::filesystem::path& folder, const std::string& purpose) {
  std::filesystem::create_directories(folder);
  const std::filesystem::path path = folder / kFileName;
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error("cannot open the lock file " + path.string() + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    // The holder wrote "<pid> <purpose>" when it took the lock.
    char text[256] = {};
    const ssize_t read = ::pread(fd_, text, sizeof text - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (error != EWOULDBLOCK)
      throw Error("cannot lock " + folder.string() + " (" + path.string() + "): " + std::strerror(error));
    std::string holder = read > 0 ? std::string(text, static_cast<std::size_t>(read)) : "";
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    const std::size_t space = holder.find(' ');
    const std::string pid = holder.substr(0, space);
    const std::string what = space == std::string::npos ? "" : holder.substr(space + 1);
    throw Error(folder.string() + " is in use: " + (what.empty() ? "another marl process" : what) +
                (pid.empty() ? "" : " by PID " + pid) + " holds its lock (" + path.string() +
                "); wait for it to finish or stop it, then try again");
  }
  const std::string record = std::to_string(static_cast<long>(::getpid())) + " " + purpose + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, record.data(), record.size(), 0) != static_cast<ssize_t>(record.size())) {
    const std::string reason = std::strerror(errno);
    ::close(fd_);
    fd_ = -1;
    throw Error("cannot write the lock file " + path.string() + ": " + reason);
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the flock
}

FolderLock::FolderLock(FolderLock&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }

FolderLock& FolderLock::operator=(FolderLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

}  // namespace marl
