#pragma once
/// @file atomic_file.h
/// Outputs are written to a temporary file beside the target and renamed into place, so a crash
/// or a kill never leaves a half-written file under the final name.
#include <functional>
#include <string>

namespace motionspace {

/// Calls `write(tmp_path)` and renames `tmp_path` to `path` when it returns; on an exception the
/// temporary file is removed and the exception propagates. Parent folders are created.
/// @param[in] path   final file name
/// @param[in] write  writes the complete file to the path it is given
void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write);

/// Writes `contents` to `path` atomically (text or binary).
void write_file_atomically(const std::string& path, const std::string& contents);

/// Reads a whole file; throws ParseError naming the file when it cannot be opened.
std::string read_file(const std::string& path);

}  // namespace motionspace
