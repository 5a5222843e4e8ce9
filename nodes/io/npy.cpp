#include "nodes/io/npy.hpp"

#include <cmath>
#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <sstream>

#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"  // DataError

namespace pr {

std::size_t NpyArray::size() const {
  std::size_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

namespace {

std::string header_for(const char* descr, const std::vector<std::size_t>& shape) {
  std::string dims;
  for (std::size_t i = 0; i < shape.size(); ++i) dims += fmt::format("{}{}", i ? ", " : "", shape[i]);
  if (shape.size() == 1) dims += ",";
  std::string dict = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': ({}), }}", descr, dims);
  // magic(6) + version(2) + len(2) + dict + padding + '\n' must be a multiple of 64.
  std::size_t total = 10 + dict.size() + 1;
  std::size_t pad = (64 - total % 64) % 64;
  dict.append(pad, ' ');
  dict += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  out += static_cast<char>(dict.size() & 0xff);
  out += static_cast<char>((dict.size() >> 8) & 0xff);
  return out + dict;
}

std::size_t count(const std::vector<std::size_t>& shape) {
  std::size_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

}  // namespace

std::string encode_npy_f32(const std::vector<std::size_t>& shape, const float* data) {
  std::string out = header_for("<f4", shape);
  out.append(reinterpret_cast<const char*>(data), count(shape) * sizeof(float));
  return out;
}

std::string encode_npy_f64(const std::vector<std::size_t>& shape, const double* data) {
  std::string out = header_for("<f8", shape);
  out.append(reinterpret_cast<const char*>(data), count(shape) * sizeof(double));
  return out;
}

void write_npy_f32(const std::string& path, const std::vector<std::size_t>& shape, const float* data) {
  write_file_atomic(path, encode_npy_f32(shape, data));
}

void write_npy_f64(const std::string& path, const std::vector<std::size_t>& shape, const double* data) {
  write_file_atomic(path, encode_npy_f64(shape, data));
}

NpyArray decode_npy(const std::string& bytes, const std::string& name) {
  auto bad = [&](const std::string& what) -> DataError { return DataError(name, what); };
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) throw bad("not a .npy file (bad magic)");
  unsigned major = static_cast<unsigned char>(bytes[6]);
  std::size_t hlen, hstart;
  if (major == 1) {
    hlen = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    hstart = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) throw bad("truncated header");
    hlen = 0;
    for (int i = 0; i < 4; ++i) hlen |= static_cast<std::size_t>(static_cast<unsigned char>(bytes[8 + i])) << (8 * i);
    hstart = 12;
  } else {
    throw bad(fmt::format("unsupported .npy version {}", major));
  }
  if (hstart + hlen > bytes.size()) throw bad("truncated header");
  std::string h = bytes.substr(hstart, hlen);
  auto value_of = [&](const std::string& key) -> std::string {
    auto k = h.find("'" + key + "'");
    if (k == std::string::npos) throw bad(fmt::format("header has no '{}'", key));
    auto colon = h.find(':', k);
    if (colon == std::string::npos) throw bad("malformed header");
    return h.substr(colon + 1);
  };
  NpyArray a;
  std::string d = value_of("descr");
  auto q1 = d.find('\'');
  auto q2 = d.find('\'', q1 + 1);
  if (q1 == std::string::npos || q2 == std::string::npos) throw bad("malformed descr");
  a.dtype = d.substr(q1 + 1, q2 - q1 - 1);
  std::size_t item;
  if (a.dtype == "<f4") item = 4;
  else if (a.dtype == "<f8") item = 8;
  else throw bad(fmt::format("dtype '{}' is not supported (need <f4 or <f8)", a.dtype));
  std::string fo = value_of("fortran_order");
  if (fo.find("True") < fo.find(',')) throw bad("Fortran-order arrays are not supported");
  std::string s = value_of("shape");
  auto lp = s.find('(');
  auto rp = s.find(')');
  if (lp == std::string::npos || rp == std::string::npos || rp < lp) throw bad("malformed shape");
  std::string dims = s.substr(lp + 1, rp - lp - 1);
  std::stringstream ss(dims);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    auto b = tok.find_first_not_of(" ");
    if (b == std::string::npos) continue;
    std::uint64_t v;
    if (!parse_uint64(tok.substr(b), v)) throw bad(fmt::format("malformed shape '{}'", dims));
    a.shape.push_back(static_cast<std::size_t>(v));
  }
  std::size_t n = 1;
  for (auto dim : a.shape) {
    if (dim != 0 && n > (std::size_t(1) << 40) / dim) throw bad("shape is too large");
    n *= dim;
  }
  std::size_t data_start = hstart + hlen;
  if (bytes.size() - data_start != n * item)
    throw bad(fmt::format("data is {} bytes, shape needs {} (truncated or padded file)", bytes.size() - data_start, n * item));
  a.data.resize(n);
  const char* p = bytes.data() + data_start;
  if (item == 4) {
    for (std::size_t i = 0; i < n; ++i) { float f; std::memcpy(&f, p + 4 * i, 4); a.data[i] = f; }
  } else {
    if (n) std::memcpy(a.data.data(), p, n * 8);  // an empty array has no buffer (memcpy from null is UB)
  }
  return a;
}

NpyArray read_npy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "cannot open");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return decode_npy(bytes, path);
}

}  // namespace pr
