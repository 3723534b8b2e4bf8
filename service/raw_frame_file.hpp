// Raw frame CSV v1 files (docs/architecture.md §3) at the edge: a streaming line reader in constant memory
// (one 1 MiB buffer however long the file) that hands each line to fusion's pure parser, and a buffered
// writer. The header line is checked; a bad data line is reported with file:line:column and the
// reading goes on (the frame is dropped and counted), because a real link corrupts lines.
#pragma once

#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "core/error.hpp"
#include "fusion/raw_frame.hpp"

namespace moura {

struct RawFrameSink {
  std::function<void(const RawFrame&)> on_frame;
  // A data line that did not parse (its CRC failed when `crc_failed`). Reading goes on.
  std::function<void(const Error&, bool crc_failed)> on_bad_line;
};

struct RawFrameReadResult {
  std::optional<Error> error;  // the file could not be opened or read, or its header is wrong
  std::uint64_t lines = 0;     // data lines
  explicit operator bool() const { return !error.has_value(); }
};

// `path` "-" reads standard input.
RawFrameReadResult read_raw_frames(const std::string& path, const RawFrameSink& sink);

// The same, with the reading and parsing on a second thread, so that they overlap with whatever the
// sink does: the sink's callbacks still run on the calling thread, in file order. Memory stays bounded
// (at most a few batches of 4096 frames in flight).
RawFrameReadResult read_raw_frames_threaded(const std::string& path, const RawFrameSink& sink);

// Buffered output to a file ("-" for standard output); `close()` reports whether all was written.
class BufferedOutput {
 public:
  explicit BufferedOutput(const std::string& path);
  ~BufferedOutput();
  BufferedOutput(const BufferedOutput&) = delete;
  BufferedOutput& operator=(const BufferedOutput&) = delete;
  bool ok() const { return ok_; }
  std::string& buffer() { return buf_; }
  // Writes the buffer out when it is large.
  void maybe_flush() {
    if (buf_.size() >= kFlushAt) flush();
  }
  void flush();
  bool close();

 private:
  static constexpr std::size_t kFlushAt = 1u << 20;
  std::FILE* file_ = nullptr;
  bool owned_ = false, ok_ = false;
  std::string buf_;
};

}  // namespace moura
