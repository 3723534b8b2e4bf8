// Output files written so that a failure never leaves a half file in the target's place: the text
// goes to `path.part` beside it, synced, then is renamed over the target and the folder synced: after
// a power cut the target is the old file or the whole new one, and once this returns, the new one.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace moura {

// All of `text` to `fd`, again after EINTR and short writes: false on an error (errno says which).
bool write_fully(int fd, std::string_view text);

// nullopt on success; else why it failed (with the path).
std::optional<std::string> write_file_atomically(const std::string& path, const std::string& text);

}  // namespace moura
