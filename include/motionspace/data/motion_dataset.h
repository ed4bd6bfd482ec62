#pragma once
/// @file motion_dataset.h
/// Dataset files, numpy-readable `.npz`.
///
/// Raw datasets (`format = "motionspace.raw.v1"`): variable-length sequences stored as
/// concatenated frames plus offsets —
///   poses [ΣT,J,3] f4, trans [ΣT,3] f4, offsets [S+1] i8, fps [S] f8, betas [S,NB] f4,
///   labels [S] str, sources [S] str, source_start [S] i8, source_end [S] i8,
///   optional per-sequence attributes `attr_<name>` [S] f8 (e.g. generator ground truth) and
///   text attributes `tattr_<name>` [S] str (e.g. the style of a capture).
/// Sequence s is `poses[offsets[s]:offsets[s+1]]`.
///
/// Anchored datasets (`format = "motionspace.anchored.v1"`): χ and β per sequence —
///   theta [S,N,J,6] f4, gamma [S,N,3] f4, tau [S,N] f4, betas [S,NB] f4, labels, sources,
///   source_start, source_end, optional `attr_<name>` [S] f8 and `tattr_<name>` [S] str.
#include <map>
#include <string>
#include <vector>

#include "motionspace/io/npz.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

/// A list of raw motions with optional per-sequence attributes.
struct RawDataset {
  std::vector<RawMotion> motions;
  std::map<std::string, std::vector<double>> attributes;  ///< name → value per motion
  std::map<std::string, std::vector<std::string>> text_attributes;  ///< name → text per motion

  size_t size() const { return motions.size(); }
  /// Writes the npz atomically. Throws std::invalid_argument for an inconsistent dataset.
  void save(const std::string& path) const;
  /// Reads and validates a raw dataset; ParseError names the file and the key.
  static RawDataset load(const std::string& path);
  /// The npz entries `save` writes (the one definition of the format).
  NpzWriter to_npz() const;
  /// A raw dataset from npz entries, validated as `load` does.
  static RawDataset from_npz(const NpzFile& file);
};

/// χ and β of many motions, stacked.
struct AnchoredDataset {
  torch::Tensor theta;  ///< [S,N,J,6]
  torch::Tensor gamma;  ///< [S,N,3]
  torch::Tensor tau;    ///< [S,N]
  torch::Tensor betas;  ///< [S,NB]
  std::vector<std::string> labels, sources;
  torch::Tensor source_start, source_end;  ///< [S] int64
  std::map<std::string, std::vector<double>> attributes;
  std::map<std::string, std::vector<std::string>> text_attributes;

  int64_t size() const { return theta.defined() ? theta.size(0) : 0; }
  AnchoredMotion get(int64_t i) const;
  /// The motions at `indices` (in that order), attributes included.
  AnchoredDataset subset(const std::vector<int64_t>& indices) const;
  /// Stacks motions that share N, J and NB.
  static AnchoredDataset from_motions(const std::vector<AnchoredMotion>& motions);
  void save(const std::string& path) const;
  static AnchoredDataset load(const std::string& path);
  /// The npz entries `save` writes (the one definition of the format).
  NpzWriter to_npz() const;
  /// An anchored dataset from npz entries, validated as `load` does.
  static AnchoredDataset from_npz(const NpzFile& file);
  /// Checks shapes, τ₁ = 0 and increasing τ, finiteness; throws ParseError naming `where`.
  void validate(const std::string& where = "") const;
};

/// Anchors every motion of a raw dataset as one segment (first to last frame), with the root
/// offset J₀(β) from `body` for canonicalisation. Attributes (numeric and text) are carried over.
AnchoredDataset anchor_dataset(const RawDataset& raw, BodyModelImpl& body, const AnchoringOptions& options = {});

/// An anchored dataset file as it is, or a raw one anchored on the fly with `anchors` anchors
/// per motion (`anchor_dataset`); ParseError for any other file.
AnchoredDataset load_anchored_or_raw(const std::string& path, BodyModelImpl& body, int anchors = 100);

/// The left–right mirror images of a dataset's motions (`mirror_motions`, root offsets J₀(β) from
/// `body`). Sources and provenance stay those of the originals, so a split by source keeps a motion
/// and its mirror image on one side; "left" and "right" swap in labels and text attributes
/// (walk-turn-left → walk-turn-right), and the numeric attribute `heading_change_deg` changes sign.
AnchoredDataset mirror_dataset(const AnchoredDataset& data, BodyModelImpl& body);

/// The motions of `a` followed by those of `b` (same N, J and NB; the attributes both have).
AnchoredDataset concatenate(const AnchoredDataset& a, const AnchoredDataset& b);

}  // namespace motionspace
