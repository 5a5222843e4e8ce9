#pragma once
// The viewer page (`primereach view`): one self-contained HTML file — the embedded front-end
// (three.js bundled) inlined in a <script>, the data in <script type="application/json"
// id="pr-data"> — that opens from disk with no server and no network.
//
// Data (format "primereach-view 2"): the dataset's sequences in --split (with motion), the
// methods (ground truth first, then each usable --pred), and per sequence and method:
//   motion  69 int16 channels a frame, packed (below): the 66 joint values, value = offset[axis] +
//           (q + 32767)·step[axis], step = (max − min)/65534 over the sequence's frames (0 when
//           constant): error ≤ step/2; then the joint-derived head ray's forward f_t that Prime
//           Success tests (eval::head_rays with the dataset's θ₀) ×32767 (its origin is joint 15)
//   offset, step  the joints' quantisation per axis
//   reach   eval::first_reach_frame (−1: none); metrics: the six per-sequence metrics, from
//           --eval DIR/metrics.json "per_sequence" where it has (method, id), else computed here
//           with eval::Evaluation exactly as `primereach evaluate` does; metrics_source says which
// and per sequence the recorded gaze direction per frame (gaze/<id>.npy), 3 channels packed, int16
// ×32767, a frame without gaze all −32768; null when the sequence has no gaze.
// Packed (`pack`): channel by channel over the N frames, the residual r_t = v_t − p_t mod 2¹⁶ of the
// linear prediction p_0 = 0, p_1 = v_0, p_t = 2v_{t−1} − v_{t−2} (also mod 2¹⁶, so decoding gives back
// the int16 values exactly); all residuals' low bytes, then all high bytes; zlib (RFC 1950,
// level 6), base64. The page inflates a sequence with the browser's DecompressionStream('deflate')
// when it is chosen. 1,007 sequences with two methods: 38.2 MB as plain int16 base64, 15.3 MB so.
//
// Bad input never stops the page: a --pred folder that is missing, not a folder, or without one
// usable file for the page's sequences is named in an error and left out (a whole method
// dropped); a malformed file (wrong shape, non-finite) is named and only that sequence loses the
// method; a --pred without a file for some sequences just lacks them (one warning). A bad --eval
// folder is named and the metrics are computed in-process. A ground-truth file that cannot be read
// is named and its sequence left out. Any of these but the missing files makes `ok` false.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace pr::viewer {

struct ViewPred {
  std::string dir, method;  // method: the name shown (default: the folder's name)
};

struct ViewOptions {
  std::string dataset, out, split = "all", eval_dir;
  std::vector<ViewPred> preds;
};

struct ViewResult {
  std::size_t sequences = 0, page_bytes = 0;
  std::vector<std::string> methods;          // on the page, ground truth first
  std::vector<std::string> dropped_methods;  // --pred folders left out entirely
  std::size_t bad_files = 0, bad_ground_truth = 0;
  bool eval_failed = false;
  bool ok() const { return dropped_methods.empty() && !eval_failed && bad_ground_truth == 0; }
};

/// Builds the page's data and writes the page to o.out atomically. Throws DataError when the
/// dataset cannot be read or leaves no sequence with motion in the split (nothing written), and
/// std::invalid_argument for a usage error (two methods with one name).
ViewResult write_view_page(const ViewOptions& o);

/// The page: the embedded template with the data (JSON, '<' escaped) and the bundle filled in.
/// Throws std::runtime_error if the bundle contains "</script" (it would end its element).
std::string page_html(const nlohmann::json& data, const std::string& title);

/// Standard base64 (RFC 4648, padded).
std::string base64(const std::string& bytes);

}  // namespace pr::viewer
