#pragma once
// Helpers for node tests: read a recording, run nodes on hand-made envelopes, pick payloads.
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "nodes/io/csv.hpp"
#include "nodes/node.hpp"
#include "nodes/pipeline.hpp"

namespace pr::test {

/// The bundled data path (PRIMEREACH_DATA, else ../shared/data as configured by CMake).
std::string data_dir();
bool has_data();
/// Skips the test (with the reason) when the bundled data is absent, as on a fresh clone.
#define PR_NEED_DATA() \
  if (!::pr::test::has_data()) GTEST_SKIP() << "no data at " << ::pr::test::data_dir()
/// A fresh empty folder under the build tree's temp area.
std::string temp_dir(const std::string& name);

/// All envelopes of a recording in merged stream order.
std::vector<Envelope> read_all(Recording& rec, StreamId stream = 1);

/// Runs envelopes through nodes in a line and returns what the last node emitted.
std::vector<Envelope> run_nodes(const std::vector<Envelope>& in, std::vector<std::unique_ptr<Node>> nodes);

template <class T>
std::vector<const T*> payloads(const std::vector<Envelope>& envs) {
  std::vector<const T*> out;
  for (const auto& e : envs)
    if (const T* p = e.get<T>()) out.push_back(p);
  return out;
}

/// Flattens the samples of every batch of type Batch.
template <class Batch>
auto samples(const std::vector<Envelope>& envs) {
  std::vector<typename decltype(Batch::samples)::value_type> out;
  for (const auto* b : payloads<Batch>(envs)) out.insert(out.end(), b->samples.begin(), b->samples.end());
  return out;
}

template <class T>
Envelope env(T&& body, StreamId stream = 1, TimeNs t = 0) {
  return make_envelope(stream, 0, t, std::forward<T>(body));
}

/// Runs f and returns the Error's what(); fails the test if nothing, or something else, is thrown.
template <class Error, class F>
std::string error_of(F&& f, const char* name) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a " << name << ": " << e.what();
    return {};
  }
  ADD_FAILURE() << "no " << name << " thrown";
  return {};
}
template <class F>
std::string data_error(F&& f) { return error_of<DataError>(std::forward<F>(f), "DataError"); }
template <class F>
std::string config_error(F&& f) { return error_of<ConfigError>(std::forward<F>(f), "ConfigError"); }

inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

/// A (T,22,3) joints .npy as frames (throws DataError if the shape is wrong).
std::vector<BodyPose> load_joints(const std::string& path);
/// HumanML3D's bundled clip new_joints/012314.npy (170 frames) from the data path.
std::vector<BodyPose> humanml3d_clip();

void write_text(const std::string& path, const std::string& text);
std::string read_text(const std::string& path);
/// A JSON file, parsed (a missing file fails the test and throws).
nlohmann::json read_json(const std::string& path);

/// The rows of a dataset's discarded.csv (after its header), split at commas (no field is quoted).
std::vector<std::vector<std::string>> discarded_rows(const std::string& dataset_dir);

/// A TCP endpoint on 127.0.0.1 whose port was free a moment ago (the kernel's pick).
std::string free_tcp_endpoint();

}  // namespace pr::test
