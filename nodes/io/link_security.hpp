#pragma once
// CURVE on the ZeroMQ links that can leave the machine (zmq_sink → zmq_source, live clients →
// live_source, live_publisher → subscribers), and the rule that a plain link may not leave it.
//
// Keys: `primereach keys generate DIR --name NAME` writes DIR/NAME.key (this end's key pair, mode
// 0600: keep it secret) and DIR/NAME.pub (its public key, to hand to the other end). Both are text,
// Z85 as ZeroMQ prints keys:
//   public = rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7
//   secret = JTKVSB%%)wK0E.X)V>+}o?pNmC{O&4W4b!Ni{Lh6     (NAME.key only)
//
// Roles. The receiving end of a link is the CURVE server: zmq_source, live_source and
// live_publisher take curve_key=FILE (their NAME.key) and curve_allow=PATH (a NAME.pub file, or a
// folder of them: the clients allowed in). The sending end is a client: zmq_sink takes
// curve_key=FILE (its own NAME.key) and curve_server=FILE (the receiver's NAME.pub). Which end
// binds does not matter. A server's allow-list is enforced by a ZAP handler on the node's own
// ZeroMQ context: a client whose key is not listed, or that speaks no CURVE at all, is refused
// during the handshake (before any message reaches the node), logged with its address and key,
// and counted.
//
// Plain links: ipc://, inproc:// and tcp:// to a loopback address (127.x, ::1, localhost) need no
// keys. A tcp:// endpoint that can leave the machine (another host, or a bind on * / 0.0.0.0)
// without keys is a ConfigError unless insecure=true (the command lines' --insecure).
//
// What is protected, and what not: README "Security between machines".
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <zmq.hpp>

#include "nodes/params.hpp"

namespace pr {

struct CurveKeyPair {
  std::string public_key, secret_key;  // Z85, 40 characters each
};

/// A new key pair (zmq_curve_keypair). Throws if this libzmq has no CURVE.
CurveKeyPair generate_curve_keys();
/// Writes DIR/NAME.key (0600, via a temp file) and DIR/NAME.pub. Returns the two paths.
std::pair<std::string, std::string> write_curve_keys(const std::string& dir, const std::string& name, const CurveKeyPair& k);
/// Reads a NAME.key (public and secret) or NAME.pub (public only). DataError naming file:line.
CurveKeyPair read_curve_keys(const std::string& path, bool need_secret);
/// The public keys of a NAME.pub file, or of every *.pub file in a folder.
std::set<std::string> read_allowed_keys(const std::string& path);

/// True for endpoints that cannot leave this machine (ipc, inproc, tcp to loopback).
bool endpoint_stays_local(const std::string& endpoint);

/// A link's security settings from a node's parameters (curve_key, curve_server, curve_allow,
/// insecure), checked against its endpoint and role.
class LinkSecurity {
 public:
  enum class Role { kServer, kClient };
  LinkSecurity(const Params& p, Role role, const std::string& node, const std::string& endpoint);

  bool curve() const { return !keys_.secret_key.empty(); }
  bool server() const { return role_ == Role::kServer; }
  /// Sets the CURVE options on `sock` (before bind/connect); nothing for a plain link.
  void apply(zmq::socket_t& sock) const;
  const std::set<std::string>& allowed() const { return allowed_; }

 private:
  Role role_;
  CurveKeyPair keys_;
  std::string server_public_;
  std::set<std::string> allowed_;
};

/// The guard of a CURVE server socket: the ZAP handler of its ZeroMQ context
/// (inproc://zeromq.zap.01), which allows clients whose public key is listed and refuses the rest,
/// and a monitor of the socket's handshakes, which logs peers that fail before ZAP is asked (no
/// CURVE at all, or the wrong server key). Construct it after setting the socket's CURVE options
/// and before bind/connect, on the thread that owns the socket; destroy it before the socket.
class CurveGuard {
 public:
  CurveGuard(zmq::context_t& ctx, zmq::socket_t& sock, std::set<std::string> allowed, std::string label);
  ~CurveGuard();
  CurveGuard(const CurveGuard&) = delete;
  CurveGuard& operator=(const CurveGuard&) = delete;
  long long allowed_count() const { return allowed_n_; }
  long long refused_count() const { return refused_n_; }

 private:
  void run();
  void answer_zap();
  void read_monitor();
  void log_refusal(const std::string& what);
  zmq::socket_t& sock_;
  std::set<std::string> allowed_;
  std::string label_;
  zmq::socket_t zap_, monitor_;
  std::atomic<bool> stop_{false};
  std::atomic<long long> allowed_n_{0}, refused_n_{0};
  // A refused peer reconnects every ~100 ms: each distinct refusal is logged once per 10 s, with
  // how many like it came in between.
  std::map<std::string, std::pair<std::chrono::steady_clock::time_point, long long>> last_logged_;
  std::thread thread_;
};

/// A CurveGuard for `security` when it is a CURVE server, else null.
std::unique_ptr<CurveGuard> guard_if_server(zmq::context_t& ctx, zmq::socket_t& sock, const LinkSecurity& security,
                                            const std::string& label);

}  // namespace pr
