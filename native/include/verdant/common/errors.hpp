// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <stdexcept>
#include <string>

namespace verdant {

// Bad arguments from the caller are std::invalid_argument (Python: ValueError). The types below
// are the project's own failures; the bindings map each to a Python exception of the same name.

// Base of every Verdant failure that is not a bad argument.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A file's content does not follow its format (bad magic, truncated body, impossible counts).
class FormatError : public Error {
 public:
  using Error::Error;
};

// The file system refused: missing file, a directory where a file was expected, no permission,
// disk full.
class IoError : public Error {
 public:
  using Error::Error;
};

// The caller's progress callback asked the work to stop.
class Cancelled : public Error {
 public:
  Cancelled() : Error("cancelled by the caller") {}
};

}  // namespace verdant
