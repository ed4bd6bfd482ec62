#include "motionspace/io/npz.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(Npz, RoundTripOfEveryDtype) {
  const auto dir = test::temp_dir("npz");
  NpzWriter w;
  auto f32 = torch::randn({3, 4, 5});
  auto f64 = torch::randn({7}, torch::kDouble);
  auto i64 = torch::arange(12, torch::kLong).view({3, 4});
  auto i32 = torch::arange(5, torch::kInt);
  auto b = torch::tensor({true, false, true});
  auto u8 = torch::arange(200, 210, torch::kByte);
  auto empty = torch::zeros({0, 3});
  auto nc = torch::randn({4, 6}).t();  // non-contiguous
  w.add("f32", f32);
  w.add("f64", f64);
  w.add("i64", i64);
  w.add("i32", i32);
  w.add("b", b);
  w.add("u8", u8);
  w.add("empty", empty);
  w.add("nc", nc);
  w.add("scalar", torch::tensor(2.5, torch::kDouble));
  w.add_strings("labels", {"walk", "run", "ünïcødé"});
  w.add_string("format", "motionspace.test");
  for (bool compress : {false, true}) {
    const auto path = dir + (compress ? "/c.npz" : "/s.npz");
    w.save(path, compress);
    auto f = NpzFile::load(path);
    EXPECT_TRUE(torch::equal(f.tensor("f32"), f32));
    EXPECT_TRUE(torch::equal(f.tensor("f64"), f64));
    EXPECT_TRUE(torch::equal(f.tensor("i64"), i64));
    EXPECT_TRUE(torch::equal(f.tensor("i32"), i32));
    EXPECT_TRUE(torch::equal(f.tensor("b"), b));
    EXPECT_TRUE(torch::equal(f.tensor("u8"), u8));
    EXPECT_EQ(f.tensor("empty").sizes(), empty.sizes());
    EXPECT_TRUE(torch::equal(f.tensor("nc"), nc));
    EXPECT_EQ(f.scalar("scalar"), 2.5);
    EXPECT_EQ(f.strings("labels"), (std::vector<std::string>{"walk", "run", "ünïcødé"}));
    EXPECT_EQ(f.string("format"), "motionspace.test");
    EXPECT_TRUE(f.raw("format").shape.empty());
  }
}

TEST(Npz, DecodesFortranOrderAndUnsigned) {
  // A 2×3 float32 array [[0,1,2],[3,4,5]] stored in Fortran order: memory 0,3,1,4,2,5.
  NpyArray a;
  a.descr = "<f4";
  a.shape = {2, 3};
  for (float v : {0.f, 3.f, 1.f, 4.f, 2.f, 5.f}) a.data.append(reinterpret_cast<const char*>(&v), 4);
  std::string blob = encode_npy(a);
  const auto p = blob.find("False");
  blob.replace(p, 5, "True ");
  auto back = decode_npy(blob, "mem", "x");
  auto t = torch::from_blob(back.data.data(), {2, 3}, torch::kFloat);
  EXPECT_TRUE(torch::equal(t, torch::arange(6, torch::kFloat).view({2, 3})));
  // uint32 4294967295 widens to int64 instead of wrapping to -1.
  const auto dir = test::temp_dir("npzu");
  NpyArray u;
  u.descr = "<u4";
  u.shape = {2};
  for (uint32_t v : {4294967295u, 7u}) u.data.append(reinterpret_cast<const char*>(&v), 4);
  NpzWriter w;
  w.add_raw("u", u);
  w.save(dir + "/u.npz");
  auto t2 = NpzFile::load(dir + "/u.npz").tensor("u");
  EXPECT_EQ(t2.scalar_type(), torch::kLong);
  EXPECT_EQ(t2[0].item<int64_t>(), 4294967295LL);
  // The header is 64-byte aligned as numpy writes it.
  EXPECT_EQ((encode_npy(u).size() - u.data.size()) % 64, 0u);
}

TEST(Npz, BadInputGivesParseErrors) {
  const auto dir = test::temp_dir("npzbad");
  EXPECT_THROW(NpzFile::load(dir + "/missing.npz"), ParseError);
  std::ofstream(dir + "/junk.npz") << "this is not a zip archive";
  EXPECT_THROW(NpzFile::load(dir + "/junk.npz"), ParseError);
  EXPECT_THROW(decode_npy("\x93NUMPY\x01", "mem", "k"), ParseError);
  NpyArray a;
  a.descr = "<f8";
  a.shape = {10};
  a.data = std::string(40, '\0');  // 5 values for 10
  EXPECT_THROW(decode_npy(encode_npy(a), "mem", "k"), ParseError);
  a.descr = "|O";
  EXPECT_THROW(decode_npy(encode_npy(a), "mem", "k"), ParseError);
  a.descr = ">f8";
  a.data = std::string(80, '\0');
  EXPECT_THROW(decode_npy(encode_npy(a), "mem", "k"), ParseError);
  // Typed access checks shape and finiteness and names the key.
  NpzWriter w;
  auto x = torch::zeros({4, 3});
  x[1][1] = std::nanf("");
  w.add("x", x);
  w.save(dir + "/x.npz");
  auto f = NpzFile::load(dir + "/x.npz");
  try {
    f.tensor("x", torch::kFloat, {-1, 3});
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "x");
    EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos);
  }
  try {
    f.tensor("x", torch::kFloat, {-1, 24, 3});
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("expected shape [*,24,3], got [4,3]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(f.tensor("y"), ParseError);
}

// Fuzzer findings (tests/fuzz/regressions/), kept as tests.
TEST(Npz, AShapeWhoseElementCountOverflowsIsAParseError) {
  std::string header = "{'descr': '|u1', 'fortran_order': False, 'shape': (3,99999999999999,1,99999999999999), }";
  header += std::string(118 - header.size(), ' ') + "\n";
  const std::string blob = std::string("\x93NUMPY\x01\x00", 8) + std::string(1, static_cast<char>(header.size())) + '\0' + header + "abc";
  try {
    decode_npy(blob, "f.npy", "x");
    FAIL() << "an impossible shape must not decode";
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("f.npy"), std::string::npos) << e.what();
  }
}

TEST(Npz, ReadableByNumpy) {
  // Debian's python3-numpy, when present, opens what we write.
  if (std::system("/usr/bin/python3 -c 'import numpy' > /dev/null 2>&1") != 0) GTEST_SKIP() << "numpy not installed for /usr/bin/python3";
  const auto dir = test::temp_dir("numpy");
  NpzWriter w;
  w.add("poses", torch::arange(24, torch::kFloat).view({2, 4, 3}));
  w.add_strings("labels", {"walk", "run"});
  w.add_string("format", "motionspace.raw.v1");
  w.save(dir + "/a.npz");
  const std::string script = "import numpy as np; f = np.load('" + dir + "/a.npz'); "
      "assert f['poses'].shape == (2,4,3) and f['poses'].dtype == np.float32 and f['poses'][1,3,2] == 23; "
      "assert list(f['labels']) == ['walk','run'] and str(f['format']) == 'motionspace.raw.v1'; "
      "np.savez_compressed('" + dir + "/b.npz', t=np.arange(6, dtype=np.float64).reshape(2,3).T, s=np.array(['ab','c']))";
  ASSERT_EQ(std::system(("/usr/bin/python3 -c \"" + script + "\"").c_str()), 0);
  auto f = NpzFile::load(dir + "/b.npz");
  EXPECT_TRUE(torch::equal(f.tensor("t"), torch::arange(6, torch::kDouble).view({2, 3}).t().contiguous()));
  EXPECT_EQ(f.strings("s"), (std::vector<std::string>{"ab", "c"}));
}

}  // namespace
}  // namespace motionspace
