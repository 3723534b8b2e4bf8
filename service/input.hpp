// Where raw frames come from (issue: the live service): lines of CSV v1 from a serial device
// (termios), a TCP instrument server (reconnecting), a file being appended (followed across
// rotation), or a plain file. Each source hands out whole lines; a partial line waits for its end.
// Sources are used by one thread; `next` blocks at most `timeout_s`.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

namespace moura::input {

enum class Status {
  line,     // `line` holds a new line (without its line end)
  timeout,  // nothing within the timeout; try again
  end,      // a plain file's end: nothing more will come
  error     // see `error()`; the source may recover (TCP reconnects, a followed file reappears)
};

class LineSource {
 public:
  virtual ~LineSource() = default;
  virtual Status next(std::string& line, double timeout_s) = 0;
  // What is wrong now, or empty (for the Health topic).
  virtual std::string error() const = 0;
  // A name for logs: the path, host:port or device.
  virtual std::string name() const = 0;
};

// A plain file, read once to its end.
std::unique_ptr<LineSource> open_file(const std::string& path);

// A file that is being appended: reads what is there (or starts at its end), then follows it. When
// the file is rotated (renamed or deleted and created anew, or truncated) the new one is read from
// its start. A missing file is waited for.
std::unique_ptr<LineSource> follow_file(const std::string& path, bool from_start = true);

// A TCP client to an instrument server; reconnects with back-off (up to max_backoff_s) when the
// connection drops or cannot be made.
std::unique_ptr<LineSource> tcp_client(const std::string& host, int port, double max_backoff_s = 30);

struct SerialSettings {
  int baud = 115200;
  int data_bits = 8;    // 5..8
  char parity = 'N';    // N, E, O
  int stop_bits = 1;    // 1, 2
  bool rtscts = false;  // hardware flow control
  bool operator==(const SerialSettings&) const = default;
};
// A serial device (or any tty) in raw mode with the given settings; reopened if it goes away.
std::unique_ptr<LineSource> serial_port(const std::string& device, const SerialSettings& settings);

// Validates serial settings; an error message naming the setting, or empty.
std::string check_serial_settings(const SerialSettings& s);

}  // namespace moura::input
