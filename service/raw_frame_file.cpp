#include "service/raw_frame_file.hpp"

#include <cstring>
#include <vector>

namespace moura {

RawFrameReadResult read_raw_frames(const std::string& path, const RawFrameSink& sink) {
  RawFrameReadResult r;
  const bool use_stdin = path == "-";
  std::FILE* f = use_stdin ? stdin : std::fopen(path.c_str(), "rb");
  const std::string name = use_stdin ? "<stdin>" : path;
  if (!f) {
    r.error = Error{name, 0, 0, "", std::string("cannot open: ") + std::strerror(errno)};
    return r;
  }
  constexpr std::size_t kChunk = 1u << 20;
  std::vector<char> buf(kChunk);
  std::size_t held = 0;  // bytes of an unfinished line kept at the front of buf
  std::size_t line_no = 0;
  bool header_seen = false, failed = false;
  RawFrame frame;

  auto handle = [&](std::string_view line) {
    ++line_no;
    if (!header_seen) {
      header_seen = true;
      if (auto e = check_raw_frame_header(line)) {
        r.error = Error{name, line_no, e->column, e->field, e->reason};
        failed = true;
      }
      return;
    }
    if (line.empty() || line == "\r") return;  // a blank line (at the end, say) is no frame
    ++r.lines;
    if (auto e = parse_raw_frame(line, frame)) {
      if (sink.on_bad_line) sink.on_bad_line(Error{name, line_no, e->column, e->field, e->reason}, e->crc);
      return;
    }
    if (sink.on_frame) sink.on_frame(frame);
  };

  for (;;) {
    if (held == buf.size()) buf.resize(buf.size() * 2);  // one line longer than a chunk: rare, bounded by it
    const std::size_t n = std::fread(buf.data() + held, 1, buf.size() - held, f);
    const std::size_t end = held + n;
    std::size_t start = 0;
    for (;;) {
      const void* nl = std::memchr(buf.data() + start, '\n', end - start);
      if (!nl) break;
      const std::size_t pos = static_cast<std::size_t>(static_cast<const char*>(nl) - buf.data());
      handle(std::string_view(buf.data() + start, pos - start));
      if (failed) break;
      start = pos + 1;
    }
    if (failed) break;
    held = end - start;
    if (held > 0 && start > 0) std::memmove(buf.data(), buf.data() + start, held);
    if (n == 0) {
      if (std::ferror(f)) {
        r.error = Error{name, line_no, 0, "", "read error"};
      } else if (held > 0) {
        handle(std::string_view(buf.data(), held));  // a last line without '\n'
      }
      break;
    }
    if (buf.size() > kChunk && held < kChunk / 2) buf.resize(kChunk);
  }
  if (!use_stdin) std::fclose(f);
  if (!r.error && !header_seen) r.error = Error{name, 1, 1, "", "empty file: the raw frame CSV v1 header is missing"};
  return r;
}

BufferedOutput::BufferedOutput(const std::string& path) {
  if (path == "-") {
    file_ = stdout;
  } else {
    file_ = std::fopen(path.c_str(), "wb");
    owned_ = true;
  }
  ok_ = file_ != nullptr;
  buf_.reserve(kFlushAt + (1u << 16));
}

BufferedOutput::~BufferedOutput() {
  close();
}

void BufferedOutput::flush() {
  if (!file_) return;
  if (!buf_.empty() && std::fwrite(buf_.data(), 1, buf_.size(), file_) != buf_.size()) ok_ = false;
  buf_.clear();
}

bool BufferedOutput::close() {
  if (!file_) return ok_;
  flush();
  if (std::fflush(file_) != 0) ok_ = false;
  if (owned_ && std::fclose(file_) != 0) ok_ = false;
  file_ = nullptr;
  return ok_;
}

}  // namespace moura
