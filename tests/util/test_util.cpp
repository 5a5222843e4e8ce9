#include "test_util.hpp"

#include <arpa/inet.h>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <netinet/in.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <unistd.h>

#include "nodes/io/npy.hpp"
#include "nodes/readers/stream_merger.hpp"

namespace pr::test {

namespace {
// spdlog's registry is built by the first call that logs. In a test whose first log line comes
// from a node's thread, another thread then reads the registry that thread built, ordered only by
// the function-local static's guard inside libspdlog.so, which TSan cannot see (not built with
// TSan). The product's main() sets its logger before starting any thread; here the registry is
// built before main(), as there.
[[maybe_unused]] const bool spdlog_registry_built = (spdlog::default_logger_raw(), true);
}  // namespace

std::string data_dir() {
  if (const char* d = std::getenv("PRIMEREACH_DATA")) return d;
  return PR_DATA_DIR;
}

bool has_data() { return std::filesystem::exists(data_dir() + "/README.md"); }

namespace {
// The test process's folder under /tmp, removed when the process exits (PRIMEREACH_KEEP_TEST_FILES=1
// keeps it): a whole ctest run leaves ~2.6 GB otherwise, and CI runs the suite twice (plain, ASan)
// on a disk that once ran out. Only by the process that made it: a forked child exits too.
struct TestFolder {
  std::filesystem::path path;
  pid_t owner;
  ~TestFolder() {
    if (::getpid() != owner || std::getenv("PRIMEREACH_KEEP_TEST_FILES")) return;
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};
}  // namespace

std::string temp_dir(const std::string& name) {
  static const TestFolder folder{std::filesystem::temp_directory_path() / ("primereach-test-" + std::to_string(::getpid())),
                                 ::getpid()};
  const auto& base = folder.path;
  auto dir = base / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

std::vector<Envelope> read_all(Recording& rec, StreamId stream) {
  std::vector<Envelope> out;
  read_recording_sequentially(stream, rec, [&](const Envelope& e) { out.push_back(e); });
  return out;
}

std::vector<Envelope> run_nodes(const std::vector<Envelope>& in, std::vector<std::unique_ptr<Node>> nodes) {
  SequentialPipeline p(std::move(nodes));
  for (const auto& e : in) p.push(e);
  p.finish();
  return p.output();
}

std::vector<BodyPose> load_joints(const std::string& path) {
  const NpyArray a = read_npy(path);
  if (a.shape.size() != 3 || a.shape[1] != 22 || a.shape[2] != 3) throw DataError(path, "expected (T, 22, 3)");
  std::vector<BodyPose> f(a.shape[0]);
  for (std::size_t t = 0; t < f.size(); ++t)
    for (int j = 0; j < 22; ++j) {
      const double* p = &a.data[(t * 22 + j) * 3];
      f[t][j] = Vec3(p[0], p[1], p[2]);
    }
  return f;
}

std::vector<BodyPose> humanml3d_clip() { return load_joints(data_dir() + "/humanml3d/new_joints/012314.npy"); }

void write_text(const std::string& path, const std::string& text) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  return nlohmann::json::parse(in);
}

std::vector<std::vector<std::string>> discarded_rows(const std::string& dataset_dir) {
  std::istringstream csv(read_text(dataset_dir + "/discarded.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "dataset,recording,key,action,t_event_s,stage,reason,window_start_s") << dataset_dir;
  std::vector<std::vector<std::string>> rows;
  while (std::getline(csv, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    rows.push_back(std::move(f));
  }
  return rows;
}

std::string free_tcp_endpoint() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
    throw std::runtime_error("no free port");
  ::close(fd);
  return "tcp://127.0.0.1:" + std::to_string(ntohs(a.sin_port));
}

}  // namespace pr::test
