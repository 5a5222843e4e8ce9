#include "nodes/io/link_security.hpp"

#include <array>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <spdlog/spdlog.h>
#include <zmq_addon.hpp>

#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"  // DataError
#include "nodes/node.hpp"    // ConfigError

namespace fs = std::filesystem;

namespace pr {

CurveKeyPair generate_curve_keys() {
  if (!zmq_has("curve")) throw std::runtime_error("this libzmq was built without CURVE (libsodium)");
  char pub[41], sec[41];
  if (zmq_curve_keypair(pub, sec) != 0) throw std::runtime_error(fmt::format("zmq_curve_keypair: {}", zmq_strerror(zmq_errno())));
  return {pub, sec};
}

std::pair<std::string, std::string> write_curve_keys(const std::string& dir, const std::string& name, const CurveKeyPair& k) {
  fs::create_directories(dir);
  const std::string key = (fs::path(dir) / (name + ".key")).string(), pub = (fs::path(dir) / (name + ".pub")).string();
  const std::string head = fmt::format("# primereach CURVE keys '{}' (primereach keys generate)\n", name);
  // The secret file is private from its creation (mode 0600), before its contents are written.
  write_file_atomic(key,
                    head + "# the key pair of this end of a link: keep it secret\npublic = " + k.public_key +
                        "\nsecret = " + k.secret_key + "\n",
                    0600);
  write_file_atomic(pub, head + "# the public key: give it to the other end of the link\npublic = " + k.public_key + "\n");
  return {key, pub};
}

CurveKeyPair read_curve_keys(const std::string& path, bool need_secret) {
  std::ifstream in(path);
  if (!in) throw DataError(path, "cannot open the key file");
  CurveKeyPair k;
  std::string line;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#') continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) throw DataError(fmt::format("{}:{}", path, n), "expected 'public = KEY' or 'secret = KEY'");
    auto trim = [](std::string s) {
      const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
      return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
    };
    const std::string name = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    std::uint8_t raw[32];
    if (value.size() != 40 || !zmq_z85_decode(raw, value.c_str()))
      throw DataError(fmt::format("{}:{}", path, n), "a key is 40 characters of Z85 (primereach keys generate)");
    if (name == "public") k.public_key = value;
    else if (name == "secret") k.secret_key = value;
    else throw DataError(fmt::format("{}:{}", path, n), fmt::format("unknown entry '{}'", name));
  }
  if (k.public_key.empty()) throw DataError(path, "no public key");
  if (need_secret && k.secret_key.empty())
    throw DataError(path, "no secret key: give this end's NAME.key, not the other end's NAME.pub");
  return k;
}

std::set<std::string> read_allowed_keys(const std::string& path) {
  std::set<std::string> keys;
  if (fs::is_directory(path)) {
    for (const auto& e : fs::directory_iterator(path))
      if (e.is_regular_file() && e.path().extension() == ".pub") keys.insert(read_curve_keys(e.path().string(), false).public_key);
    if (keys.empty()) throw DataError(path, "no *.pub files: nobody would be allowed in");
  } else {
    keys.insert(read_curve_keys(path, false).public_key);
  }
  return keys;
}

bool endpoint_stays_local(const std::string& endpoint) {
  if (endpoint.rfind("ipc://", 0) == 0 || endpoint.rfind("inproc://", 0) == 0) return true;
  if (endpoint.rfind("tcp://", 0) != 0) return false;  // pgm, udp, ...: not ours to judge, treat as leaving
  std::string host = endpoint.substr(6);
  if (const auto semi = host.rfind(';'); semi != std::string::npos) host = host.substr(semi + 1);  // source;dest
  if (!host.empty() && host[0] == '[') {
    const auto close = host.find(']');
    host = close == std::string::npos ? host : host.substr(1, close - 1);
  } else if (const auto colon = host.rfind(':'); colon != std::string::npos) {
    host = host.substr(0, colon);
  }
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

LinkSecurity::LinkSecurity(const Params& p, Role role, const std::string& node, const std::string& endpoint)
    : role_(role) {
  const std::string key = p.str("curve_key"), server = p.str("curve_server"), allow = p.str("curve_allow");
  const bool insecure = p.flag("insecure", false), local = endpoint_stays_local(endpoint);
  const bool server_role = role == Role::kServer;
  if (server_role && !server.empty())
    throw ConfigError(fmt::format("{}: curve_server= is for the sending end (this end is the CURVE server: curve_key= "
                                  "and curve_allow=)", node));
  if (!server_role && !allow.empty())
    throw ConfigError(fmt::format("{}: curve_allow= is for the receiving end (this end is a CURVE client: curve_key= "
                                  "and curve_server=)", node));
  const std::string other = server_role ? allow : server;
  if (key.empty() != other.empty())
    throw ConfigError(fmt::format("{}: CURVE needs both curve_key= and {}", node, server_role ? "curve_allow=" : "curve_server="));
  if (!key.empty()) {
    keys_ = read_curve_keys(key, true);
    if (server_role) allowed_ = read_allowed_keys(allow);
    else server_public_ = read_curve_keys(server, false).public_key;
    return;
  }
  if (!local && !insecure)
    throw ConfigError(fmt::format(
        "{}: {} can leave this machine and the link has no keys: give {} (primereach keys generate DIR), or "
        "insecure=true (--insecure) to send in the clear",
        node, endpoint, server_role ? "curve_key=DIR/NAME.key curve_allow=DIR_OF_CLIENT_PUBS" : "curve_key=DIR/NAME.key curve_server=RECEIVER.pub"));
}

void LinkSecurity::apply(zmq::socket_t& sock) const {
  if (!curve()) return;
  sock.set(zmq::sockopt::curve_secretkey, keys_.secret_key);
  sock.set(zmq::sockopt::curve_publickey, keys_.public_key);
  if (role_ == Role::kServer) {
    sock.set(zmq::sockopt::curve_server, 1);
    sock.set(zmq::sockopt::zap_domain, "primereach");
  } else {
    sock.set(zmq::sockopt::curve_serverkey, server_public_);
  }
}

// ------------------------------------------------------------------------------------ CurveGuard

CurveGuard::CurveGuard(zmq::context_t& ctx, zmq::socket_t& sock, std::set<std::string> allowed, std::string label)
    : sock_(sock), allowed_(std::move(allowed)), label_(std::move(label)), zap_(ctx, zmq::socket_type::rep),
      monitor_(ctx, zmq::socket_type::pair) {
  zap_.set(zmq::sockopt::linger, 0);
  try {
    zap_.bind("inproc://zeromq.zap.01");
  } catch (const zmq::error_t& e) {
    throw std::runtime_error(fmt::format("{}: cannot start the ZAP handler ({})", label_, e.what()));
  }
  // Handshakes that fail before ZAP is asked (no CURVE, a wrong server key) show only here.
  const std::string mon = fmt::format("inproc://primereach-curve-monitor-{}", static_cast<const void*>(this));
  if (zmq_socket_monitor(sock_.handle(), mon.c_str(),
                         ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                             ZMQ_EVENT_HANDSHAKE_FAILED_AUTH) != 0)
    throw std::runtime_error(fmt::format("{}: cannot monitor the socket ({})", label_, zmq_strerror(zmq_errno())));
  monitor_.set(zmq::sockopt::linger, 0);
  monitor_.connect(mon);
  thread_ = std::thread([this] { run(); });  // the sockets move to the thread here (a full barrier)
}

CurveGuard::~CurveGuard() {
  stop_ = true;
  thread_.join();
  zmq_socket_monitor(sock_.handle(), nullptr, 0);
  if (refused_n_ > 0 || allowed_n_ > 0)
    spdlog::info("{}: CURVE: {} handshake(s) allowed, {} refused", label_, allowed_n_.load(), refused_n_.load());
}

void CurveGuard::run() {
  zmq::pollitem_t items[] = {{zap_.handle(), 0, ZMQ_POLLIN, 0}, {monitor_.handle(), 0, ZMQ_POLLIN, 0}};
  while (!stop_) {
    try {
      zmq::poll(items, 2, std::chrono::milliseconds(100));
      if (items[0].revents & ZMQ_POLLIN) answer_zap();
      if (items[1].revents & ZMQ_POLLIN) read_monitor();
    } catch (const zmq::error_t& e) {
      if (e.num() == ETERM) return;
      spdlog::error("{}: CURVE guard: {}", label_, e.what());
    }
  }
}

// ZAP (RFC 27): request [version, request id, domain, address, routing id, mechanism, credentials...],
// reply [version, request id, status code, status text, user id, metadata].
void CurveGuard::answer_zap() {
  std::vector<zmq::message_t> req;
  if (!zmq::recv_multipart(zap_, std::back_inserter(req))) return;
  auto frame = [&](std::size_t i) { return i < req.size() ? req[i].to_string() : std::string(); };
  const std::string address = frame(3), mechanism = frame(5);
  std::string key, why;
  bool ok = false;
  if (mechanism != "CURVE") {
    why = fmt::format("mechanism {} (no CURVE keys)", mechanism.empty() ? "?" : mechanism);
  } else if (req.size() < 7 || req[6].size() != 32) {
    why = "a malformed CURVE credential";
  } else {
    char z85[41];
    zmq_z85_encode(z85, static_cast<const std::uint8_t*>(req[6].data()), 32);
    key = z85;
    ok = allowed_.count(key) > 0;
    if (!ok) why = "its key is not in the allow-list (curve_allow=)";
  }
  if (ok) ++allowed_n_;
  else {
    ++refused_n_;
    log_refusal(fmt::format("refused a peer at {}{}: {}", address.empty() ? "?" : address,
                            key.empty() ? "" : " with key " + key, why));
  }
  const zmq::const_buffer request_id = req.size() > 1 ? zmq::const_buffer(req[1].data(), req[1].size()) : zmq::const_buffer();
  std::array<zmq::const_buffer, 6> reply = {zmq::str_buffer("1.0"), request_id,
                                            ok ? zmq::str_buffer("200") : zmq::str_buffer("400"),
                                            ok ? zmq::str_buffer("OK") : zmq::str_buffer("refused"),
                                            ok ? zmq::buffer(key) : zmq::const_buffer(), zmq::const_buffer()};
  zmq::send_multipart(zap_, reply);
}

void CurveGuard::read_monitor() {
  std::vector<zmq::message_t> ev;
  if (!zmq::recv_multipart(monitor_, std::back_inserter(ev)) || ev.empty() || ev[0].size() < 6) return;
  std::uint16_t event = 0;
  std::uint32_t value = 0;
  std::memcpy(&event, ev[0].data(), 2);
  std::memcpy(&value, static_cast<const char*>(ev[0].data()) + 2, 4);
  if (event == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH) return;  // ZAP said no: logged in answer_zap
  ++refused_n_;
  const std::string on = ev.size() > 1 ? ev[1].to_string() : "?";
  if (event == ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL) {  // the value is an errno: the peer left mid-handshake
    log_refusal(fmt::format("refused a peer on {}: the handshake broke off ({}); a peer without CURVE keys hangs up "
                            "like this when it reads this end's greeting first",
                            on, std::strerror(static_cast<int>(value))));
    return;
  }
  const char* why = value == ZMQ_PROTOCOL_ERROR_ZMTP_MECHANISM_MISMATCH ? "it speaks no CURVE (no keys)"
                    : value >= ZMQ_PROTOCOL_ERROR_ZMTP_CRYPTOGRAPHIC && value < ZMQ_PROTOCOL_ERROR_ZAP_UNSPECIFIED
                        ? "its handshake does not decrypt (it has the wrong server key)"
                        : "the handshake failed";
  log_refusal(fmt::format("refused a peer on {}: {} (ZeroMQ handshake error 0x{:x})", on, why, value));
}

void CurveGuard::log_refusal(const std::string& what) {
  const auto now = std::chrono::steady_clock::now();
  auto [it, first] = last_logged_.try_emplace(what, now, 0);
  if (!first && now - it->second.first < std::chrono::seconds(10)) {
    ++it->second.second;
    return;
  }
  const long long again = it->second.second;
  spdlog::warn("{}: {}{}", label_, what, again ? fmt::format(" (and {} more like it in the last 10 s)", again) : "");
  it->second = {now, 0};
}

std::unique_ptr<CurveGuard> guard_if_server(zmq::context_t& ctx, zmq::socket_t& sock, const LinkSecurity& security,
                                            const std::string& label) {
  if (!security.curve() || !security.server()) return nullptr;
  return std::make_unique<CurveGuard>(ctx, sock, security.allowed(), label);
}

}  // namespace pr
