// Error types shared by every charsim library.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace charsim {

// Bad user input (a BVH, YAML or command-line value). `what()` is
// "file:line: message" when the location is known, else "file: message" or "message".
// Never thrown for broken internal invariants: those assert.
class InputError : public std::runtime_error {
 public:
  // `file` may be empty; `line` is 1-based, 0 when unknown.
  InputError(std::string file, int line, const std::string& message);
  explicit InputError(const std::string& message) : InputError("", 0, message) {}

  // The file named by the error, or empty.
  const std::string& file() const { return file_; }
  // The 1-based line, or 0 when unknown.
  int line() const { return line_; }
  // The message without its location.
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  int line_;
  std::string message_;
};

// Returns the candidate nearest to `word` by edit distance, or "" when none is close
// (distance over half the word's length). Used for "did you mean" hints.
std::string NearestName(const std::string& word, const std::vector<std::string>& candidates);

}  // namespace charsim
