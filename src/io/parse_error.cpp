#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {
std::string compose(const std::string& file, const std::string& position, const std::string& message) {
  std::string s;
  if (!file.empty()) s += file + ": ";
  if (!position.empty()) s += position + ": ";
  return s + message;
}
}  // namespace

ParseError::ParseError(std::string file, std::string position, std::string message)
    : std::runtime_error(compose(file, position, message)),
      file_(std::move(file)),
      position_(std::move(position)),
      message_(std::move(message)) {}

}  // namespace motionspace
