#pragma once
/// @file atomic_file.h
/// Outputs are written to a temporary file beside the target and renamed into place, so a crash
/// or a kill never leaves a half-written file under the final name.
#include <functional>
#include <string>

namespace motionspace {

/// Calls `write(tmp_path)` and renames `tmp_path` to `path` when it returns; on an exception the
/// temporary file is removed and the error propagates (a ParseError as it is, anything else as a
/// one-line std::runtime_error naming `path`). Parent folders are created.
/// @param[in] path   final file name
/// @param[in] write  writes the complete file to the path it is given
void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write);

/// What a temporary file's name adds to its target's: `<path>.tmp.<pid>.<counter>`.
inline constexpr const char* kTemporarySuffix = ".tmp.";

/// Removes the temporary files in `folder` left by writers that no longer run (a killed run's
/// half-written checkpoint): called where a run folder is reopened. @return how many were removed
int remove_stale_temporaries(const std::string& folder);

/// Writes `contents` to `path` atomically (text or binary).
void write_file_atomically(const std::string& path, const std::string& contents);

/// Reads a whole file; throws ParseError naming the file when it cannot be opened.
std::string read_file(const std::string& path);

}  // namespace motionspace
