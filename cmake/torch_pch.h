// Precompiled header shared by every motionspace target: only the torch headers we use.
#pragma once
#include <torch/types.h>
#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>
#include <ATen/ATen.h>
#include <string>
#include <vector>
#include <memory>
