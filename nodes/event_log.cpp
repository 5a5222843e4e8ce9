#include "nodes/event_log.hpp"

#include <cerrno>
#include <cstring>
#include <map>
#include <mutex>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace pr {

namespace {
nlohmann::ordered_json event_json(const Event& e) {
  auto v = [](const Vec3& x) { return nlohmann::json::array({x.x(), x.y(), x.z()}); };
  nlohmann::ordered_json j = {{"t_event", ns_to_s(e.t_event)}, {"action", to_string(e.action)}, {"object", e.object},
                              {"object_uid", e.object_uid}, {"key", e.key}, {"source", e.source},
                              {"target", v(e.target.center)}};
  if (e.window_start != kNoTime) j["window_start"] = ns_to_s(e.window_start);
  return j;
}
// One open file per path for every instance of a run (one per recording): the first instance
// creates it, and each line is one fprintf on the shared FILE*, which stdio locks, so lines from
// different streams never mix. A later run (all instances gone) creates the file afresh.
std::shared_ptr<std::FILE> shared_file(const std::string& path) {
  static std::mutex m;
  static std::map<std::string, std::weak_ptr<std::FILE>> open;
  std::lock_guard<std::mutex> lock(m);
  if (auto f = open[path].lock()) return f;
  std::FILE* raw = std::fopen(path.c_str(), "w");
  if (!raw) throw ConfigError(fmt::format("event_log: cannot create {} ({})", path, std::strerror(errno)));
  std::shared_ptr<std::FILE> f(raw, [](std::FILE* x) { std::fclose(x); });
  open[path] = f;
  return f;
}
}  // namespace

EventLog::EventLog(const Params& p) {
  std::string file = p.str("file", "-");
  auto kinds = p.has("kinds") ? p.list("kinds") : std::vector<std::string>{"event", "prime", "discard", "sequence", "generated", "error"};
  kinds_.insert(kinds.begin(), kinds.end());
  p.check_all_used(type());
  if (file == "-") {
    f_ = std::shared_ptr<std::FILE>(stdout, [](std::FILE*) {});
  } else {
    f_ = shared_file(file);
  }
}

void EventLog::process(const Envelope& in, Emitter& out) {
  nlohmann::ordered_json j;
  const auto stream = in.header.stream;
  switch (in.type()) {
    case MsgType::kEvent:
      if (kinds_.count("event"))
        for (const auto& e : in.get<EventBatch>()->events) {
          auto line = nlohmann::ordered_json{{"kind", "event"}, {"stream", stream}};
          line.update(event_json(e));
          std::fprintf(f_.get(), "%s\n", line.dump().c_str());
        }
      break;
    case MsgType::kPrime:
      if (kinds_.count("prime")) {
        const auto* p = in.get<Prime>();
        j = {{"kind", "prime"}, {"stream", stream}, {"t_prime", ns_to_s(p->t_prime)}, {"prime_kind", p->kind},
             {"delta_m", p->delta_m}};
        j.update(event_json(p->event));
      }
      break;
    case MsgType::kDiscard:
      if (kinds_.count("discard")) {
        const auto* d = in.get<Discard>();
        j = {{"kind", "discard"}, {"stream", stream}, {"stage", d->stage}, {"reason", d->reason}};
        j.update(event_json(d->event));
      }
      break;
    case MsgType::kSequence:
      if (kinds_.count("sequence")) {
        const auto* s = in.get<Sequence>();
        j = {{"kind", "sequence"}, {"stream", stream}, {"id", s->id}, {"n_frames", s->n_frames},
             {"prime_frame", s->prime_frame}, {"t_prime", ns_to_s(s->t_prime)}};
      }
      break;
    case MsgType::kGenerated:
      if (kinds_.count("generated")) {
        const auto* g = in.get<GeneratedSequence>();
        j = {{"kind", "generated"}, {"stream", stream},          {"id", g->id},
             {"method", g->method}, {"condition", g->condition}, {"n_frames", g->joints.size()}};
        if (g->dno_iterations >= 0) j.update({{"dno_iterations", g->dno_iterations}, {"goal_distance_m", g->goal_distance_m}});
      }
      break;
    case MsgType::kError:
      if (kinds_.count("error")) {
        const auto* e = in.get<ErrorReport>();
        j = {{"kind", "error"}, {"stream", stream}, {"node", e->node}, {"where", e->where}, {"message", e->message}};
      }
      break;
    default:
      break;
  }
  if (!j.is_null()) std::fprintf(f_.get(), "%s\n", j.dump().c_str());
  if (in.type() == MsgType::kEndOfStream) std::fflush(f_.get());
  out.emit(in);
}

}  // namespace pr
