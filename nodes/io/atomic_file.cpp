#include "nodes/io/atomic_file.hpp"

#include "nodes/io/output_error.hpp"

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fmt/format.h>
#include <stdexcept>
#include <unistd.h>

namespace pr {

std::string temp_name_for(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return fmt::format("{}.tmp-{}-{}", path, ::getpid(), counter++);
}

void write_file_atomic(const std::string& path, std::string_view bytes, unsigned mode) {
  const std::string tmp = temp_name_for(path);
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, static_cast<mode_t>(mode));
  if (fd < 0) throw OutputError(fmt::format("{}: cannot create ({})", tmp, std::strerror(errno)));
  std::size_t done = 0;
  while (done < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw OutputError(fmt::format("{}: write failed ({})", tmp, std::strerror(err)));
    }
    done += static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0) {
    int err = errno;
    ::unlink(tmp.c_str());
    throw OutputError(fmt::format("{}: close failed ({})", tmp, std::strerror(err)));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    int err = errno;
    ::unlink(tmp.c_str());
    throw OutputError(fmt::format("{}: rename to {} failed ({})", tmp, path, std::strerror(err)));
  }
}

std::string staging_folder_for(std::string out) {
  while (out.size() > 1 && out.back() == '/') out.pop_back();
  return out + ".partial-" + std::to_string(::getpid());
}

void replace_folder(const std::string& staging, const std::string& out_dir) {
  namespace fs = std::filesystem;
  std::string out = out_dir;
  while (out.size() > 1 && out.back() == '/') out.pop_back();
  std::error_code ec;
  std::string old;
  if (fs::exists(out)) {
    old = out + ".old-" + std::to_string(::getpid());
    fs::remove_all(old, ec);
    fs::rename(out, old);
  }
  fs::rename(staging, out);
  if (!old.empty()) fs::remove_all(old, ec);
}

}  // namespace pr
