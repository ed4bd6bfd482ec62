#pragma once
/// @file callback.h
/// What the callbacks of long operations (`train`, `complete_motion`) answer, as ceres'
/// `CallbackReturnType`: go on, or stop where the operation can (the operation then saves what it
/// has and returns it, marked as stopped).

namespace motionspace {

enum class CallbackReturn { kContinue, kStop };

}  // namespace motionspace
