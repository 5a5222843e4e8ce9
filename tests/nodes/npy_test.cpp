// .npy files: the encoder writes numpy 1.x's np.save bytes (checked against a hand-built header and
// against the bundled HumanML3D files), f32/f64 round trips, malformed files are DataErrors, and
// writes are atomic (no temp file left behind).
#include "nodes/io/npy.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "nodes/io/csv.hpp"  // DataError
#include "util/test_util.hpp"

namespace pr {
namespace npy_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;

const std::string kMagicV1("\x93NUMPY\x01\x00", 8);

// What np.save writes for a little-endian C-order array: magic, u16 LE header length, the dict padded
// with spaces so that the whole header is a multiple of 64 bytes, then '\n'.
std::string numpy_header(const std::string& dict) {
  std::string h = dict;
  while ((10 + h.size() + 1) % 64 != 0) h += ' ';
  h += '\n';
  return kMagicV1 + static_cast<char>(h.size() & 0xff) + static_cast<char>(h.size() >> 8) + h;
}

template <class T>
std::string raw(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

std::vector<std::string> files_in(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

using test::contains;
using test::data_error;

// A valid f4 file with the given header dict and `n` floats of data.
std::string npy_with_dict(const std::string& dict, std::size_t n) {
  std::vector<float> v(n);
  std::iota(v.begin(), v.end(), 1.0f);
  return numpy_header(dict) + raw(v);
}

// ================================================================== encoding

// Byte-for-byte what numpy 1.x's np.save(f, np.zeros((2, 22, 3), np.float32)-like data) writes.
TEST(Npy, EncodeMatchesNumpyBytes3d) {
  std::vector<float> v(2 * 22 * 3);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = 0.25f * i - 3.0f;
  const std::string got = encode_npy_f32({2, 22, 3}, v.data());
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 22, 3), }";
  const std::string want = numpy_header(dict) + raw(v);
  EXPECT_EQ(got, want);
  // Spelled out: 128-byte header, length field 118 little-endian, '\n' last.
  ASSERT_GE(got.size(), 128u);
  EXPECT_EQ(got.substr(0, 8), kMagicV1);
  EXPECT_EQ(static_cast<unsigned char>(got[8]), 118);
  EXPECT_EQ(static_cast<unsigned char>(got[9]), 0);
  EXPECT_EQ(got.substr(10, dict.size()), dict);
  EXPECT_EQ(got.substr(10 + dict.size(), 128 - 11 - dict.size()), std::string(128 - 11 - dict.size(), ' '));
  EXPECT_EQ(got[127], '\n');
  EXPECT_EQ(got.size(), 128 + v.size() * 4);
  float first;
  std::memcpy(&first, got.data() + 128, 4);
  EXPECT_EQ(first, -3.0f);
}

TEST(Npy, EncodeOneDimensionalShapeHasTrailingComma) {
  const std::vector<float> v = {1, 2, 3, 4, 5};
  const std::string got = encode_npy_f32({5}, v.data());
  EXPECT_EQ(got, numpy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }") + raw(v));
  const std::vector<double> d = {1.5, -2.5};
  EXPECT_EQ(encode_npy_f64({2}, d.data()),
            numpy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }") + raw(d));
  // numpy's 0-d array: shape "()".
  const double s = 7;
  EXPECT_EQ(encode_npy_f64({}, &s), numpy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (), }") +
                                        raw(std::vector<double>{7}));
}

// Whatever the shape, the header (magic through '\n') is a multiple of 64 bytes and padded with spaces.
TEST(Npy, HeaderLengthIsMultipleOf64) {
  const std::vector<std::vector<std::size_t>> shapes = {
      {}, {0}, {1}, {263}, {170, 22, 3}, {12345678, 0}, {1, 1, 1, 1, 1, 1, 1}, {4294967296ull, 0, 7}, {0, 3}};
  for (const auto& shape : shapes) {
    SCOPED_TRACE(shape.size());
    std::size_t n = 1;
    for (auto d : shape) n *= d;
    std::vector<float> v(n, 1.0f);
    const std::string b = encode_npy_f32(shape, v.data());
    const std::size_t hlen = static_cast<unsigned char>(b[8]) | (static_cast<unsigned char>(b[9]) << 8);
    EXPECT_EQ((10 + hlen) % 64, 0u);
    EXPECT_EQ(b[10 + hlen - 1], '\n');
    const std::string h = b.substr(10, hlen);
    const auto close = h.rfind('}');
    ASSERT_NE(close, std::string::npos);
    EXPECT_EQ(h.find_first_not_of(' ', close + 1), hlen - 1);  // only spaces up to the final '\n'
    EXPECT_EQ(b.size(), 10 + hlen + 4 * n);
    // And the decoder reads the shape back.
    NpyArray a = decode_npy(b, "mem");
    EXPECT_EQ(a.shape, shape);
    EXPECT_EQ(a.size(), n);
  }
}

// ================================================================== round trips

TEST(Npy, RoundTripF32) {
  const std::string dir = test::temp_dir("npy_f32");
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> v = {0.0f,          -0.0f,
                          1.5f,          -2.25f,
                          3.4028235e38f, 1.17549435e-38f,
                          1e-45f,        inf,
                          -inf,          std::numeric_limits<float>::quiet_NaN(),
                          0.1f,          12345.678f};
  const std::string path = dir + "/a.npy";
  write_npy_f32(path, {3, 4}, v.data());
  NpyArray a = read_npy(path);
  EXPECT_EQ(a.dtype, "<f4");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{3, 4}));
  ASSERT_EQ(a.data.size(), v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (std::isnan(v[i]))
      EXPECT_TRUE(std::isnan(a.data[i])) << i;
    else
      EXPECT_EQ(a.data[i], static_cast<double>(v[i])) << i;  // widened exactly
  }
  EXPECT_TRUE(std::signbit(a.data[1]));
  EXPECT_EQ(test::read_text(path), encode_npy_f32({3, 4}, v.data()));
}

TEST(Npy, RoundTripF64) {
  const std::string dir = test::temp_dir("npy_f64");
  std::vector<double> v(2 * 22 * 3);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::sin(0.1 * i) * 1e3 + 1e-12 * i;
  v[5] = std::numeric_limits<double>::denorm_min();
  v[6] = -std::numeric_limits<double>::max();
  const std::string path = dir + "/b.npy";
  write_npy_f64(path, {2, 22, 3}, v.data());
  NpyArray a = read_npy(path);
  EXPECT_EQ(a.dtype, "<f8");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{2, 22, 3}));
  EXPECT_EQ(a.data, v);
}

TEST(Npy, EmptyArrayRoundTrip) {
  const std::string dir = test::temp_dir("npy_empty");
  write_npy_f32(dir + "/e.npy", {0, 22, 3}, nullptr);
  NpyArray a = read_npy(dir + "/e.npy");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{0, 22, 3}));
  EXPECT_TRUE(a.data.empty());
  EXPECT_EQ(a.size(), 0u);
}

// Found by fuzz/npy_fuzz (UBSan): an empty float64 array copied its data from a null buffer.
TEST(Npy, EmptyF64ArrayRoundTrip) {
  const std::string dir = test::temp_dir("npy_empty_f64");
  write_npy_f64(dir + "/e.npy", {0, 263}, nullptr);
  NpyArray a = read_npy(dir + "/e.npy");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{0, 263}));
  EXPECT_TRUE(a.data.empty());
}

// ================================================================== real numpy files

// Files written by numpy itself: shape and dtype as stored, finite values, and the encoder reproduces
// the file byte for byte from the decoded values (the strongest check of numpy compatibility).
TEST(Npy, ReadsBundledHumanMl3dFiles) {
  if (!test::has_data()) GTEST_SKIP() << "bundled data not found at " << test::data_dir();
  const std::string joints = test::data_dir() + "/humanml3d/new_joints/012314.npy";
  const std::string mean = test::data_dir() + "/humanml3d/Mean.npy";
  struct Case {
    std::string path;
    std::vector<std::size_t> shape;
  };
  for (const auto& c : {Case{joints, {170, 22, 3}}, Case{mean, {263}}}) {
    SCOPED_TRACE(c.path);
    ASSERT_TRUE(fs::exists(c.path));
    NpyArray a = read_npy(c.path);
    EXPECT_EQ(a.dtype, "<f4");
    EXPECT_EQ(a.shape, c.shape);
    ASSERT_EQ(a.data.size(), a.size());
    for (double x : a.data) ASSERT_TRUE(std::isfinite(x));
    std::vector<float> f(a.data.begin(), a.data.end());
    EXPECT_EQ(encode_npy_f32(a.shape, f.data()), test::read_text(c.path))
        << "re-encoding differs from numpy's file";
  }
  // Plausible content: joint 0 (pelvis) of a HumanML3D motion sits about 0.8-1.1 m above the floor.
  NpyArray a = read_npy(joints);
  EXPECT_GT(a.data[1], 0.5);
  EXPECT_LT(a.data[1], 1.3);
}

// ================================================================== malformed files

TEST(Npy, MalformedFilesAreDataErrors) {
  const std::string good = npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", 6);
  ASSERT_NO_THROW(decode_npy(good, "good.npy"));
  struct Case {
    std::string what, bytes, expect;
  };
  std::vector<Case> cases = {
      {"empty", "", "magic"},
      {"bad magic", "\x93NUMPZ" + good.substr(6), "magic"},
      {"text file", "t,x,y\n1,2,3\n", "magic"},
      {"magic only", good.substr(0, 8), ""},
      {"header cut", good.substr(0, 70), "truncated header"},
      {"header length beyond file", good.substr(0, 8) + std::string("\xff\xff", 2) + good.substr(10),
       "truncated header"},
      {"data cut", good.substr(0, good.size() - 1), "truncated"},
      {"no data", good.substr(0, 128), "truncated"},
      {"extra data", good + std::string(4, '\0'), "padded"},
      {"int32", npy_with_dict("{'descr': '<i4', 'fortran_order': False, 'shape': (2, 3), }", 6), "<i4"},
      {"big-endian", npy_with_dict("{'descr': '>f4', 'fortran_order': False, 'shape': (2, 3), }", 6), ">f4"},
      {"float16", npy_with_dict("{'descr': '<f2', 'fortran_order': False, 'shape': (2, 3), }", 6), "<f2"},
      {"fortran", npy_with_dict("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }", 6), "Fortran"},
      {"fortran last", npy_with_dict("{'descr': '<f4', 'shape': (2, 3), 'fortran_order': True}", 6),
       "Fortran"},
      {"shape word", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (2, x), }", 6),
       "shape"},
      {"shape negative", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (-2, 3), }", 6),
       "shape"},
      {"shape float", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (2.5, 3), }", 6),
       "shape"},
      {"shape list", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': [2, 3], }", 6),
       "shape"},
      {"shape unclosed", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, }", 6), ""},
      {"shape huge",
       npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }", 6),
       "too large"},
      {"no shape", npy_with_dict("{'descr': '<f4', 'fortran_order': False, }", 1), "shape"},
      {"no descr", npy_with_dict("{'fortran_order': False, 'shape': (2, 3), }", 6), "descr"},
      {"descr unquoted", npy_with_dict("{'descr': f4, 'fortran_order': False, 'shape': (2, 3), }", 6), ""},
      {"version 4", good.substr(0, 6) + std::string("\x04\x00", 2) + good.substr(8), "version"},
      {"version 2 cut", good.substr(0, 6) + std::string("\x02\x00\x76\x00\x00", 5), "truncated"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    std::string msg = data_error([&] { decode_npy(c.bytes, "bad.npy"); });
    EXPECT_TRUE(contains(msg, "bad.npy")) << msg;
    EXPECT_TRUE(contains(msg, c.expect)) << msg;
  }
  // Every prefix of a valid file is rejected (the full file is the only valid length).
  for (std::size_t n = 0; n < good.size(); ++n) {
    SCOPED_TRACE(n);
    data_error([&] { decode_npy(good.substr(0, n), "cut.npy"); });
  }
  // read_npy: missing file and an on-disk bad file name the path.
  const std::string dir = test::temp_dir("npy_bad");
  std::string msg = data_error([&] { read_npy(dir + "/missing.npy"); });
  EXPECT_TRUE(contains(msg, dir + "/missing.npy")) << msg;
  test::write_text(dir + "/cut.npy", good.substr(0, good.size() - 3));
  msg = data_error([&] { read_npy(dir + "/cut.npy"); });
  EXPECT_TRUE(contains(msg, dir + "/cut.npy")) << msg;
}

// Header variants numpy also writes or accepts: other key order, a v2.0 header (u32 length).
TEST(Npy, AcceptedHeaderVariants) {
  NpyArray a =
      decode_npy(npy_with_dict("{'shape': (3, 2), 'fortran_order': False, 'descr': '<f4'}", 6), "order.npy");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{3, 2}));
  EXPECT_EQ(a.data, (std::vector<double>{1, 2, 3, 4, 5, 6}));

  std::string dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
  while ((12 + dict.size() + 1) % 64 != 0) dict += ' ';
  dict += '\n';
  std::string v2 = std::string("\x93NUMPY\x02\x00", 8);
  for (int i = 0; i < 4; ++i) v2 += static_cast<char>((dict.size() >> (8 * i)) & 0xff);
  v2 += dict + raw(std::vector<double>{-1.5, 2.5});
  NpyArray b = decode_npy(v2, "v2.npy");
  EXPECT_EQ(b.dtype, "<f8");
  EXPECT_EQ(b.data, (std::vector<double>{-1.5, 2.5}));
}

// ================================================================== atomic writes

// write_npy_* goes through a temp file + rename: afterwards the folder holds exactly the target files,
// an existing file is replaced whole, and a failed write leaves nothing behind.
TEST(Npy, WritesAreAtomicNoTempFilesLeft) {
  const std::string dir = test::temp_dir("npy_atomic");
  std::vector<float> f(170 * 22 * 3, 0.5f);
  std::vector<double> d(263, -1.0);
  for (int i = 0; i < 20; ++i) write_npy_f32(dir + "/joints.npy", {170, 22, 3}, f.data());
  write_npy_f64(dir + "/mean.npy", {263}, d.data());
  EXPECT_EQ(files_in(dir), (std::vector<std::string>{"joints.npy", "mean.npy"}));

  // Overwrite with a smaller array: the new content replaces the old entirely.
  std::vector<float> small = {9, 8};
  write_npy_f32(dir + "/joints.npy", {2}, small.data());
  NpyArray a = read_npy(dir + "/joints.npy");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{2}));
  EXPECT_EQ(a.data, (std::vector<double>{9, 8}));
  EXPECT_EQ(files_in(dir), (std::vector<std::string>{"joints.npy", "mean.npy"}));

  // A write into a missing folder fails and creates nothing; a write over a folder fails and removes its
  // temp.
  EXPECT_ANY_THROW(write_npy_f32(dir + "/no/such/dir/x.npy", {2}, small.data()));
  fs::create_directories(dir + "/occupied.npy/inside");
  EXPECT_ANY_THROW(write_npy_f32(dir + "/occupied.npy", {2}, small.data()));
  EXPECT_EQ(files_in(dir), (std::vector<std::string>{"joints.npy", "mean.npy", "occupied.npy"}));
}

}  // namespace npy_test
}  // namespace pr
