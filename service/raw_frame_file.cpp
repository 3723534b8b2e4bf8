#include "service/raw_frame_file.hpp"

#include <condition_variable>
#include <cstring>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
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
  if (!r.error && !header_seen)
    r.error = Error{name, 1, 1, "", "empty file: the raw frame CSV v1 header is missing"};
  return r;
}

namespace {

struct BadLine {
  std::size_t before;  // frames of the batch that come before this line
  Error error;
  bool crc;
};

struct Batch {
  std::vector<RawFrame> frames;
  std::vector<BadLine> bad;
};

// A bounded queue of batches between the reading thread and the calling one; batches are recycled.
class BatchQueue {
 public:
  static constexpr std::size_t kInFlight = 4;

  std::unique_ptr<Batch> take_free() {
    std::unique_lock lock(m_);
    cv_.wait(lock, [&] { return !free_.empty() || full_.size() + lent_ < kInFlight; });
    ++lent_;
    if (free_.empty()) return std::make_unique<Batch>();
    auto b = std::move(free_.back());
    free_.pop_back();
    b->frames.clear();
    b->bad.clear();
    return b;
  }
  void put_full(std::unique_ptr<Batch> b) {
    std::lock_guard lock(m_);
    --lent_;
    full_.push_back(std::move(b));
    cv_.notify_all();
  }
  // nullptr when the reader is done and nothing is left.
  std::unique_ptr<Batch> take_full() {
    std::unique_lock lock(m_);
    cv_.wait(lock, [&] { return !full_.empty() || done_; });
    if (full_.empty()) return nullptr;
    auto b = std::move(full_.front());
    full_.pop_front();
    return b;
  }
  void give_back(std::unique_ptr<Batch> b) {
    std::lock_guard lock(m_);
    free_.push_back(std::move(b));
    cv_.notify_all();
  }
  void finish() {
    std::lock_guard lock(m_);
    done_ = true;
    cv_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<std::unique_ptr<Batch>> full_;
  std::vector<std::unique_ptr<Batch>> free_;
  std::size_t lent_ = 0;
  bool done_ = false;
};

}  // namespace

RawFrameReadResult read_raw_frames_threaded(const std::string& path, const RawFrameSink& sink) {
  constexpr std::size_t kBatchFrames = 4096;
  BatchQueue queue;
  RawFrameReadResult result;
  std::thread reader([&] {
    std::unique_ptr<Batch> batch = queue.take_free();
    batch->frames.reserve(kBatchFrames);
    RawFrameSink fill;
    fill.on_frame = [&](const RawFrame& f) {
      batch->frames.push_back(f);
      if (batch->frames.size() == kBatchFrames) {
        queue.put_full(std::move(batch));
        batch = queue.take_free();
        batch->frames.reserve(kBatchFrames);
      }
    };
    fill.on_bad_line = [&](const Error& e, bool crc) {
      batch->bad.push_back({batch->frames.size(), e, crc});
    };
    result = read_raw_frames(path, fill);
    queue.put_full(std::move(batch));
    queue.finish();
  });
  while (std::unique_ptr<Batch> b = queue.take_full()) {
    std::size_t next_bad = 0;
    for (std::size_t i = 0; i <= b->frames.size(); ++i) {
      while (next_bad < b->bad.size() && b->bad[next_bad].before == i) {
        if (sink.on_bad_line) sink.on_bad_line(b->bad[next_bad].error, b->bad[next_bad].crc);
        ++next_bad;
      }
      if (i < b->frames.size() && sink.on_frame) sink.on_frame(b->frames[i]);
    }
    queue.give_back(std::move(b));
  }
  reader.join();
  return result;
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
