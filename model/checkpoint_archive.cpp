#include "model/checkpoint_archive.hpp"

#include <fmt/format.h>
#include <memory>
#include <vector>
#include <zip.h>

#include "nodes/io/csv.hpp"  // DataError

namespace pr::model {

namespace {
constexpr zip_uint64_t kMaxCompressedMemberBytes = 16ull << 20;

[[noreturn]] void unreadable(const std::string& path, const std::string& why) {
  throw DataError(path, "not a readable checkpoint (" + why + ")");
}
}  // namespace

void check_checkpoint_archive(const std::string& path) {
  int code = 0;
  std::unique_ptr<zip_t, decltype(&zip_discard)> archive(zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code),
                                                         &zip_discard);
  if (!archive) {
    zip_error_t error;
    zip_error_init_with_code(&error, code);
    const std::string why = zip_error_strerror(&error);
    zip_error_fini(&error);
    unreadable(path, "its zip container: " + why);
  }
  const zip_int64_t members = zip_get_num_entries(archive.get(), 0);
  std::vector<char> buffer(1 << 16);
  for (zip_int64_t i = 0; i < members; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(archive.get(), static_cast<zip_uint64_t>(i), 0, &st) != 0)
      unreadable(path, fmt::format("zip member {}: {}", i, zip_strerror(archive.get())));
    const std::string name = (st.valid & ZIP_STAT_NAME) && st.name ? std::string(st.name).substr(0, 120) : fmt::format("#{}", i);
    // Tensors are stored; libtorch deflates only its code and pickles, which are small. A member
    // that inflates past the bound is refused before anything reads it (libtorch would allocate it).
    const bool stored = (st.valid & ZIP_STAT_COMP_METHOD) && st.comp_method == ZIP_CM_STORE;
    if (!stored && (!(st.valid & ZIP_STAT_SIZE) || st.size > kMaxCompressedMemberBytes))
      unreadable(path, fmt::format("zip member {} inflates to {} bytes, over the {} MiB a compressed member may hold",
                                   name, st.size, kMaxCompressedMemberBytes >> 20));
    std::unique_ptr<zip_file_t, decltype(&zip_fclose)> member(zip_fopen_index(archive.get(), static_cast<zip_uint64_t>(i), 0),
                                                              &zip_fclose);
    if (!member)
      unreadable(path, fmt::format("zip member {}: {}", name, zip_strerror(archive.get())));
    // libzip compares the CRC-32 when the member has been read to its end.
    for (;;) {
      const zip_int64_t n = zip_fread(member.get(), buffer.data(), buffer.size());
      if (n < 0)
        unreadable(path, fmt::format("zip member {}: {}", name, zip_file_strerror(member.get())));
      if (n == 0) break;
    }
  }
}

}  // namespace pr::model
