#pragma once
/// @file parse_error.h
/// The one error type every loader throws: it names the file and the position (a key of an
/// npz archive, a line of a text file) so a user can find what is wrong.
#include <stdexcept>
#include <string>

namespace motionspace {

/// Error raised by every loader and validator of user input.
class ParseError : public std::runtime_error {
 public:
  /// @param[in] file      the file being read (may be empty for in-memory data)
  /// @param[in] position  where in the file: an npz key ("betas"), "line 12", …; may be empty
  /// @param[in] message   what was expected and what was found
  ParseError(std::string file, std::string position, std::string message);

  const std::string& file() const { return file_; }
  const std::string& position() const { return position_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_, position_, message_;
};

}  // namespace motionspace
