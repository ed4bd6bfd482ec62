#pragma once
/// @file structure.h
/// Structure of the motion space (Section 4.3, Fig. 1): encode labelled motions, project to 2D,
/// and measure what the picture claims — how well the labels cluster — with the silhouette score
/// and cross-validated k-nearest-neighbour label accuracy, in any feature space (the latent μ, the
/// PCA baseline's coefficients, raw χ).
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Latent means in units of the encoder's own uncertainty: μ_d / σ̄_d with σ̄_d the mean posterior
/// standard deviation of dimension d over the motions. Euclidean distances then approximate the
/// divergence between posteriors (for equal σ, 2·KL(q₁‖q₂) = Σ_d (μ₁ − μ₂)²/σ_d²): a dimension the
/// encoder pins down tightly (small σ, one the decoder is sensitive to) counts more than one it
/// leaves vague. This is the geometry the model itself uses; raw Euclidean μ weighs all dimensions
/// alike although the VAE prior whitens them. @param[in] mu [S,Z] @param[in] sigma [S,Z] @return [S,Z]
torch::Tensor posterior_scaled(const torch::Tensor& mu, const torch::Tensor& sigma);
/// Raw χ per motion, flattened and standardised per feature (zero mean, unit variance over the
/// dataset, constant features dropped), so rotations, metres and seconds weigh alike. @return [S,D]
torch::Tensor raw_chi_features(const AnchoredDataset& data);

/// Integer class of every label, classes in sorted order. @param[out] names the classes
std::vector<int64_t> label_classes(const std::vector<std::string>& labels, std::vector<std::string>* names = nullptr);

/// Mean silhouette (Rousseeuw 1987) with Euclidean distances, over points whose class has at
/// least two members; in [−1, 1], high when classes form tight, separated clusters.
/// @param[in] X [S,D] @param[in] classes [S]
double silhouette_score(const torch::Tensor& X, const std::vector<int64_t>& classes);

/// k-NN label accuracy, cross-validated over `folds` random folds (majority vote of the k nearest
/// training points, ties to the nearer). With `groups` (e.g. the source file of each cycle) whole
/// groups go to one fold, so near-duplicates from one recording never predict each other.
/// @param[in] X [S,D] @param[in] classes [S] @param[in] groups [S] or empty
double knn_accuracy(const torch::Tensor& X, const std::vector<int64_t>& classes, int k = 5, int folds = 5, uint64_t seed = 0,
                    const std::vector<int64_t>& groups = {});
/// The class `knn_accuracy` predicts for every point (from the folds it is not in). @return [S] int64 (CPU)
torch::Tensor knn_cross_validated_predictions(const torch::Tensor& X, const std::vector<int64_t>& classes, int k = 5, int folds = 5,
                                              uint64_t seed = 0, const std::vector<int64_t>& groups = {});
/// Share of points predicted as their own class. @param[in] predicted [S] int64
double prediction_accuracy(const std::vector<int64_t>& classes, const torch::Tensor& predicted);
/// Share of each class's points predicted as that class. @param[in] predicted [S] int64 @return [C] (C = classes' maximum + 1)
std::vector<double> accuracy_by_class(const std::vector<int64_t>& classes, const torch::Tensor& predicted);

/// k-NN label accuracy of `query` motions classified by the k nearest `reference` motions
/// (majority vote, ties to the nearer): the held-out protocol, e.g. a run's validation motions
/// against its training split, so every class has the training set's examples to match.
/// @param[in] query [Q,D] @param[in] query_classes [Q] @param[in] reference [R,D] @param[in] reference_classes [R]
double knn_accuracy_against(const torch::Tensor& query, const std::vector<int64_t>& query_classes, const torch::Tensor& reference,
                            const std::vector<int64_t>& reference_classes, int k = 5);

/// The classes `knn_accuracy_against` predicts. @return [Q] int64 (CPU)
torch::Tensor knn_predict_against(const torch::Tensor& query, const torch::Tensor& reference, const std::vector<int64_t>& reference_classes,
                                  int64_t num_classes, int k = 5);

/// Confusion counts: entry [t][p] = how many samples of class t were predicted as p.
/// @param[in] truth [S] @param[in] predicted [S] int64, classes below num_classes @return [C,C] int64
torch::Tensor confusion_matrix(const std::vector<int64_t>& truth, const torch::Tensor& predicted, int64_t num_classes);

/// First two principal components. @param[in] X [S,D] @return [S,2]
torch::Tensor pca_2d(const torch::Tensor& X);

/// Fisher's linear discriminant in two dimensions (the paper's Fig. 1 is a linear 2-D view in
/// which actions form clusters; the first principal components need not separate them): the two
/// directions w maximising between-class over within-class scatter, wᵀS_B w / wᵀS_W w, fitted on
/// (`fit`, `fit_classes`) and applied to `X`. S_W is shrunk towards its mean eigenvalue by
/// `shrinkage` so that it stays invertible with few points per class.
/// @param[in] fit [R,D] @param[in] fit_classes [R] (at least two classes) @param[in] X [S,D] @return [S,2]
torch::Tensor lda_2d(const torch::Tensor& fit, const std::vector<int64_t>& fit_classes, const torch::Tensor& X, double shrinkage = 1e-3);

/// One motion of `data`: an index ("12"), a label ("run"), or a label and a text-attribute value
/// ("walk:exhausted"). Among the matches the medoid in raw χ (the most typical) is taken.
/// @throws ParseError naming `option` when nothing matches
int64_t select_motion(const AnchoredDataset& data, const std::string& selector, const std::string& option);

}  // namespace motionspace
