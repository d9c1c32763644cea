#pragma once
// Typed errors shared by every gwsim module.
//
// Invalid input (a bad file, an impossible option) throws one of these; an expected
// numerical outcome (no convergence, a blocked wire) is a returned status instead.

#include <stdexcept>
#include <string>

namespace gwsim {

/// The input (a file, a field, an option) is invalid. what() names the file or field.
class InvalidInputError : public std::invalid_argument {
 public:
  /// `source` is the file path or the field name; `reason` says what is wrong.
  InvalidInputError(const std::string& source, const std::string& reason)
      : std::invalid_argument(source.empty() ? reason : source + ": " + reason),
        source_(source) {}
  const std::string& source() const noexcept { return source_; }

 private:
  std::string source_;
};

/// The operating system refused an I/O operation (missing file, no permission, disk full).
class IoError : public std::runtime_error {
 public:
  IoError(const std::string& path, const std::string& reason)
      : std::runtime_error(path + ": " + reason), path_(path) {}
  const std::string& path() const noexcept { return path_; }

 private:
  std::string path_;
};

}  // namespace gwsim
