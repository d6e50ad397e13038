// Reading and atomically writing files.
#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace charsim {

// Writes a file through `write` into "<path>.tmp.<pid>" and renames it onto `path` only when
// `write` returned and the stream is good, so a failed or killed run never leaves a half-written
// `path`. Throws InputError when the file cannot be written; removes the temporary on any failure.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

// Reads a whole file, or an embedded file when `path` is not on disk but is embedded.
// Throws InputError("path: cannot open ...") when neither exists.
std::string ReadTextFile(const std::string& path);

// True when both paths name the same existing file (used to refuse overwriting an input).
bool SameFile(const std::string& a, const std::string& b);

}  // namespace charsim
