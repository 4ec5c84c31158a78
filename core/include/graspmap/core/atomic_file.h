#pragma once
// Files replaced atomically: written under a fresh temporary name in the target's
// directory and renamed over the target, so that a crash never leaves a partial file
// under the final name and a failure leaves the old one untouched. The temporary is
// created exclusively (mkstemp: O_CREAT | O_EXCL, a random name), so a file or symlink
// planted beforehand is never written through (issue 22 item 14).
#include <filesystem>
#include <string_view>

namespace graspmap {

class TempFile {
 public:
  // Creates `.NAME.tmp-XXXXXX` beside target (mode 0644); Error naming target if it cannot.
  explicit TempFile(const std::filesystem::path& target);
  ~TempFile();  // removes the temporary unless committed
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& target() const { return target_; }
  void Write(std::string_view bytes);
  // For writers that open path() by name themselves (HDF5): Error unless path() is still
  // the file this object created (same device and inode, not a symlink).
  void CheckStillOurs() const;
  // fsync, rename over the target, fsync the directory.
  void Commit();

 private:
  std::filesystem::path target_, path_;
  int fd_ = -1;
  bool committed_ = false;
};

void WriteFileAtomically(const std::filesystem::path& target, std::string_view bytes);

// Whether candidate is a temporary TempFile makes for target (".NAME.tmp-" and letters or
// digits), e.g. to remove those a killed writer left once no other writer can be running.
bool IsTempFileOf(const std::filesystem::path& candidate, const std::filesystem::path& target);

// Removes target's temporaries that no live TempFile holds (a killed writer's: each
// TempFile holds a lock on its file while it lives); returns how many. Safe while other
// writers of target run.
int RemoveStaleTempFiles(const std::filesystem::path& target);

}  // namespace graspmap
