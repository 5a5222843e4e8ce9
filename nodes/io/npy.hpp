#pragma once
// NumPy .npy files (format v1.0/2.0, little-endian float32/float64, C order): what numpy.load
// reads and numpy.save writes. Malformed files give a DataError naming the file.
#include <cstdint>
#include <string>
#include <vector>

namespace pr {

struct NpyArray {
  std::vector<std::size_t> shape;
  std::vector<double> data;  // values widened to double, C order
  std::string dtype;         // "<f4" or "<f8" as stored
  std::size_t size() const;
};

/// Encodes a float32 array as .npy bytes (v1.0 header, padded to 64 bytes).
std::string encode_npy_f32(const std::vector<std::size_t>& shape, const float* data);
std::string encode_npy_f64(const std::vector<std::size_t>& shape, const double* data);

void write_npy_f32(const std::string& path, const std::vector<std::size_t>& shape, const float* data);
void write_npy_f64(const std::string& path, const std::vector<std::size_t>& shape, const double* data);

NpyArray read_npy(const std::string& path);
NpyArray decode_npy(const std::string& bytes, const std::string& name);

}  // namespace pr
