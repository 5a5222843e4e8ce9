// CURVE on the zmq edge between processes (nodes/io/link_security.hpp): `primereach keys
// generate`, a sender whose key the receiver allows gives the bytes of the plain run; a sender
// with a key not in the allow-list, and one with no keys, are refused during the handshake and
// logged, and nothing they send reaches the receiver's graph (it ends with no dataset). A plain
// tcp link that can leave the machine is refused unless insecure=true.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fmt/format.h>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "nodes/io/link_security.hpp"
#include "nodes/zmq_sink.hpp"
#include "nodes/zmq_source.hpp"
#include "util/process.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr {
namespace curve_link_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using test::Proc;
using KV = std::map<std::string, std::string>;

struct Keys {
  std::string dir;
  Keys() : dir(test::temp_dir("curve-keys")) {
    fs::remove_all(dir);
    for (const char* name : {"receiver", "alice", "mallory"})
      EXPECT_EQ(test::run_binary(fmt::format("keys generate {} --name {}", dir, name), dir + "-" + name + ".log"), 0);
    fs::create_directories(dir + "/allowed");
    fs::copy(dir + "/alice.pub", dir + "/allowed/alice.pub");
  }
  std::string key(const std::string& name) const { return dir + "/" + name + ".key"; }
  std::string pub(const std::string& name) const { return dir + "/" + name + ".pub"; }
  std::string public_key(const std::string& name) const { return read_curve_keys(pub(name), false).public_key; }
};

const Keys& keys() {
  static const Keys k;
  return k;
}

const std::string& recording() {
  static const std::string r = test::scenario("curve-rec", 40, 4, 21);
  return r;
}

TEST(CurveLink, KeysGenerateWritesASecretPairAndAPublicKey) {
  const auto& k = keys();
  const CurveKeyPair pair = read_curve_keys(k.key("alice"), true);
  EXPECT_EQ(pair.public_key.size(), 40u);
  EXPECT_EQ(pair.secret_key.size(), 40u);
  EXPECT_EQ(read_curve_keys(k.pub("alice"), false).public_key, pair.public_key);
  EXPECT_EQ(test::read_text(k.pub("alice")).find("secret"), std::string::npos);
  struct stat st {};
  ASSERT_EQ(::stat(k.key("alice").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_NE(k.public_key("alice"), k.public_key("mallory"));
  // A second generate would lock out every peer holding the old .pub: refused without --force.
  EXPECT_EQ(test::run_binary(fmt::format("keys generate {} --name alice", k.dir), k.dir + "-again.log"), 64);
  EXPECT_THROW(read_curve_keys(k.pub("alice"), true), DataError);  // a .pub is no key pair
}

TEST(CurveLink, TheRightKeyConnectsAndGivesThePlainRunsBytes) {
  const auto& k = keys();
  const std::string dir = test::temp_dir("curve-right");
  ASSERT_EQ(test::run_binary(fmt::format("curate --format adt {} --out {}/plain", recording(), dir), dir + "/plain.log"), 0);
  const std::string ep = test::free_tcp_endpoint();
  Proc receiver(fmt::format("curate --receive {} --curve-key {} --curve-allow {}/allowed --out {}/curve", ep,
                            k.key("receiver"), k.dir, dir),
                dir + "/recv.log");
  Proc sender(fmt::format("curate --format adt {} --send {} --curve-key {} --curve-server {} --sender-name alice",
                          recording(), ep, k.key("alice"), k.pub("receiver")),
              dir + "/send.log");
  EXPECT_EQ(sender.wait(60), 0) << sender.text();
  ASSERT_EQ(receiver.wait(60), 0) << receiver.text();
  test::expect_same_folder(dir + "/plain", dir + "/curve");
  EXPECT_NE(receiver.text().find("CURVE: 1 handshake(s) allowed, 0 refused"), std::string::npos) << receiver.text();
}

// The receiver waits `timeout_s` for a sender it allows; the refused one's messages never arrive.
// `logged`: the reasons the receiver may give, any one of them.
void expect_refused(const std::string& name, const std::string& sender_security, const std::vector<std::string>& logged) {
  const auto& k = keys();
  const std::string dir = test::temp_dir("curve-" + name);
  fs::remove_all(dir + "/ds");
  const std::string ep = test::free_tcp_endpoint();
  Proc receiver(fmt::format("run \"zmq_source endpoint={} timeout_s=4 curve_key={} curve_allow={}/allowed ! "
                            "sequence_cutter ! feature_encoder ! dataset_writer out={}/ds\"",
                            ep, k.key("receiver"), k.dir, dir),
                dir + "/recv.log");
  Proc sender(fmt::format("run \"adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! "
                          "zmq_sink endpoint={} timeout_s=3 {}\"",
                          recording(), ep, sender_security),
              dir + "/send.log");
  EXPECT_EQ(sender.wait(60), 70) << sender.text();  // its messages were never taken: unreachable
  EXPECT_EQ(receiver.wait(60), 70) << receiver.text();
  const std::string log = receiver.text();
  EXPECT_TRUE(std::any_of(logged.begin(), logged.end(), [&](const std::string& why) { return log.find(why) != std::string::npos; }))
      << log;
  EXPECT_NE(log.find("refused a peer"), std::string::npos) << log;
  EXPECT_EQ(log.find("end of link"), std::string::npos) << log;  // not one of its messages got in
  EXPECT_EQ(log.find(" connected ("), std::string::npos) << log;  // not even its hello
  EXPECT_FALSE(fs::exists(dir + "/ds/index.json"));
}

TEST(CurveLink, AKeyNotInTheAllowListIsRefusedAndLogged) {
  const auto& k = keys();
  expect_refused("wrong-key", fmt::format("curve_key={} curve_server={}", k.key("mallory"), k.pub("receiver")),
                 {"with key " + k.public_key("mallory") + ": its key is not in the allow-list"});
}

TEST(CurveLink, ASenderWithoutKeysIsRefusedAndLogged) {
  // Both sides send their greeting at once: the receiver either reads the sender's mechanism first,
  // or the sender sees CURVE in the receiver's greeting and hangs up before that (seen in CI).
  expect_refused("no-key", "", {"it speaks no CURVE (no keys)", "the handshake broke off"});
}

TEST(CurveLink, APlainLinkThatCanLeaveTheMachineNeedsInsecure) {
  EXPECT_TRUE(endpoint_stays_local("tcp://127.0.0.1:5555"));
  EXPECT_TRUE(endpoint_stays_local("tcp://localhost:5555"));
  EXPECT_TRUE(endpoint_stays_local("tcp://[::1]:5555"));
  EXPECT_TRUE(endpoint_stays_local("ipc:///tmp/pr-live"));
  EXPECT_FALSE(endpoint_stays_local("tcp://*:5555"));
  EXPECT_FALSE(endpoint_stays_local("tcp://0.0.0.0:5555"));
  EXPECT_FALSE(endpoint_stays_local("tcp://recv.example.org:5555"));
  EXPECT_FALSE(endpoint_stays_local("tcp://10.0.0.7:5555"));
  const auto refused = [](auto make) {
    try {
      make();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(refused([] { ZmqSource s(Params(KV{{"endpoint", "tcp://*:5555"}})); }).find("can leave this machine"),
            std::string::npos);
  EXPECT_NE(refused([] { ZmqSink s(Params(KV{{"endpoint", "tcp://10.0.0.7:5555"}})); }).find("insecure=true"),
            std::string::npos);
  EXPECT_EQ(refused([] { ZmqSink s(Params(KV{{"endpoint", "tcp://10.0.0.7:5555"}, {"insecure", "true"}})); }), "");
  EXPECT_EQ(refused([] { ZmqSink s(Params(KV{{"endpoint", "tcp://127.0.0.1:5555"}})); }), "");
  // Half a CURVE configuration is an error, not a silent plain link.
  EXPECT_NE(refused([&] { ZmqSink s(Params(KV{{"endpoint", "tcp://10.0.0.7:5555"}, {"curve_key", keys().key("alice")}})); })
                .find("curve_server"),
            std::string::npos);
}

}  // namespace curve_link_test
}  // namespace pr
