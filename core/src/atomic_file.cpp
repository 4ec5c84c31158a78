#include "graspmap/core/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include "graspmap/core/error.h"

namespace graspmap {
namespace {

std::filesystem::path DirOf(const std::filesystem::path& target) {
  return target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
}

std::string TempPrefix(const std::filesystem::path& target) {
  std::string prefix(1, '.');
  prefix += target.filename().string();
  prefix += ".tmp-";
  return prefix;
}

}  // namespace

TempFile::TempFile(const std::filesystem::path& target) : target_(target) {
  const auto dir = DirOf(target);
  std::error_code ec;
  Require(std::filesystem::is_directory(dir, ec), "{}: directory {} does not exist", target.string(), dir.string());
  std::string name = (dir / TempPrefix(target)).string();
  name += "XXXXXX";
  std::vector<char> buffer(name.begin(), name.end());
  buffer.push_back('\0');
  fd_ = ::mkostemp(buffer.data(), O_CLOEXEC);
  Require(fd_ >= 0, "{}: cannot create a temporary file in {}: {}", target.string(), dir.string(), std::strerror(errno));
  path_ = std::filesystem::path(buffer.data());
  ::fchmod(fd_, 0644);
  // An open-file-description lock held while this object lives, so that
  // RemoveStaleTempFiles tells a live writer's temporary from a killed one's. (OFD locks
  // and HDF5's flock on the same file do not interact.)
  struct ::flock lock {};
  lock.l_type = F_WRLCK;
  lock.l_whence = SEEK_SET;
  ::fcntl(fd_, F_OFD_SETLK, &lock);
}

TempFile::~TempFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_ && !path_.empty()) ::unlink(path_.c_str());
}

void TempFile::Write(std::string_view bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    Require(n > 0, "{}: write failed (disk full?): {}", target_.string(), std::strerror(errno));
    done += static_cast<std::size_t>(n);
  }
}

void TempFile::CheckStillOurs() const {
  struct ::stat mine {}, now {};
  Require(::fstat(fd_, &mine) == 0 && ::lstat(path_.c_str(), &now) == 0 && S_ISREG(now.st_mode) && mine.st_dev == now.st_dev &&
              mine.st_ino == now.st_ino,
          "{}: its temporary file {} was replaced by another process; nothing was written", target_.string(), path_.string());
}

void TempFile::Commit() {
  CheckStillOurs();
  Require(::fsync(fd_) == 0, "{}: fsync failed: {}", target_.string(), std::strerror(errno));
  std::error_code ec;
  std::filesystem::rename(path_, target_, ec);
  Require(!ec, "{}: cannot move {} into place: {}", target_.string(), path_.string(), ec.message());
  committed_ = true;
  if (const int dir = ::open(DirOf(target_).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dir >= 0) {
    ::fsync(dir);  // the rename itself, durable
    ::close(dir);
  }
}

void WriteFileAtomically(const std::filesystem::path& target, std::string_view bytes) {
  TempFile tmp(target);
  tmp.Write(bytes);
  tmp.Commit();
}

bool IsTempFileOf(const std::filesystem::path& candidate, const std::filesystem::path& target) {
  // (Also the names of older graspmap versions: the same prefix and a PID.)
  const std::string name = candidate.filename().string(), prefix = TempPrefix(target);
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return false;
  for (std::size_t i = prefix.size(); i < name.size(); ++i)
    if (!std::isalnum(static_cast<unsigned char>(name[i]))) return false;
  return true;
}

int RemoveStaleTempFiles(const std::filesystem::path& target) {
  int removed = 0;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(DirOf(target), ec)) {
    if (!IsTempFileOf(e.path(), target)) continue;
    const int fd = ::open(e.path().c_str(), O_RDWR | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) continue;
    struct ::flock lock {};
    lock.l_type = F_WRLCK;
    lock.l_whence = SEEK_SET;
    struct ::stat opened {}, named {};
    // Ours to remove only when no writer holds it, and it is still the file we locked.
    if (::fcntl(fd, F_OFD_SETLK, &lock) == 0 && ::fstat(fd, &opened) == 0 && ::lstat(e.path().c_str(), &named) == 0 &&
        S_ISREG(named.st_mode) && opened.st_dev == named.st_dev && opened.st_ino == named.st_ino &&
        ::unlink(e.path().c_str()) == 0)
      ++removed;
    ::close(fd);
  }
  return removed;
}

}  // namespace graspmap
