#include <gtest/gtest.h>

#include <random>
#include <string>

#include "test_support.hpp"
#include "ubot/mismatch_model.hpp"

using ubot::ModelError;
using ubot::parse_model;

namespace {
std::string error_of(const std::string& text) {
  try {
    parse_model(text, "m.json");
  } catch (const ModelError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(ModelLoading, ValidModelLoads) {
  const auto m = parse_model(ubot_test::synthetic_model(50, false).dump());
  EXPECT_FALSE(m.f_is_input());
  EXPECT_DOUBLE_EQ(m.f_fixed_hz(), 10.0);
  EXPECT_EQ(m.axes[0].size(), 50);
  const auto mf = parse_model(ubot_test::synthetic_model(50, true).dump());
  EXPECT_TRUE(mf.f_is_input());
}

TEST(ModelLoading, ErrorsSayWhatIsWrong) {
  auto d = ubot_test::synthetic_model(10, false);
  EXPECT_NE(error_of("{not json").find("m.json: corrupt model file"), std::string::npos);
  EXPECT_NE(error_of("[1,2]").find("not a ubot model file"), std::string::npos);
  auto v = d;
  v["version"] = 4;  // 1, 2 and 3 are read
  EXPECT_NE(error_of(v.dump()).find("version is not supported"), std::string::npos);
  auto ls = d;
  ls["axes"][1]["kernel"]["length_scale"][0] = -1.0;
  EXPECT_NE(error_of(ls.dump()).find("m.json.axes[1]: hyperparameters must be positive"), std::string::npos);
  auto sizes = d;
  sizes["axes"][0]["dual_weights"].erase(0);
  EXPECT_NE(error_of(sizes.dump()).find("10 inputs but 9 dual weights"), std::string::npos);
  auto nan = d;
  nan["axes"][0]["inputs"][3][0] = "x";
  EXPECT_NE(error_of(nan.dump()).find("holds a non-number"), std::string::npos);
  auto a0 = d;
  a0["a0_hat_um"] = 0.0;
  EXPECT_NE(error_of(a0.dump()).find("a0_hat_um: must be positive"), std::string::npos);
  auto miss = d;
  miss.erase("features");
  EXPECT_NE(error_of(miss.dump()).find("missing 'features'"), std::string::npos);
  EXPECT_THROW(ubot::load_model_file("/nonexistent/model.json"), ModelError);
}

// Truncations and random byte edits of a valid file: always an error or a valid model,
// never a crash (run under ASan/UBSan in `make test`).
TEST(ModelLoading, FuzzTruncatedAndMutatedFiles) {
  const std::string good = ubot_test::synthetic_model(6, true).dump();
  std::mt19937 rng(42);
  int errors = 0, cases = 0;
  for (size_t n = 0; n < good.size(); n += 1 + good.size() / 3000) {
    ++cases;
    errors += !error_of(good.substr(0, n)).empty();
  }
  for (int i = 0; i < 12000; ++i) {
    std::string s = good;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % s.size();
      switch (rng() % 3) {
        case 0: s[at] = static_cast<char>(rng() % 256); break;
        case 1: s.erase(at, 1 + rng() % 8); break;
        default: s.insert(at, 1, static_cast<char>(rng() % 256)); break;
      }
      if (s.empty()) s = "x";
    }
    ++cases;
    const std::string err = error_of(s);
    errors += !err.empty();
  }
  for (int i = 0; i < 2000; ++i) {
    std::string s(1 + rng() % 200, '\0');
    for (auto& ch : s) ch = static_cast<char>(rng() % 256);
    ++cases;
    EXPECT_FALSE(error_of(s).empty());
  }
  EXPECT_GE(cases, 10000);
  EXPECT_GT(errors, cases / 2);
}
