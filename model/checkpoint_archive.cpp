#include "model/checkpoint_archive.hpp"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <fmt/format.h>
#include <fstream>
#include <memory>
#include <vector>
#include <zip.h>

#include "nodes/io/csv.hpp"  // DataError

namespace pr::model {

namespace {
constexpr zip_uint64_t kMaxCompressedMemberBytes = 16ull << 20;

// The file format versions libtorch 1.13's reader takes (caffe2/serialize/inline_container.h).
constexpr std::uint64_t kMinTorchFileVersion = 1, kMaxTorchFileVersion = 10;

[[noreturn]] void unreadable(const std::string& path, const std::string& why) {
  throw DataError(path, "not a readable checkpoint (" + why + ")");
}

std::uint64_t little_endian(const std::string& bytes, std::size_t at, int width) {
  std::uint64_t v = 0;
  for (int i = width - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(bytes[at + static_cast<std::size_t>(i)]);
  return v;
}

// libzip reads the end-of-central-directory record; libtorch's zip reader (miniz) takes the zip64
// end record instead whenever one is there. An archive whose two records disagree is two
// different archives to the two readers: the fuzzer made one whose zip64 record said 0 members.
// So both must say what libzip found (the classic fields may be the all-ones "see zip64" marks).
void check_end_records(const std::string& path, std::uint64_t members) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::uint64_t size = static_cast<std::uint64_t>(in.tellg());
  const std::uint64_t tail_size = std::min<std::uint64_t>(size, 22 + 0xFFFF);
  std::string tail(tail_size, '\0');
  in.seekg(static_cast<std::streamoff>(size - tail_size));
  in.read(tail.data(), static_cast<std::streamsize>(tail_size));
  const std::size_t end = tail.rfind(std::string("PK\x05\x06", 4));  // as miniz, the last one
  if (!in || end == std::string::npos || end + 22 > tail.size()) unreadable(path, "its zip container: no end record");
  const std::uint64_t entries = little_endian(tail, end + 10, 2), dir_size = little_endian(tail, end + 12, 4),
                      dir_at = little_endian(tail, end + 16, 4);
  std::uint64_t z_entries = entries, z_dir_size = dir_size, z_dir_at = dir_at;
  if (end >= 20 && tail.compare(end - 20, 4, std::string("PK\x06\x07", 4)) == 0) {
    const std::uint64_t record_at = little_endian(tail, end - 20 + 8, 8);
    std::string record(56, '\0');
    if (size >= 56 && record_at <= size - 56) {
      in.seekg(static_cast<std::streamoff>(record_at));
      in.read(record.data(), 56);
    }
    if (in && record.compare(0, 4, std::string("PK\x06\x06", 4)) == 0) {
      z_entries = little_endian(record, 32, 8);
      z_dir_size = little_endian(record, 40, 8);
      z_dir_at = little_endian(record, 48, 8);
    }
  }
  const auto agree = [](std::uint64_t zip64, std::uint64_t classic, std::uint64_t marker) {
    return classic == marker || classic == zip64;
  };
  if (z_entries != members || !agree(z_entries, entries, 0xFFFF) || !agree(z_dir_size, dir_size, 0xFFFFFFFF) ||
      !agree(z_dir_at, dir_at, 0xFFFFFFFF))
    unreadable(path, fmt::format("its zip container: the end records disagree: {} members, a central directory of {} "
                                 "bytes at {} (zip64) against {}, {} at {}, and {} members read",
                                 z_entries, z_dir_size, z_dir_at, entries, dir_size, dir_at, members));
}

// What libtorch's reader requires once it has opened the zip, checked here because where it
// throws it leaks the half-built reader (LeakSanitizer, the checkpoint fuzz harness): members all
// in one folder (it takes the first's), and a version record it reads.
void check_torch_layout(const std::string& path, zip_t* archive, zip_int64_t members) {
  if (members < 1) unreadable(path, "its zip container holds no members");
  const char* first = zip_get_name(archive, 0, 0);
  const std::string name = first ? first : "";
  const std::size_t slash = name.find('/');
  if (slash == std::string::npos)
    unreadable(path, fmt::format("zip member {} is not in a folder, as every member of libtorch's archives is",
                                 name.substr(0, 120)));
  const std::string folder = name.substr(0, slash);
  zip_int64_t version = zip_name_locate(archive, (folder + "/.data/version").c_str(), ZIP_FL_NOCASE);
  if (version < 0) version = zip_name_locate(archive, (folder + "/version").c_str(), ZIP_FL_NOCASE);
  if (version < 0) unreadable(path, fmt::format("zip member {}/version is missing", folder.substr(0, 120)));
  std::unique_ptr<zip_file_t, decltype(&zip_fclose)> member(zip_fopen_index(archive, static_cast<zip_uint64_t>(version), 0),
                                                            &zip_fclose);
  char text[32] = {};
  const zip_int64_t n = member ? zip_fread(member.get(), text, sizeof text - 1) : -1;
  const std::size_t length = n > 0 ? static_cast<std::size_t>(n) : 0;
  // As libtorch reads it (std::stoull): leading blanks, then digits (six at most: far past 10).
  std::size_t i = 0;
  while (i < length && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  std::uint64_t value = 0;
  std::size_t digits = 0;
  for (; i < length && std::isdigit(static_cast<unsigned char>(text[i])) && digits < 6; ++i, ++digits)
    value = value * 10 + static_cast<std::uint64_t>(text[i] - '0');
  if (digits == 0 || value < kMinTorchFileVersion || value > kMaxTorchFileVersion)
    unreadable(path, fmt::format("its libtorch file version is not one of {}..{} that libtorch 1.13 reads",
                                 kMinTorchFileVersion, kMaxTorchFileVersion));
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
  check_end_records(path, static_cast<std::uint64_t>(std::max<zip_int64_t>(members, 0)));
  check_torch_layout(path, archive.get(), members);
}

}  // namespace pr::model
