// Writing a render (viewer/render.hpp): the PNG still (cairo), the .mp4 (H.264 from libx264 in
// libavcodec, yuv420p; MPEG-4 part 2 when libx264 is absent) and the .gif (libavcodec's GIF
// encoder on PAL8 with a fixed palette: the drawing's own colours and a 6×6×6 cube for the
// anti-aliased edges), each under a temp name renamed into place, and the JSON sidecar. Also the
// read-back side: a PNG reader and a libavformat probe. Every FFmpeg and cairo object is owned
// by a unique_ptr with its free function.
#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>

#include <cairo.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include "nodes/io/atomic_file.hpp"
#include "nodes/motion/motion.hpp"
#include "viewer/render.hpp"
#include "viewer/render_layout.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::viewer {
namespace {

static_assert(std::endian::native == std::endian::little, "cairo's ARGB32 is read as BGRA bytes");

std::string av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(err, buf, sizeof buf);
  return buf;
}

struct FormatOutputDeleter {
  void operator()(AVFormatContext* f) const {
    if (f->pb) avio_closep(&f->pb);
    avformat_free_context(f);
  }
};
struct FormatInputDeleter {
  void operator()(AVFormatContext* f) const { avformat_close_input(&f); }
};
struct CodecDeleter {
  void operator()(AVCodecContext* c) const { avcodec_free_context(&c); }
};
struct FrameDeleter {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
struct PacketDeleter {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct SwsDeleter {
  void operator()(SwsContext* s) const { sws_freeContext(s); }
};
struct DictDeleter {
  void operator()(AVDictionary* d) const { av_dict_free(&d); }
};
struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};

/// Removes the temp file unless committed (renamed into place).
struct TempFile {
  std::string path;
  bool committed = false;
  explicit TempFile(std::string p) : path(std::move(p)) {}
  ~TempFile() {
    if (!committed) std::remove(path.c_str());
  }
  void commit(const std::string& to) {
    if (std::rename(path.c_str(), to.c_str()) != 0)
      throw std::runtime_error(fmt::format("{}: cannot rename to {}", path, to));
    committed = true;
  }
};

/// 256 colours: the drawing's solid colours first (exact), a 6×6×6 cube, and a lookup from
/// 5 bits per channel to the nearest entry — with every solid colour's own cell mapping to it.
struct Palette {
  std::array<std::uint32_t, 256> argb{};
  std::vector<std::uint8_t> lut = std::vector<std::uint8_t>(32 * 32 * 32);

  explicit Palette(std::vector<Rgb> solid) {
    std::vector<Rgb> entries;
    for (const Rgb& c : solid)
      if (std::find(entries.begin(), entries.end(), c) == entries.end() && entries.size() < 40) entries.push_back(c);
    const std::size_t n_solid = entries.size();
    for (int r = 0; r < 6; ++r)
      for (int g = 0; g < 6; ++g)
        for (int b = 0; b < 6; ++b)
          entries.push_back({static_cast<std::uint8_t>(r * 51), static_cast<std::uint8_t>(g * 51), static_cast<std::uint8_t>(b * 51)});
    for (int v = 1; entries.size() < 256; ++v) {  // greys between the cube's, for the light background's edges
      const auto g = static_cast<std::uint8_t>(std::min(255, 128 + v * 6));
      entries.push_back({g, g, g});
    }
    for (std::size_t i = 0; i < 256; ++i)
      argb[i] = 0xff000000u | (std::uint32_t{entries[i].r} << 16) | (std::uint32_t{entries[i].g} << 8) | entries[i].b;
    for (int r = 0; r < 32; ++r)
      for (int g = 0; g < 32; ++g)
        for (int b = 0; b < 32; ++b) {
          const int cr = r * 8 + 4, cg = g * 8 + 4, cb = b * 8 + 4;
          int best = 0, best_d = 1 << 30;
          for (int i = 0; i < 256; ++i) {
            const int dr = cr - entries[i].r, dg = cg - entries[i].g, db = cb - entries[i].b;
            const int d = 2 * dr * dr + 4 * dg * dg + 3 * db * db;
            if (d < best_d) best_d = d, best = i;
          }
          lut[(r << 10) | (g << 5) | b] = static_cast<std::uint8_t>(best);
        }
    for (std::size_t i = 0; i < n_solid; ++i)
      lut[((entries[i].r >> 3) << 10) | ((entries[i].g >> 3) << 5) | (entries[i].b >> 3)] = static_cast<std::uint8_t>(i);
  }
  std::uint8_t index(const std::uint8_t* bgra) const { return lut[((bgra[2] >> 3) << 10) | ((bgra[1] >> 3) << 5) | (bgra[0] >> 3)]; }
};

class VideoWriter {
 public:
  VideoWriter(const std::string& path, OutputFormat format, int width, int height, int fps,
              const std::vector<Rgb>& palette)
      : width_(width), height_(height) {
    // libx264 and the muxers print their statistics at info level: only with --log-level debug.
    av_log_set_level(spdlog::should_log(spdlog::level::debug) ? AV_LOG_INFO : AV_LOG_ERROR);
    const char* container = format == OutputFormat::mp4 ? "mp4" : "gif";
    AVFormatContext* f = nullptr;
    int err = avformat_alloc_output_context2(&f, nullptr, container, path.c_str());
    if (err < 0 || !f) throw std::runtime_error(fmt::format("{}: no {} muxer: {}", path, container, av_error(err)));
    fmt_.reset(f);

    const AVCodec* codec = nullptr;
    AVPixelFormat pix = AV_PIX_FMT_YUV420P;
    if (format == OutputFormat::mp4) {
      codec = avcodec_find_encoder_by_name("libx264");
      if (!codec) {
        spdlog::warn("render: libavcodec has no libx264; encoding MPEG-4 part 2 instead");
        codec = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
      }
    } else {
      codec = avcodec_find_encoder(AV_CODEC_ID_GIF);
      pix = AV_PIX_FMT_PAL8;
      palette_ = std::make_unique<Palette>(palette);
    }
    if (!codec) throw std::runtime_error(fmt::format("{}: libavcodec has no encoder for {}", path, container));
    codec_name_ = codec->name;

    stream_ = avformat_new_stream(fmt_.get(), nullptr);
    if (!stream_) throw std::runtime_error(path + ": cannot add a stream");
    cc_.reset(avcodec_alloc_context3(codec));
    if (!cc_) throw std::runtime_error(path + ": cannot allocate the encoder");
    cc_->width = width;
    cc_->height = height;
    cc_->pix_fmt = pix;
    cc_->time_base = AVRational{1, fps};
    cc_->framerate = AVRational{fps, 1};
    AVDictionary* raw = nullptr;
    if (format == OutputFormat::mp4) {
      cc_->gop_size = 2 * fps;
      cc_->color_range = AVCOL_RANGE_MPEG;
      cc_->colorspace = AVCOL_SPC_SMPTE170M;  // what swscale's default BGRA → YUV matrix is
      cc_->color_primaries = AVCOL_PRI_SMPTE170M;
      cc_->color_trc = AVCOL_TRC_SMPTE170M;
      if (codec_name_ == "libx264") {
        av_dict_set(&raw, "preset", "fast", 0);
        av_dict_set(&raw, "crf", "20", 0);
      } else {
        cc_->flags |= AV_CODEC_FLAG_QSCALE;
        cc_->global_quality = FF_QP2LAMBDA * 3;
      }
    }
    std::unique_ptr<AVDictionary, DictDeleter> opts(raw);
    if (fmt_->oformat->flags & AVFMT_GLOBALHEADER) cc_->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    raw = opts.release();
    err = avcodec_open2(cc_.get(), codec, &raw);
    opts.reset(raw);
    if (err < 0) throw std::runtime_error(fmt::format("{}: cannot open the {} encoder: {}", path, codec_name_, av_error(err)));
    err = avcodec_parameters_from_context(stream_->codecpar, cc_.get());
    if (err < 0) throw std::runtime_error(fmt::format("{}: {}", path, av_error(err)));
    stream_->time_base = cc_->time_base;
    stream_->avg_frame_rate = AVRational{fps, 1};

    err = avio_open(&fmt_->pb, path.c_str(), AVIO_FLAG_WRITE);
    if (err < 0) throw std::runtime_error(fmt::format("{}: cannot create: {}", path, av_error(err)));
    AVDictionary* mux = nullptr;
    if (format == OutputFormat::mp4) av_dict_set(&mux, "movflags", "+faststart", 0);  // playable while loading
    err = avformat_write_header(fmt_.get(), &mux);
    av_dict_free(&mux);
    if (err < 0) throw std::runtime_error(fmt::format("{}: cannot write the header: {}", path, av_error(err)));

    frame_.reset(av_frame_alloc());
    pkt_.reset(av_packet_alloc());
    if (!frame_ || !pkt_) throw std::runtime_error(path + ": out of memory");
    frame_->format = pix;
    frame_->width = width;
    frame_->height = height;
    err = av_frame_get_buffer(frame_.get(), 0);
    if (err < 0) throw std::runtime_error(fmt::format("{}: cannot allocate a frame: {}", path, av_error(err)));
    if (pix == AV_PIX_FMT_PAL8 && !frame_->data[1]) throw std::runtime_error(path + ": the PAL8 frame has no palette");
    if (pix != AV_PIX_FMT_PAL8) {
      sws_.reset(sws_getContext(width, height, AV_PIX_FMT_BGRA, width, height, pix, SWS_BICUBIC, nullptr, nullptr, nullptr));
      if (!sws_) throw std::runtime_error(path + ": no BGRA → YUV converter");
    }
    path_ = path;
  }

  /// One frame of cairo ARGB32 pixels (width × height, `stride` bytes a row).
  void write(const std::uint8_t* bgra, int stride) {
    int err = av_frame_make_writable(frame_.get());
    if (err < 0) throw std::runtime_error(fmt::format("{}: {}", path_, av_error(err)));
    if (palette_) {
      for (int y = 0; y < height_; ++y) {
        const std::uint8_t* src = bgra + static_cast<std::ptrdiff_t>(y) * stride;
        std::uint8_t* dst = frame_->data[0] + static_cast<std::ptrdiff_t>(y) * frame_->linesize[0];
        for (int x = 0; x < width_; ++x) dst[x] = palette_->index(src + 4 * x);
      }
      std::memcpy(frame_->data[1], palette_->argb.data(), AVPALETTE_SIZE);
    } else {
      const std::uint8_t* src[1] = {bgra};
      const int src_stride[1] = {stride};
      sws_scale(sws_.get(), src, src_stride, 0, height_, frame_->data, frame_->linesize);
    }
    frame_->pts = next_pts_++;
    send(frame_.get());
  }

  void finish() {
    send(nullptr);
    const int err = av_write_trailer(fmt_.get());
    if (err < 0) throw std::runtime_error(fmt::format("{}: cannot finish the file: {}", path_, av_error(err)));
    avio_closep(&fmt_->pb);
  }

  const std::string& codec() const { return codec_name_; }

 private:
  void send(AVFrame* f) {
    int err = avcodec_send_frame(cc_.get(), f);
    if (err < 0) throw std::runtime_error(fmt::format("{}: encoding failed: {}", path_, av_error(err)));
    while ((err = avcodec_receive_packet(cc_.get(), pkt_.get())) == 0) {
      if (pkt_->duration == 0) pkt_->duration = 1;  // one frame, in the codec's 1/fps
      av_packet_rescale_ts(pkt_.get(), cc_->time_base, stream_->time_base);
      pkt_->stream_index = stream_->index;
      err = av_interleaved_write_frame(fmt_.get(), pkt_.get());  // takes the packet's data
      if (err < 0) throw std::runtime_error(fmt::format("{}: cannot write: {}", path_, av_error(err)));
    }
    if (err != AVERROR(EAGAIN) && err != AVERROR_EOF)
      throw std::runtime_error(fmt::format("{}: encoding failed: {}", path_, av_error(err)));
  }

  int width_, height_;
  std::string path_, codec_name_;
  std::unique_ptr<AVFormatContext, FormatOutputDeleter> fmt_;
  std::unique_ptr<AVCodecContext, CodecDeleter> cc_;
  std::unique_ptr<AVFrame, FrameDeleter> frame_;
  std::unique_ptr<AVPacket, PacketDeleter> pkt_;
  std::unique_ptr<SwsContext, SwsDeleter> sws_;
  std::unique_ptr<Palette> palette_;
  AVStream* stream_ = nullptr;  // owned by fmt_
  std::int64_t next_pts_ = 0;
};

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

}  // namespace

std::optional<OutputFormat> output_format(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".png") return OutputFormat::png;
  if (ext == ".mp4") return OutputFormat::mp4;
  if (ext == ".gif") return OutputFormat::gif;
  return std::nullopt;
}

json render_to_file(const RenderScene& scene, const RenderOptions& o) {
  const auto format = output_format(o.out);
  if (!format) throw std::invalid_argument(fmt::format("--out {}: give a .png, .mp4 or .gif file", o.out));
  if (scene.panels.empty() || scene.frames() == 0) throw std::invalid_argument("nothing to render: no panel has frames");
  for (int v : {o.width, o.height})
    if (v < kMinPanelSize || v > kMaxPanelSize)
      throw std::invalid_argument(fmt::format("--width/--height {}: give {}..{} pixels", v, kMinPanelSize, kMaxPanelSize));
  if (o.fps < 1 || o.fps > 100) throw std::invalid_argument(fmt::format("--fps {}: give 1..100", o.fps));
  const int frames = scene.frames();
  if (*format == OutputFormat::png && (o.frame < 0 || o.frame >= frames))
    throw std::invalid_argument(fmt::format("--frame {}: the render has frames 0..{}", o.frame, frames - 1));
  const fs::path parent = fs::absolute(o.out).parent_path();
  if (!fs::is_directory(parent)) throw std::invalid_argument(fmt::format("--out {}: no folder {}", o.out, parent.string()));

  int width = o.width, height = o.height;
  if (*format == OutputFormat::mp4) {  // yuv420p needs even sizes
    width += width % 2;
    height += height % 2;
    if (width != o.width || height != o.height)
      spdlog::info("render: panel size {}x{} rounded to {}x{} (even, for yuv420p)", o.width, o.height, width, height);
  }
  if (*format == OutputFormat::gif && 100 % o.fps != 0)
    spdlog::warn("render: GIF frame delays are whole centiseconds: {} fps plays at about {:.2f}", o.fps,
                 100.0 / std::round(100.0 / o.fps));

  const Camera cam = fit_camera(scene, width, height);
  FrameRenderer renderer(scene, cam, o.fps);
  const auto started = std::chrono::steady_clock::now();
  TempFile tmp(temp_name_for(o.out));
  std::string codec = "png";
  if (*format == OutputFormat::png) {
    renderer.draw(o.frame);
    renderer.write_png(tmp.path);
  } else {
    VideoWriter writer(tmp.path, *format, renderer.width(), renderer.height(), o.fps, renderer.solid_colors());
    codec = writer.codec();
    auto last_log = started;
    for (int f = 0; f < frames; ++f) {
      renderer.draw(f);
      writer.write(renderer.data(), renderer.stride());
      const auto now = std::chrono::steady_clock::now();
      if (now - last_log >= std::chrono::seconds(1)) {
        last_log = now;
        const double s = std::chrono::duration<double>(now - started).count();
        spdlog::info("render {}: frame {}/{} ({:.0f} frames/s)", o.out, f + 1, frames, (f + 1) / s);
      }
    }
    writer.finish();
  }
  tmp.commit(o.out);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  json panels = json::array();
  for (std::size_t i = 0; i < scene.panels.size(); ++i) {
    const RenderPanel& p = scene.panels[i];
    panels.push_back({{"method", p.method},
                      {"source", p.source},
                      {"x_offset", static_cast<int>(i) * width},
                      {"frames", p.joints.size()},
                      {"reach_frame", p.reach_frame},
                      {"has_gaze", !p.gaze.empty()},
                      {"joint_color", hex(p.color)},
                      {"joint_rgb", {p.color.r, p.color.g, p.color.b}}});
  }
  json target = {{"point", vec(scene.target)}};
  if (scene.target_has_box) target["box"] = {{"min", vec(scene.target_min)}, {"max", vec(scene.target_max)}};
  json joints = json::array();
  for (const char* n : motion::kJointNames) joints.push_back(n);
  json side = {{"id", scene.id},
               {"dataset", scene.dataset},
               {"output", fs::path(o.out).filename().string()},
               {"format", *format == OutputFormat::png ? "png" : *format == OutputFormat::mp4 ? "mp4" : "gif"},
               {"codec", codec},
               {"frames", *format == OutputFormat::png ? 1 : frames},
               {"motion_frames", frames},
               {"fps", o.fps},
               {"image", {{"width", renderer.width()}, {"height", renderer.height()}}},
               {"camera", cam.to_json()},
               {"panels", panels},
               {"prime_frame", scene.prime_frame},
               {"target", target},
               {"joint_names", joints},
               {"background", hex(FrameRenderer::background())},
               {"joint_radius_px", Layout(width, height).joint_radius}};
  if (*format == OutputFormat::png) side["frame"] = o.frame;
  write_file_atomic(o.out + ".json", side.dump(2) + "\n");
  if (*format == OutputFormat::png)
    spdlog::info("render: wrote {} (frame {}, {}x{})", o.out, o.frame, renderer.width(), renderer.height());
  else
    spdlog::info("render: wrote {} ({} frames at {} fps, {}x{}, {}) in {:.1f} s ({:.0f} frames/s)", o.out, frames, o.fps,
                 renderer.width(), renderer.height(), codec, seconds, frames / std::max(seconds, 1e-9));
  return side;
}

Rgb Image::at(int x, int y) const {
  if (x < 0 || y < 0 || x >= width || y >= height) throw std::out_of_range(fmt::format("pixel ({}, {}) outside {}x{}", x, y, width, height));
  const std::uint8_t* p = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
  return {p[0], p[1], p[2]};
}

Image read_png(const std::string& path) {
  std::unique_ptr<cairo_surface_t, SurfaceDeleter> s(cairo_image_surface_create_from_png(path.c_str()));
  if (cairo_surface_status(s.get()) != CAIRO_STATUS_SUCCESS)
    throw std::runtime_error(fmt::format("{}: cannot read PNG: {}", path, cairo_status_to_string(cairo_surface_status(s.get()))));
  const cairo_format_t f = cairo_image_surface_get_format(s.get());
  if (f != CAIRO_FORMAT_RGB24 && f != CAIRO_FORMAT_ARGB32) throw std::runtime_error(path + ": not an RGB PNG");
  Image img;
  img.width = cairo_image_surface_get_width(s.get());
  img.height = cairo_image_surface_get_height(s.get());
  const int stride = cairo_image_surface_get_stride(s.get());
  const std::uint8_t* data = cairo_image_surface_get_data(s.get());
  img.rgb.resize(static_cast<std::size_t>(img.width) * img.height * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      std::uint32_t v;
      std::memcpy(&v, data + static_cast<std::ptrdiff_t>(y) * stride + 4 * x, 4);
      std::uint8_t* d = &img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3];
      d[0] = (v >> 16) & 0xff, d[1] = (v >> 8) & 0xff, d[2] = v & 0xff;
    }
  return img;
}

namespace {

// A video file opened for reading, its stream info read; throws naming the file.
std::unique_ptr<AVFormatContext, FormatInputDeleter> open_video_input(const std::string& path) {
  AVFormatContext* raw = nullptr;
  int err = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (err < 0) throw std::runtime_error(fmt::format("{}: cannot open: {}", path, av_error(err)));
  std::unique_ptr<AVFormatContext, FormatInputDeleter> f(raw);
  err = avformat_find_stream_info(f.get(), nullptr);
  if (err < 0) throw std::runtime_error(fmt::format("{}: cannot read stream info: {}", path, av_error(err)));
  return f;
}

}  // namespace

VideoProbe probe_video(const std::string& path) {
  std::unique_ptr<AVFormatContext, FormatInputDeleter> f = open_video_input(path);
  int err = 0;
  const int index = av_find_best_stream(f.get(), AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (index < 0) throw std::runtime_error(path + ": no video stream");
  const AVStream* st = f->streams[index];
  VideoProbe p;
  p.container = f->iformat->name;
  p.codec = avcodec_get_name(st->codecpar->codec_id);
  const char* pix = av_get_pix_fmt_name(static_cast<AVPixelFormat>(st->codecpar->format));
  p.pix_fmt = pix ? pix : "";
  p.width = st->codecpar->width;
  p.height = st->codecpar->height;
  const AVRational rate = st->avg_frame_rate.num > 0 ? st->avg_frame_rate : st->r_frame_rate;
  p.fps = rate.den > 0 ? av_q2d(rate) : 0;
  std::unique_ptr<AVPacket, PacketDeleter> pkt(av_packet_alloc());
  if (!pkt) throw std::runtime_error(path + ": out of memory");
  std::int64_t ticks = 0;
  while ((err = av_read_frame(f.get(), pkt.get())) == 0) {
    if (pkt->stream_index == index) {
      ++p.frames;
      ticks += pkt->duration;
    }
    av_packet_unref(pkt.get());
  }
  if (err != AVERROR_EOF) throw std::runtime_error(fmt::format("{}: read error after {} frames: {}", path, p.frames, av_error(err)));
  p.duration_s = static_cast<double>(ticks) * av_q2d(st->time_base);
  return p;
}

Image read_video_frame(const std::string& path, long frame) {
  std::unique_ptr<AVFormatContext, FormatInputDeleter> f = open_video_input(path);
  int err = 0;
  const AVCodec* codec = nullptr;
  const int index = av_find_best_stream(f.get(), AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
  if (index < 0 || !codec) throw std::runtime_error(path + ": no decodable video stream");
  std::unique_ptr<AVCodecContext, CodecDeleter> cc(avcodec_alloc_context3(codec));
  if (!cc) throw std::runtime_error(path + ": out of memory");
  avcodec_parameters_to_context(cc.get(), f->streams[index]->codecpar);
  err = avcodec_open2(cc.get(), codec, nullptr);
  if (err < 0) throw std::runtime_error(fmt::format("{}: cannot open the decoder: {}", path, av_error(err)));
  std::unique_ptr<AVPacket, PacketDeleter> pkt(av_packet_alloc());
  std::unique_ptr<AVFrame, FrameDeleter> fr(av_frame_alloc());
  if (!pkt || !fr) throw std::runtime_error(path + ": out of memory");
  long decoded = 0;
  // Frames come out in presentation order; the one wanted is the frame-th.
  auto take = [&]() -> std::optional<Image> {
    while ((err = avcodec_receive_frame(cc.get(), fr.get())) == 0) {
      if (decoded++ != frame) continue;
      Image img;
      img.width = fr->width;
      img.height = fr->height;
      img.rgb.resize(static_cast<std::size_t>(img.width) * img.height * 3);
      std::unique_ptr<SwsContext, SwsDeleter> sws(sws_getContext(fr->width, fr->height, static_cast<AVPixelFormat>(fr->format),
                                                                 fr->width, fr->height, AV_PIX_FMT_RGB24, SWS_BICUBIC,
                                                                 nullptr, nullptr, nullptr));
      if (!sws) throw std::runtime_error(path + ": no converter to RGB");
      std::uint8_t* dst[1] = {img.rgb.data()};
      const int dst_stride[1] = {img.width * 3};
      sws_scale(sws.get(), fr->data, fr->linesize, 0, fr->height, dst, dst_stride);
      return img;
    }
    return std::nullopt;
  };
  while (av_read_frame(f.get(), pkt.get()) == 0) {
    if (pkt->stream_index == index) {
      err = avcodec_send_packet(cc.get(), pkt.get());
      av_packet_unref(pkt.get());
      if (err < 0) throw std::runtime_error(fmt::format("{}: decoding failed: {}", path, av_error(err)));
      if (auto img = take()) return *img;
    } else {
      av_packet_unref(pkt.get());
    }
  }
  avcodec_send_packet(cc.get(), nullptr);  // drain
  if (auto img = take()) return *img;
  throw std::runtime_error(fmt::format("{}: no frame {} ({} frames decoded)", path, frame, decoded));
}

}  // namespace pr::viewer
