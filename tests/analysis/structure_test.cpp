#include "motionspace/analysis/structure.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "test_util.h"

namespace motionspace {
namespace {

/// Three Gaussian blobs in 4-D, `spread` their standard deviation, 30 points each.
std::pair<torch::Tensor, std::vector<int64_t>> blobs(double spread) {
  torch::manual_seed(3);
  std::vector<torch::Tensor> parts;
  std::vector<int64_t> classes;
  for (int c = 0; c < 3; ++c) {
    auto centre = torch::zeros({4});
    centre[c] = 10.0;
    parts.push_back(centre + spread * torch::randn({30, 4}));
    classes.insert(classes.end(), 30, c);
  }
  return {torch::cat(parts), classes};
}

TEST(Structure, SeparatedClustersScoreHighAndRandomLabelsLow) {
  auto [X, c] = blobs(0.5);
  EXPECT_GT(silhouette_score(X, c), 0.85);
  EXPECT_DOUBLE_EQ(knn_accuracy(X, c), 1.0);
  // Shuffled labels: no structure.
  std::vector<int64_t> shuffled(c.size());
  for (size_t i = 0; i < c.size(); ++i) shuffled[i] = static_cast<int64_t>((i * 7) % 3);
  EXPECT_LT(std::abs(silhouette_score(X, shuffled)), 0.1);
  EXPECT_LT(knn_accuracy(X, shuffled), 0.55);
  // Grouped folds: if each group is a class, no test point has a training neighbour of its class.
  EXPECT_DOUBLE_EQ(knn_accuracy(X, c, 5, 3, 0, c), 0.0);
  // Overlapping clusters sit in between.
  auto [Y, cy] = blobs(6.0);
  const double s = silhouette_score(Y, cy);
  EXPECT_GT(s, 0.0);
  EXPECT_LT(s, 0.5);
}

TEST(Structure, DiscriminantsSeparateClassesThatPrincipalComponentsMix) {
  // Three classes that differ only along dimension 0 by 1 unit, inside large variance along 1..5:
  // the first two principal components see the noise, Fisher's discriminants the classes.
  torch::manual_seed(5);
  std::vector<torch::Tensor> parts;
  std::vector<int64_t> classes;
  for (int c = 0; c < 3; ++c) {
    auto x = torch::randn({60, 6}) * torch::tensor({0.1, 5.0, 5.0, 4.0, 3.0, 2.0});
    x.select(1, 0).add_(static_cast<double>(c));
    parts.push_back(x);
    classes.insert(classes.end(), 60, c);
  }
  auto X = torch::cat(parts);
  const auto lda = lda_2d(X, classes, X), pca = pca_2d(X);
  ASSERT_EQ(lda.sizes(), torch::IntArrayRef({180, 2}));
  EXPECT_GT(silhouette_score(lda, classes), 0.6);
  EXPECT_LT(silhouette_score(pca, classes), 0.1);
  // Fitted on half the points, the projection of the other half separates them as well.
  std::vector<int64_t> even, odd, even_classes, odd_classes;
  for (int64_t i = 0; i < 180; ++i) {
    (i % 2 == 0 ? even : odd).push_back(i);
    (i % 2 == 0 ? even_classes : odd_classes).push_back(classes[static_cast<size_t>(i)]);
  }
  const auto held_out = lda_2d(X.index_select(0, torch::tensor(even)), even_classes, X.index_select(0, torch::tensor(odd)));
  EXPECT_GT(silhouette_score(held_out, odd_classes), 0.6);
  EXPECT_THROW(lda_2d(X, std::vector<int64_t>(180, 0), X), c10::Error);
  // Two classes: one discriminant; the second axis spreads the points instead of collapsing them.
  std::vector<int64_t> two(classes.begin(), classes.begin() + 120);
  const auto pair = lda_2d(X.narrow(0, 0, 120), two, X.narrow(0, 0, 120));
  EXPECT_GT(silhouette_score(pair, two), 0.6);
  EXPECT_GT(pair.select(1, 1).std().item<double>(), 0.5);
  // Classes of one point each (nothing scatters within them) still give a finite projection.
  std::vector<int64_t> singletons(10);
  for (int64_t i = 0; i < 10; ++i) singletons[static_cast<size_t>(i)] = i;
  EXPECT_TRUE(torch::isfinite(lda_2d(X.narrow(0, 0, 10), singletons, X)).all().item<bool>());
}

TEST(Structure, AccuracyByClassCountsEachClassAlone) {
  auto [X, c] = blobs(0.5);
  const auto predicted = knn_cross_validated_predictions(X, c);
  EXPECT_DOUBLE_EQ(knn_accuracy(X, c), (predicted == torch::tensor(c)).to(torch::kDouble).mean().item<double>());
  auto wrong = predicted.clone();
  wrong.narrow(0, 0, 15).fill_(2);  // half of class 0 predicted as class 2
  const auto by_class = accuracy_by_class(c, wrong);
  ASSERT_EQ(by_class.size(), 3u);
  EXPECT_DOUBLE_EQ(by_class[0], 0.5);
  EXPECT_DOUBLE_EQ(by_class[1], 1.0);
  EXPECT_DOUBLE_EQ(by_class[2], 1.0);
}

TEST(Structure, HeldOutPointsAreClassifiedByTheReferenceSet) {
  auto [X, c] = blobs(0.5);
  // Every third point is a query; the others are the reference.
  std::vector<int64_t> q_idx, r_idx, qc, rc;
  for (int64_t i = 0; i < X.size(0); ++i) {
    (i % 3 == 0 ? q_idx : r_idx).push_back(i);
    (i % 3 == 0 ? qc : rc).push_back(c[static_cast<size_t>(i)]);
  }
  auto Q = X.index_select(0, torch::tensor(q_idx)), R = X.index_select(0, torch::tensor(r_idx));
  EXPECT_DOUBLE_EQ(knn_accuracy_against(Q, qc, R, rc), 1.0);
  // A reference labelled with the wrong classes predicts them.
  std::vector<int64_t> rotated(rc.size());
  for (size_t i = 0; i < rc.size(); ++i) rotated[i] = (rc[i] + 1) % 3;
  EXPECT_DOUBLE_EQ(knn_accuracy_against(Q, qc, R, rotated), 0.0);
  // The confusion matrix of those predictions: every class t predicted as t + 1.
  const auto counts = confusion_matrix(qc, knn_predict_against(Q, R, rotated, 3), 3);
  ASSERT_EQ(counts.sizes(), torch::IntArrayRef({3, 3}));
  EXPECT_EQ(counts.sum().item<int64_t>(), static_cast<int64_t>(qc.size()));
  for (int64_t t = 0; t < 3; ++t) {
    const auto truths = std::count(qc.begin(), qc.end(), t);
    EXPECT_EQ(counts[t][(t + 1) % 3].item<int64_t>(), truths);
    EXPECT_EQ(counts[t].sum().item<int64_t>(), truths);
  }
  EXPECT_THROW(confusion_matrix({0, 3}, torch::tensor({0, 1}), 3), c10::Error);
  // The nearest neighbour decides a 1-NN vote.
  auto one = torch::tensor({{0.0, 0.0}}, torch::kDouble), ref = torch::tensor({{1.0, 0.0}, {3.0, 0.0}}, torch::kDouble);
  EXPECT_DOUBLE_EQ(knn_accuracy_against(one, {1}, ref, {1, 0}, 1), 1.0);
  EXPECT_DOUBLE_EQ(knn_accuracy_against(one, {0}, ref, {1, 0}, 1), 0.0);
  EXPECT_THROW(knn_accuracy_against(one, {0}, torch::zeros({2, 3}), {1, 0}), c10::Error);
}

TEST(Structure, SilhouetteMatchesTheDefinitionOnATinyExample) {
  // Points 0, 1 (class 0) and 4, 6 (class 1) on a line.
  auto X = torch::tensor({0.0f, 1.0f, 4.0f, 6.0f}).view({4, 1});
  std::vector<int64_t> c = {0, 0, 1, 1};
  // s(0) = (5 − 1)/5, s(1) = (4 − 1)/4, s(4) = (3.5 − 2)/3.5, s(6) = (5.5 − 2)/5.5.
  const double expected = (4.0 / 5 + 3.0 / 4 + 1.5 / 3.5 + 3.5 / 5.5) / 4;
  EXPECT_NEAR(silhouette_score(X, c), expected, 1e-9);
  std::vector<std::string> names;
  EXPECT_EQ(label_classes({"walk", "run", "walk"}, &names), (std::vector<int64_t>{1, 0, 1}));
  EXPECT_EQ(names, (std::vector<std::string>{"run", "walk"}));
}

TEST(Structure, PcaTwoDimensionsKeepTheLargestSpread) {
  torch::manual_seed(1);
  auto X = torch::randn({200, 5}) * torch::tensor({10.0f, 0.1f, 5.0f, 0.1f, 0.1f});
  auto P = pca_2d(X);
  ASSERT_EQ(P.sizes(), (std::vector<int64_t>{200, 2}));
  EXPECT_GT(P.select(1, 0).std().item<double>(), 8.0);
  EXPECT_GT(P.select(1, 1).std().item<double>(), 4.0);
}

}  // namespace
}  // namespace motionspace
